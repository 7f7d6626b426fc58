"""Bake every corpus clip with default settings and write docs/CORPUS.md (``make corpus``).

    python tools/corpus_report.py                   # all 20 clips, 2 at a time
    python tools/corpus_report.py --only humanoid3d_walk --jobs 1   # that row again
    python tools/corpus_report.py --compare leg_pull=0   # plus the everyday clips with it

Builds the scenes first where .cache/corpus/ lacks them (tools/mocap_corpus.py), then bakes
each in its own process with the command line (``bake`` and ``render --view side``), and
writes docs/CORPUS.md (one row per clip), docs/corpus/figures.json (the same figures, for
machines) and docs/corpus/<clip>.png (the animation above, the physics below, from the side).
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS_DIR = os.path.join(ROOT, ".cache", "corpus")
DOCS = os.path.join(ROOT, "docs")
SHEETS = os.path.join(DOCS, "corpus")
SHEET_FRAMES = 6
SHEET_WIDTH_PX = 1200          # the flattened sheet is scaled to this width (6 tiles)

# Issue #24's groups: the everyday clips carry the targets, the acrobatic ones only have to
# bake cleanly. Names here are the report's, never the control's.
EVERYDAY = ("humanoid3d_walk", "humanoid3d_run", "walker_0walk_forward", "walker_turn_left0",
            "walker_turn_left1", "walker_turn_right0", "walker_turn_right1", "humanoid3d_jump",
            "humanoid3d_kick", "humanoid3d_punch", "humanoid3d_spin", "humanoid3d_dance_a",
            "humanoid3d_dance_b", "humanoid3d_crawl", "humanoid3d_getup_facedown",
            "humanoid3d_getup_faceup")
ACROBATIC = ("humanoid3d_spinkick", "humanoid3d_cartwheel", "humanoid3d_backflip",
             "humanoid3d_roll")


def _run(command, what):
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if result.returncode:
        tail = (result.stderr or result.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"{what} failed: {' | '.join(tail)}")
    return result.stdout


def bake_clip(clip, work_dir, setting=None):
    """Bake and render one clip (with ``setting``, a ``KEY=VALUE`` of ``--set``, baked
    only, with no sheet); return its figures (dict)."""
    scene = os.path.join(CORPUS_DIR, f"{clip}.blend")
    tag = clip if setting is None else f"{clip}_{setting.replace('=', '_')}"
    baked = os.path.join(work_dir, f"{tag}.blend")
    report_path = os.path.join(work_dir, f"{tag}.json")
    started = time.perf_counter()
    _run([sys.executable, "-m", "active_ragdoll", "bake", scene, "--out", baked,
          "--report", report_path] + ([] if setting is None else ["--set", setting]),
         f"baking {clip}")
    bake_s = time.perf_counter() - started
    if setting is not None:
        with open(report_path) as handle:
            return figures(json.load(handle), bake_s)
    sheet = os.path.join(work_dir, f"{clip}_rgba.png")
    _run([sys.executable, "-m", "active_ragdoll", "render", baked, "--view", "side",
          "--out", sheet], f"rendering {clip}")
    _flatten(sheet, os.path.join(SHEETS, f"{clip}.png"))
    with open(report_path) as handle:
        report = json.load(handle)
    return figures(report, bake_s)


def _flatten(source, destination):
    """The sheet on white, scaled to SHEET_WIDTH_PX wide, as an optimised RGB PNG."""
    image = Image.open(source).convert("RGBA")
    white = Image.new("RGBA", image.size, (255, 255, 255, 255))
    flat = Image.alpha_composite(white, image).convert("RGB")
    height = round(flat.height * SHEET_WIDTH_PX / flat.width)
    flat.resize((SHEET_WIDTH_PX, height), Image.LANCZOS).save(destination, optimize=True)


def figures(report, bake_s):
    """The corpus figures of one bake report."""
    help_, feet, pelvis = report["external_help"], report["feet"] or {}, report["pelvis"]
    slip, own = feet.get("slip_cm_per_frame"), feet.get("animation_slip_cm_per_frame")
    height = feet.get("animation_height_above_floor_cm")
    return {
        "frames": report["frames"],
        "fps": round(1.0 / (report["substeps"] * report["physics_dt_s"])),
        "pin_force_fraction_of_weight_mean": help_["mean_fraction_of_weight"],
        "pin_torque_nm_mean": help_["mean_torque_nm"],
        "ground_share_planted": help_["ground_share_planted"],
        "pelvis_error_cm_mean": pelvis["mean_error_cm"],
        "pelvis_error_cm_max": pelvis["max_error_cm"],
        "pelvis_drift_cm": pelvis["drift_cm"],
        "mean_joint_error_rad": report["tracking"]["mean_joint_error_rad"],
        "planted_foot_frames": feet.get("planted_foot_frames", 0),
        "slip_cm_per_frame_mean": slip["mean"] if slip else None,
        "animation_slip_cm_per_frame_mean": own["mean"] if own else None,
        "frames_without_foot_down": feet.get("frames_without_contact"),
        "animation_height_above_floor_cm_median": height["median"] if height else None,
        "fell": bool(report["fell"]),
        "fall_frame": report["fall_frame"],
        "bake_seconds": round(bake_s, 1),
    }


def _number(value, digits):
    return "-" if value is None else f"{value:.{digits}f}"


def table(results):
    """A Markdown table of CORPUS.md, everyday clips first."""
    lines = ["| clip | frames (fps) | pin force / weight | pin torque, N·m | pelvis error, cm: "
             "mean / max / drift | joint error, rad | planted-foot slip, cm/frame (the "
             "clip's own) | frames with no foot down | animation above the floor, cm | fell |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for clip in [c for c in EVERYDAY + ACROBATIC if c in results]:
        f = results[clip]
        fell = f"yes, frame {f['fall_frame']}" if f["fell"] else "no"
        lines.append(
            f"| {clip} | {f['frames']} ({f['fps']}) "
            f"| {_number(f['pin_force_fraction_of_weight_mean'], 2)} "
            f"| {_number(f['pin_torque_nm_mean'], 0)} "
            f"| {_number(f['pelvis_error_cm_mean'], 1)} / {_number(f['pelvis_error_cm_max'], 1)}"
            f" / {_number(f['pelvis_drift_cm'], 1)} "
            f"| {_number(f['mean_joint_error_rad'], 3)} "
            f"| {_number(f['slip_cm_per_frame_mean'], 2)} "
            f"({_number(f['animation_slip_cm_per_frame_mean'], 2)}) "
            f"| {f['frames_without_foot_down']} "
            f"| {_number(f.get('animation_height_above_floor_cm_median'), 1)} | {fell} |")
    return "\n".join(lines)


def _median(values):
    values = sorted(v for v in values if v is not None)
    if not values:
        return None
    middle = len(values) // 2
    return values[middle] if len(values) % 2 else 0.5 * (values[middle - 1] + values[middle])


def comparison(compared, setting):
    """The CORPUS.md section of the everyday clips baked with ``setting`` (or '')."""
    if not compared:
        return ""
    median = _median([compared[c]["pin_force_fraction_of_weight_mean"] for c in compared])
    return f"""
## With `{setting}`

The everyday clips baked again with `--set {setting}` (docs/SETTINGS.md), everything else
default. Median pin force: {_number(median, 2)} of the weight.

{table(compared)}
"""


def write_docs(results, commit, elapsed_s, compared=None, setting=""):
    everyday = [results[c]["pin_force_fraction_of_weight_mean"] for c in EVERYDAY
                if c in results]
    median = _median(everyday)
    sheets = "\n\n".join(f"**{clip}**\n\n![{clip}](corpus/{clip}.png)"
                         for clip in EVERYDAY + ACROBATIC if clip in results)
    text = f"""# The motion-capture corpus

DeepMimic's 20 motion-capture clips (the pybullet 3.2.7 wheel's `humanoid3d_*` and `walker/*`),
each made into a scene by `tools/mocap_corpus.py` (`make corpus-scenes`: an armature with
Mixamo-style names built from the URDF, Z up, at the clip's own frame rate, a looping clip
repeated 4 times with the turn and the offset carried on, its lowest point on the ground) and
baked once with default settings by `make corpus` (`tools/corpus_report.py`), at commit
`{commit}`. The figures are in [corpus/figures.json](corpus/figures.json).

- **Pin force / weight**: the mean force of the root pin over the character's weight;
  **pin torque**: its mean torque.
- **Pelvis error**: the horizontal distance between the baked and the animated pelvis, per
  frame: its mean, max, and drift (the mean over the last second minus that over the first).
- **Joint error**: the mean angle between the baked and the animated joints.
- **Planted-foot slip**: how far a planted sole point of the baked foot moves per frame, over
  the frames where the animation's foot is planted (`physics/feet/planted_feet.py`: a sole point
  within 3 cm of the lowest it gets in a second, moving less than 1 cm per frame, with
  hysteresis); in brackets the animation's own slip over the same frames.
- **Frames with no foot down**: frames where the animation has a foot planted and no baked
  sole touches anything.
- **Animation above the floor**: how high the animation stands above its floor where it
  has a foot planted, measured with the ragdoll's own capsules (the median of the animated
  body's lowest point over those frames). The baked body stands on the floor, so the pin
  holds it up toward an animation that hovers (raised 5 cm, the sample walk's pin force goes
  from 0.10 to 0.20 of the weight), and the bake warns above 2 cm.

The everyday clips come first, the acrobatic ones (spinkick, cartwheel, backflip, roll) last.
A looping clip (all but kick, punch and the get-ups) is baked over its 4 cycles. Median pin
force over the everyday clips: {_number(median, 2)} of the weight. `make corpus` took
{elapsed_s / 60.0:.1f} min on 2 cores.

{table(results)}
{comparison(compared, setting)}
## Contact sheets

The animation above, the physics below, from the side; six frames across the clip.

{sheets}
"""
    with open(os.path.join(DOCS, "CORPUS.md"), "w") as handle:
        handle.write(text)
    with open(os.path.join(SHEETS, "figures.json"), "w") as handle:
        json.dump({"commit": commit, "settings": "defaults",
                   "median_pin_force_fraction_everyday": median, "clips": results,
                   "compared": {"setting": setting, "clips": compared or {}}},
                  handle, indent=1, sort_keys=True)
        handle.write("\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", help="bake only this clip (repeatable)")
    parser.add_argument("--jobs", type=int, default=2, help="bakes at a time (default 2)")
    parser.add_argument("--compare", metavar="KEY=VALUE",
                        help="bake the everyday clips again with this --set, for a second table")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    clips = args.only or list(EVERYDAY + ACROBATIC)
    missing = [c for c in clips if not os.path.exists(os.path.join(CORPUS_DIR, f"{c}.blend"))]
    if missing:
        command = [sys.executable, os.path.join(ROOT, "tools", "mocap_corpus.py")]
        _run(command + [arg for clip in missing for arg in ("--only", clip)], "building scenes")
    os.makedirs(SHEETS, exist_ok=True)
    work_dir = tempfile.mkdtemp(prefix="corpus_")
    results = {}
    try:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = {clip: pool.submit(bake_clip, clip, work_dir) for clip in clips}
            again = {clip: pool.submit(bake_clip, clip, work_dir, args.compare)
                     for clip in clips if args.compare and clip in EVERYDAY}
            for clip, future in futures.items():
                results[clip] = future.result()
                print(f"{clip}: pin {results[clip]['pin_force_fraction_of_weight_mean']:.2f} "
                      f"of the weight, pelvis error {results[clip]['pelvis_error_cm_mean']:.1f}"
                      f" cm", flush=True)
        compared = {clip: future.result() for clip, future in again.items()}
    finally:
        shutil.rmtree(work_dir, ignore_errors=True)
    kept = os.path.join(SHEETS, "figures.json")
    if args.only and os.path.exists(kept):
        with open(kept) as handle:
            results = {**json.load(handle)["clips"], **results}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip() or "unknown"
    write_docs(results, commit, time.perf_counter() - started, compared, args.compare or "")
    print(f"wrote {os.path.join(DOCS, 'CORPUS.md')} and {SHEETS}/ "
          f"in {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
