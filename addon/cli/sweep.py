"""``bake --sweep``: every variant baked in its own process, merged into one .blend with a
report per variant and a sweep summary."""

import json
import os
import sys
import tempfile
import time

from ...physics import RagdollError
from ..bake import REPORT_VERSION
from ..report_json import strict_json
from ..safe_output import OutputFiles
from ..variants import (check_count, default_jobs, expand, label, parse_sweeps, run_local,
                       set_arguments, variant_count)
from .command_base import (UsageError, check_outputs, end_progress_line, open_scene,
                           save_blend, sha256)
from .sweep_merge import merge_variants

SUMMARY_KIND = "sweep"


def output_paths(out, summary, count):
    """(summary path, [variant report paths]) beside ``out``."""
    summary = summary or f"{os.path.splitext(out)[0]}_sweep.json"
    stem = os.path.splitext(summary)[0]
    return summary, [f"{stem}_v{index + 1}.json" for index in range(count)]


def common_arguments(options, overrides):
    """Bake arguments every variant shares: armatures, range, get-up actions and the --set
    values (``options``: a BakeOptions)."""
    arguments = []
    for name in options.armatures:
        arguments += ["--armature", name]
    if options.start is not None:
        arguments += ["--start", str(options.start)]
    if options.end is not None:
        arguments += ["--end", str(options.end)]
    for side, action in (("back", options.get_up_back), ("front", options.get_up_front)):
        if action is not None:
            arguments += [f"--get-up-{side}", action]
    return arguments + set_arguments(overrides)


def sweep_bake(options, overrides):
    """Run ``bake --sweep`` (``options``: a BakeOptions, ``overrides``: the --set values);
    returns the exit status."""
    sweeps = parse_sweeps(options.sweeps)
    both = sorted(set(overrides) & {key for key, _ in sweeps})
    if both:
        raise UsageError(f"{', '.join(both)} is given to both --set and --sweep: use one")
    count = variant_count(sweeps)
    check_count(count, options.yes)
    jobs = default_jobs() if options.jobs is None else options.jobs
    if jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {jobs}")
    if options.start is not None and options.end is not None and options.end <= options.start:
        raise UsageError(f"--end {options.end} must be after --start {options.start}")
    variants = expand(sweeps)
    labels = [label(values) for values in variants]
    out = options.out or f"{os.path.splitext(options.scene)[0]}_baked.blend"
    summary, reports = output_paths(out, options.report, count)
    outputs = [("--out", out), ("the sweep summary", summary)] + [
        (f"the report of {text}", path) for text, path in zip(labels, reports)]
    check_outputs([("the scene", options.scene)], outputs)
    if not os.path.isfile(options.scene):
        raise RagdollError(f"Scene file '{options.scene}' does not exist")

    common = common_arguments(options, overrides)
    tasks = [(options.scene, common + set_arguments(values)) for values in variants]
    with OutputFiles([path for _, path in outputs], "bake --sweep") as files:
        results = run_variants(tasks, labels, jobs, options.scheduler)
        rows = write_sweep(options.scene, files, out, summary, reports, variants, labels, results)
        files.commit()
    print_table(rows)
    print(f"wrote {out}, {summary} and {count} variant report{'s' if count > 1 else ''}")
    return 0


def run_variants(tasks, labels, jobs, scheduler=None):
    """Bake every task (retrying a failed one once); returns the results in order, or raises
    RagdollError naming every variant that failed."""
    progress = Progress(len(tasks), None if scheduler else jobs)
    if scheduler:
        from .cluster import run_on_cluster

        results = run_on_cluster(scheduler, tasks, progress.done, progress.running)
    else:
        results = run_local(tasks, jobs, progress.done)
    progress.finish()
    failed = [f"{text}: {result}" for text, result in zip(labels, results)
              if isinstance(result, Exception)]
    if failed:
        raise RagdollError(f"{len(failed)} of {len(tasks)} variants failed: " + "; ".join(failed))
    return results


class Progress:
    """The progress line: variants done / total, running, failed, ETA. ``jobs``: the bakes
    at once of the local pool, or None where the runner reports what runs (``running``)."""

    def __init__(self, total, jobs, stream=sys.stderr):
        self.total, self.jobs, self.finished, self.failed = total, jobs, 0, 0
        self.reported_running = 0
        self.started, self.stream = time.monotonic(), stream
        self.show()

    def done(self, index, result):
        self.finished += 1
        self.failed += isinstance(result, Exception)
        self.show()

    def running(self, count):
        """Show ``count`` variants running (a cluster's workers report when a bake starts)."""
        self.reported_running = count
        self.show()

    def show(self):
        running = (self.reported_running if self.jobs is None
                   else min(self.jobs, self.total - self.finished))
        elapsed = time.monotonic() - self.started
        eta = (f"{elapsed / self.finished * (self.total - self.finished):.0f} s"
               if self.finished else "?")
        print(f"\rvariants: {self.finished}/{self.total} done, {running} running, "
              f"{self.failed} failed, "
              f"ETA {eta}   ", end="", file=self.stream, flush=True)

    def finish(self):
        print(file=self.stream)


def write_sweep(scene, files, out, summary, report_paths, variants, labels, results):
    """Merge the variants into ``out`` and write their reports and the summary through
    ``files``; returns the summary's rows."""
    with tempfile.TemporaryDirectory(prefix="ragdoll-sweep-") as folder:
        blends = [variant_blend_file(result, folder, index)
                  for index, result in enumerate(results)]
        open_scene(blends[0])
        renamed = merge_variants(blends, labels)
        saved = files.write(out, lambda path: save_blend(path, out))
    checksum = sha256(saved)
    rows = []
    for index, (values, text, result, path) in enumerate(
            zip(variants, labels, results, report_paths)):
        content = json.loads(result["report"])
        characters = content.get("characters") or [content]
        for report in characters:
            report["variant"] = {"label": text, "values": values}
            report["output_blend"] = os.path.abspath(out)
            report["output_blend_sha256"] = checksum
            report["output_action"] = renamed[report["output_action"]][index]
            load = report.get("load")
            if load and "output_action" in load:
                load["output_action"] = renamed[load["output_action"]][index]
            rows.append(summary_row(text, values, report, result["seconds"], path,
                                    len(characters) > 1))
        _write_json(files, path, content)
    _write_json(files, summary, {
        "version": REPORT_VERSION, "kind": SUMMARY_KIND, "scene": os.path.abspath(scene),
        "output_blend": os.path.abspath(out), "output_blend_sha256": checksum,
        "sweep": {key: [v[key] for v in variants] for key in variants[0]},
        "variants": rows})
    return rows


def variant_blend_file(result, folder, index):
    """The path of a variant's .blend: the file it is kept in (``result["blend_file"]``, see
    batch.py), or its ``result["blend"]`` bytes written into ``folder``."""
    if "blend_file" in result:
        return result["blend_file"]
    path = os.path.join(folder, f"variant{index + 1}.blend")
    with open(path, "wb") as stream:
        stream.write(result["blend"])
    return path


def summary_row(text, values, report, seconds, path, shared):
    """One summary row of a variant's (character's) report."""
    tracking, load = report["tracking"], report.get("load")
    row = {"variant": text, "values": values, "report": os.path.basename(path),
           "mean_joint_error_rad": tracking["mean_joint_error_rad"],
           "max_joint_error_rad": tracking["max_joint_error_rad"],
           "fell": bool(report["fell"]),
           "held_frames": load["held_frames"] if load else None,
           "time_s": round(seconds, 3)}
    if shared:
        row["armature"] = report["armature"]
    return row


def _write_json(files, path, content):
    def write(temporary):
        with open(temporary, "w", encoding="utf-8") as stream:
            stream.write(strict_json(content, indent=1))
    files.write(path, write)


def print_table(rows):
    """The summary as a table on stdout."""
    end_progress_line()
    header = ("variant", "mean err rad", "max err rad", "fell", "held frames", "time s")
    lines = [(row["variant"] + (f" {row['armature']}" if "armature" in row else ""),
              f"{row['mean_joint_error_rad']:.4f}", f"{row['max_joint_error_rad']:.4f}",
              "yes" if row["fell"] else "no",
              "-" if row["held_frames"] is None else str(row["held_frames"]),
              f"{row['time_s']:.1f}") for row in rows]
    widths = [max(len(cells[column]) for cells in [header] + lines)
              for column in range(len(header))]
    for cells in [header] + lines:
        print("  ".join(cell.ljust(width) for cell, width in zip(cells, widths)).rstrip())
