"""Plot bake reports: joint tracking error, root height and centre-of-mass support over time.

One curve per report, so bakes of one shot with different settings or loads (0, 5, 30 kg)
compare on one figure. Drawn with matplotlib's Agg canvas: no display, no global state.
"""

import json
import os

import numpy as np

from ...physics import RagdollError
from ..bake import REPORT_VERSION

# (report section, key, axis label, dashed reference key or None) of each panel, top down.
PANELS = (
    ("tracking", "per_frame_mean_joint_error_rad", "mean joint error (rad)", None),
    ("per_frame", "root_height_m", "root height (m)", "animated_root_height_m"),
    ("per_frame", "com_support_distance_m", "COM outside support (m)", None),
    ("per_frame", "external_force_norm_n", "root pin force (N)", None),
)
DEFAULT_SIZE_PX = (1200, 900)
DPI = 100


def read_report(path):
    """The bake reports (list of dicts) in the JSON file ``path``, checked for what the plot
    needs: one, or one per armature of a shared-world bake (its ``characters``).

    Raises:
        RagdollError: a missing or unreadable file, invalid (e.g. truncated) JSON, a report
            of another version, or one whose per-frame series are missing or of wrong length.
    """
    if not os.path.isfile(path):
        raise RagdollError(f"Report '{path}' does not exist")
    try:
        with open(path, encoding="utf-8") as stream:
            report = json.load(stream)
    except UnicodeDecodeError:
        raise RagdollError(f"Report '{path}' is not a text (JSON) file") from None
    except json.JSONDecodeError as error:
        raise RagdollError(f"Report '{path}' is not valid JSON (truncated?): {error}") from None
    if not isinstance(report, dict) or "version" not in report:
        raise RagdollError(f"'{path}' is not a bake report (it has no 'version')")
    if report.get("kind") == "sweep":
        return _sweep_reports(path, report)
    if report["version"] != REPORT_VERSION:
        raise RagdollError(f"Report '{path}' is version {report['version']!r}; this version of "
                           f"Active Ragdoll plots version {REPORT_VERSION} reports: bake again")
    characters = report.get("characters")
    if isinstance(characters, list) and characters:
        return [_checked(path, character) for character in characters]
    return [_checked(path, report)]


def _sweep_reports(path, summary):
    """The reports of every variant of the sweep summary ``path`` (files beside it)."""
    folder = os.path.dirname(os.path.abspath(path))
    reports = []
    try:
        names = list(dict.fromkeys(row["report"] for row in summary["variants"]))
    except (KeyError, TypeError):
        raise RagdollError(f"Sweep summary '{path}' is incomplete: it lists no variant "
                           "reports") from None
    for name in names:
        found = os.path.join(folder, name)
        if not os.path.isfile(found):
            raise RagdollError(f"Sweep summary '{path}' names the report '{name}', which is "
                               f"missing from {folder}: keep the variant reports beside it")
        reports += read_report(found)
    return reports


def _checked(path, report):
    """``report`` if it has every per-frame series the plot needs, else RagdollError."""
    try:
        frames = int(report["frames"])
        float(report["fps"])
        int(report["frame_start"])
        lengths = {key: len(report[section][key]) for section, key, _, _ in PANELS}
    except (KeyError, TypeError, ValueError) as error:
        raise RagdollError(f"Report '{path}' is incomplete: {error} is missing or "
                           "malformed") from None
    wrong = [key for key, length in lengths.items() if length != frames]
    if wrong:
        raise RagdollError(f"Report '{path}' is inconsistent: {', '.join(wrong)} does not have "
                           f"one value per frame ({frames})")
    return report


def default_label(path, report, shared=False):
    """Legend text of a report: its file name (and armature, for a shared bake) and what it
    carried."""
    name = os.path.splitext(os.path.basename(path))[0]
    if "variant" in report:
        name = report["variant"]["label"]
    if shared:
        name = f"{name}: {report.get('armature', '?')}"
    load = report.get("load")
    carried = f"{load['mass_kg']:g} kg load" if load else "no load"
    fell = f", fell at frame {report['fall_frame']}" if report.get("fell") else ""
    return f"{name} ({carried}{fell})"


def series(report, section, key):
    """(times_s (F,), values (F,)) of one per-frame series; None values become NaN (gaps)."""
    frames = report["frame_start"] + np.arange(report["frames"])
    values = np.array([np.nan if v is None else v for v in report[section][key]], dtype=float)
    return frames / float(report["fps"]), values


def plot_reports(reports, labels, path, size_px=DEFAULT_SIZE_PX):
    """Write a PNG of ``size_px`` (width, height) pixels with one curve per report.

    Args:
        reports: bake reports (see read_report).
        labels: legend text per report.
        path: PNG file to write (it is written directly: callers write atomically).
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise RagdollError("The plot needs matplotlib: install it into the Python that runs "
                           "active_ragdoll (pip install matplotlib)") from None
    width, height = size_px
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(PANELS), 1, sharex=True)
    for (section, key, label, reference), ax in zip(PANELS, axes):
        for report, text in zip(reports, labels):
            times, values = series(report, section, key)
            line, = ax.plot(times, values, linewidth=1.4, label=text)
            if reference is not None and reference in report[section]:
                ax.plot(*series(report, section, reference), linestyle="--", linewidth=0.8,
                        color=line.get_color())
            if report.get("fell"):
                fall = report["fall_frame"] - report["frame_start"]
                ax.plot(times[fall], values[fall], "x", color=line.get_color(), markersize=9)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    fell = ", x: fell" if any(report.get("fell") for report in reports) else ""
    axes[0].set_title(f"Tracking of {', '.join(sorted({r['armature'] for r in reports}))}"
                      f" (dashed: the animation{fell})")
    axes[0].legend(loc="upper left", fontsize="small")
    axes[-1].set_xlabel("time (s) = frame / fps")
    figure.tight_layout()
    figure.savefig(path, format="png", dpi=DPI)
