"""Benchmark: a 1000-frame bake of the sample walk against pure MuJoCo stepping, the peer,
frame-count scaling and several characters in one world.

Prints one table and exits non-zero when any target is missed ("target missed" is printed
next to it):

* bake / pure physics (the floor: ``mj_step`` on the same model for the same number of
  steps) <= TARGET_RATIO;
* the default bake (the legs carry the body) / the same bake with the root pin doing it all
  (assist 1) <= LEGS_TARGET_RATIO;
* live handler median <= LIVE_TARGET_MS; peer / bake >= PEER_TARGET_RATIO;
* 4000-frame cost per frame within SCALING_TOLERANCE of 1000-frame;
* time per character-frame of CHARACTER_COUNTS walkers in one world growing by at most
  CHARACTER_GROWTH from the first count to the last;
* a 4-variant sweep on the local pool at most SWEEP_TARGET_RATIO x (one bake) x
  ceil(4 / cores), both command lines timed side by side.

Numbers are medians of several runs in this process; machines are noisy, so the ratio of two
figures measured side by side is what to compare, not absolute times.

Measured in their own processes:
  * the peer: Blender's own rigid-body ragdoll of the same bodies (bench/peer_rigidbody.py):
    point-cache bake (c1), ``bake_to_keyframes`` (c2), total (c), and c / a, where a is this
    process's median bake total; target c/a >= PEER_TARGET_RATIO.
  * scaling (bench/bench_scaling.py): our bake at 250, 1000 and 4000 frames, ms per frame
    and its ratio to the 1000-frame child's; target 4000-vs-1000 within SCALING_TOLERANCE;
    peak RSS of the 4000-frame process and the tracemalloc peak of a 4000-frame bake.

Run: ``make bench`` (or ``.venv/bin/python bench/bench_bake.py [--frames N] [--runs N]``).
"""

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ragdoll-bench-"))
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import bpy  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout  # noqa: E402

import active_ragdoll  # noqa: E402
from active_ragdoll.addon import live  # noqa: E402
from active_ragdoll.addon.bake import bake, bake_together  # noqa: E402
from active_ragdoll.addon.frame_reader import FrameReader  # noqa: E402
from active_ragdoll.addon.session import RagdollSession  # noqa: E402
from active_ragdoll.physics.config import SETTINGS_BY_NAME  # noqa: E402
from sample_scenes.build import add_humanoid_copy, build_walk_scene  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_scaling import run_json, run_scaling  # noqa: E402

TARGET_RATIO = 1.3
LEGS_TARGET_RATIO = 1.3  # the legs carrying the body / the root pin doing it all (assist 1)
SWEEP_VARIANTS = ("kp=600,700,800,900",)  # 4 variants
SWEEP_TARGET_RATIO = 1.2  # sweep / (one bake x ceil(variants / cores)), at most
LIVE_TARGET_MS = 2.0
PEER_TARGET_RATIO = 10.0  # Blender's rigid-body bake + bake_to_keyframes / our bake, at least
SCALING_FRAMES = (250, 1000, 4000)
SCALING_TOLERANCE = 0.10  # 4000-frame ms/frame within 10% of the 1000-frame one
CHARACTER_COUNTS = (1, 4, 8)
CHARACTER_FRAMES = 240
CHARACTER_SPACING_M = 3.0  # walkers side by side, out of reach of each other (no touching)
CHARACTER_GROWTH = 0.25  # time per character-frame, 8 characters vs 1, at most +25%


def side_rows(peer, scaling, ours_s, pure_s):
    """Table rows of the peer and scaling figures (``pure_s``: the floor, b)."""
    rows = []
    if peer is not None:
        c1, c2, c = peer["cache_s"], peer["bake_to_keyframes_s"], peer["total_s"]
        ratio = c / ours_s
        rows += [
            ("peer: Blender rigid body", f"{peer['bodies']} bodies",
             f"{peer['constraints']} GENERIC_SPRING, {peer['substeps_per_frame']} substeps/frame,"
             f" {peer['solver_iterations']} iterations, {peer['frames']} frames"),
            ("  (c1) cache bake", f"{c1:.3f} s", f"{c1 / peer['frames'] * 1e3:.3f} ms/frame"),
            ("  (c2) bake_to_keyframes", f"{c2:.3f} s",
             f"{c2 / peer['frames'] * 1e3:.3f} ms/frame"),
            ("  (c) peer total", f"{c:.3f} s", f"{c / peer['frames'] * 1e3:.3f} ms/frame"),
            ("peer / our bake (c/a)", f"{ratio:.2f}x",
             f"target >= {PEER_TARGET_RATIO:g}x" + ("" if ratio >= PEER_TARGET_RATIO
                                                     else "  target missed")),
            ("peer / pure mj_step (c/b)", f"{c / pure_s:.2f}x",
             "the most c/a any bake stepping this model can reach"),
        ]
    if scaling:
        reference = scaling[1000]["ms_per_frame"]
        for frames, result in scaling.items():
            phase = {key: value / frames * 1e3 for key, value in result["best_timing_s"].items()}
            rows.append((f"our bake, {frames} frames", f"{result['best_s']:.3f} s",
                         f"{result['ms_per_frame']:.3f} ms/frame, "
                         f"{result['ms_per_frame'] / reference:.3f}x of 1000 frames' "
                         f"(physics {phase['physics']:.3f}, reads {phase['blender']:.3f}, "
                         f"keys {phase['keys']:.3f}; own process, best of "
                         f"{len(result['runs_s'])})"))
        largest = scaling[max(scaling)]
        drift = largest["ms_per_frame"] / reference - 1.0
        rows.append((f"{max(scaling)} vs 1000 per frame", f"{drift * 100:+.1f}%",
                     f"target within {SCALING_TOLERANCE * 100:g}%"
                     + ("" if abs(drift) <= SCALING_TOLERANCE else "  target missed")))
        traced = largest.get("tracemalloc_peak_mib")
        rows.append((f"peak RSS, {max(scaling)} frames",
                     f"{largest['peak_rss_after_bake_mib']:.0f} MiB",
                     f"{largest['rss_before_bake_mib']:.0f} MiB before the bake"
                     + (f"; Python allocations peak {traced:.0f} MiB (tracemalloc)"
                        if traced is not None else "")))
    return rows


def sweep_seconds(runs):
    """(one bake, a 4-variant sweep) in seconds: the command line on the sample walk, each
    in its own process (start-up included), medians of ``runs``; the sweep on the local
    pool, one bake per core."""
    scene = os.path.join(REPO, "sample_scenes", "walk.blend")
    command = [sys.executable, "-m", "active_ragdoll", "bake", scene, "--bake-to", "physics"]
    with tempfile.TemporaryDirectory(prefix="ragdoll-bench-sweep-") as folder:
        def timed(extra):
            started = time.perf_counter()
            subprocess.run(command + ["--out", os.path.join(folder, "out.blend")] + extra,
                           cwd=REPO, check=True, capture_output=True)
            return time.perf_counter() - started
        one = statistics.median(timed([]) for _ in range(runs))
        sweep = statistics.median(
            timed([arg for value in SWEEP_VARIANTS for arg in ("--sweep", value)])
            for _ in range(runs))
    return one, sweep


def many_characters(counts, frames, runs):
    """{count: {"total_s", "physics_s", "us_per_character_frame"}}: ``count`` sample walkers
    side by side, baked together in one world (medians of ``runs`` bakes)."""
    results = {}
    for count in counts:
        bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
        walker = build_walk_scene(duration_s=frames / 24, fps=24)
        sources = [walker] + [add_humanoid_copy(walker, f"Walker{index}",
                                                (CHARACTER_SPACING_M * index, 0.0, 0.0))
                              for index in range(1, count)]
        scene = bpy.context.scene
        scene.frame_end = scene.frame_start + frames - 1
        timings = [bake_together(sources, scene)[0]["timing_s"] for _ in range(runs)]
        total = statistics.median(t["total"] for t in timings)
        results[count] = {"total_s": total,
                          "physics_s": statistics.median(t["physics"] for t in timings),
                          "us_per_character_frame": total / (count * frames) * 1e6}
    return results


def character_rows(characters):
    """Table rows of the many-characters figures, and the growth from fewest to most."""
    fewest, most = min(characters), max(characters)
    reference = characters[fewest]["us_per_character_frame"]
    rows = []
    for count, result in characters.items():
        rows.append((f"{count} character{'s' if count > 1 else ''}, one world",
                     f"{result['total_s']:.3f} s",
                     f"{result['us_per_character_frame'] / 1e3:.3f} ms per character-frame, "
                     f"{result['us_per_character_frame'] / reference:.2f}x of {fewest}'s "
                     f"(physics {result['physics_s']:.3f} s)"))
    growth = characters[most]["us_per_character_frame"] / reference - 1.0
    rows.append((f"{most} vs {fewest} per character-frame", f"{growth * 100:+.1f}%",
                 f"target at most +{CHARACTER_GROWTH * 100:g}%"
                 + ("" if growth <= CHARACTER_GROWTH else "  target missed")))
    return rows, growth


def pure_stepping_s(source, scene, frames):
    """Seconds MuJoCo alone needs for the bake's steps: the same model, initial state and
    control sequence, rolled out in C by ``mujoco.rollout`` (no Python per step).
    """
    session = RagdollSession(source, scene)
    frame_numbers = np.arange(scene.frame_start, scene.frame_start + frames)
    reader = FrameReader([session], [source], scene, frame_numbers)
    reader.read(0, len(frame_numbers))
    targets = reader.characters()[0].targets
    simulation = session.simulation
    simulation.reset(scene.frame_start, targets[0])
    controls = simulation.control_rows(targets[:-1], targets[1:]).reshape(-1, simulation.model.nu)
    model, data = simulation.model, simulation.data
    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.empty(mujoco.mj_stateSize(model, state_spec))
    mujoco.mj_getState(model, data, initial, state_spec)
    started = time.perf_counter()
    rollout.rollout(model, data, initial, controls[None])
    return time.perf_counter() - started, len(controls)


def live_handler_ms(source, scene, frames):
    """Per-frame milliseconds spent in the live preview handler while playing forward."""
    scene.frame_set(scene.frame_start)
    live.start(source, scene)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    timings = []
    for frame in range(scene.frame_start + 1, scene.frame_start + frames):
        with live.suspended():
            scene.frame_set(frame)
        started = time.perf_counter()
        live.on_frame_change(scene, depsgraph)
        timings.append((time.perf_counter() - started) * 1e3)
    source.active_ragdoll.live = False
    return timings


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--no-peer", action="store_true",
                        help="skip Blender's rigid-body peer (bench/peer_rigidbody.py)")
    parser.add_argument("--no-scaling", action="store_true",
                        help="skip the 250/1000/4000-frame bakes (bench/bench_scaling.py)")
    parser.add_argument("--no-characters", action="store_true",
                        help="skip the 1/4/8-character bakes")
    parser.add_argument("--no-sweep", action="store_true",
                        help="skip the one-bake / 4-variant-sweep command lines")
    args = parser.parse_args()

    # Separate processes first, one at a time, so nothing else runs while they are timed.
    peer = None if args.no_peer else run_json(
        [os.path.join(REPO, "bench", "peer_rigidbody.py"), "--frames", str(args.frames)],
        "PEER_JSON")
    scaling = None if args.no_scaling else run_scaling(SCALING_FRAMES, trace_largest=True)
    sweep = None if args.no_sweep else sweep_seconds(args.runs)

    active_ragdoll.register()
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    fps = 24
    source = build_walk_scene(duration_s=args.frames / fps, fps=fps)
    scene = bpy.context.scene
    scene.frame_end = scene.frame_start + args.frames - 1

    reports = [bake(source, scene) for _ in range(args.runs)]
    source.active_ragdoll.assist = 1.0
    pin_reports = [bake(source, scene) for _ in range(args.runs)]
    source.active_ragdoll.assist = SETTINGS_BY_NAME["assist"].default
    pin_total = statistics.median(r["timing_s"]["total"] for r in pin_reports)
    pure_runs = [pure_stepping_s(source, scene, args.frames) for _ in range(args.runs)]
    pure = statistics.median(seconds for seconds, _ in pure_runs)
    steps = pure_runs[0][1]
    timing = {key: statistics.median(r["timing_s"][key] for r in reports)
              for key in ("total", "physics", "blender", "keys")}
    live_ms = live_handler_ms(source, scene, min(240, args.frames))
    characters = None if args.no_characters else many_characters(
        CHARACTER_COUNTS, CHARACTER_FRAMES, args.runs)
    ratio = timing["total"] / pure
    frames = reports[0]["frames"]

    rows = [
        ("frames", f"{frames}", ""),
        ("physics steps", f"{steps}", f"{reports[0]['substeps']} per frame, "
                                      f"dt {reports[0]['physics_dt_s'] * 1e3:.3f} ms"),
        ("bake total", f"{timing['total']:.3f} s", f"{timing['total'] / frames * 1e3:.3f} ms/frame"),
        ("  physics (worker thread)", f"{timing['physics']:.3f} s",
         f"{timing['physics'] / frames * 1e3:.3f} ms/frame"),
        ("  blender reads (overlapped)", f"{timing['blender']:.3f} s",
         f"{timing['blender'] / frames * 1e3:.3f} ms/frame, in the main thread while the "
         "physics steps"),
        ("  key writing", f"{timing['keys']:.3f} s", f"{timing['keys'] / frames * 1e3:.3f} ms/frame"),
        ("bake, root pin does it all", f"{pin_total:.3f} s",
         f"{pin_total / frames * 1e3:.3f} ms/frame (assist 1, the control before the legs "
         "carried the body)"),
        ("legs carry / root pin", f"{timing['total'] / pin_total:.2f}x",
         f"target <= {LEGS_TARGET_RATIO}x (stepped one frame at a time, the legs' springs "
         "set from the contacts)"),
        ("pure mj_step", f"{pure:.3f} s", f"{pure / steps * 1e6:.1f} us/step"),
        ("bake / pure mj_step", f"{ratio:.2f}x", f"target <= {TARGET_RATIO}x"),
        ("live handler median", f"{np.median(live_ms):.2f} ms", f"target <= {LIVE_TARGET_MS} ms"),
        ("live handler p95", f"{np.percentile(live_ms, 95):.2f} ms", ""),
        ("mean joint error", f"{reports[0]['tracking']['mean_joint_error_rad']:.4f} rad",
         "fell" if reports[0]["fell"] else "did not fall"),
    ]
    rows += side_rows(peer, scaling, timing["total"], pure)
    if sweep is not None:
        one, swept = sweep
        variants = 4
        allowed = SWEEP_TARGET_RATIO * one * math.ceil(variants / (os.cpu_count() or 1))
        rows += [("one bake, command line", f"{one:.3f} s", "the sample walk, own process"),
                 (f"{variants}-variant sweep", f"{swept:.3f} s",
                  f"{swept / allowed * SWEEP_TARGET_RATIO:.2f}x of one bake x "
                  f"ceil({variants}/{os.cpu_count()} cores); target <= {SWEEP_TARGET_RATIO}x"
                  + ("" if swept <= allowed else "  target missed"))]
    if characters:
        extra, growth = character_rows(characters)
        rows += extra
    width = max(len(row[0]) for row in rows)
    print(f"Active Ragdoll bake benchmark (median of {args.runs} runs)")
    for name, value, note in rows:
        print(f"  {name:<{width}}  {value:>12}  {note}")
    missed = []
    if timing["total"] / pin_total > LEGS_TARGET_RATIO:
        missed.append(f"legs/pin {timing['total'] / pin_total:.2f}x > {LEGS_TARGET_RATIO}x")
    if ratio > TARGET_RATIO:
        missed.append(f"bake/pure {ratio:.2f}x > {TARGET_RATIO}x")
    if np.median(live_ms) > LIVE_TARGET_MS:
        missed.append(f"live handler {np.median(live_ms):.2f} ms > {LIVE_TARGET_MS} ms")
    if peer is not None and peer["total_s"] / timing["total"] < PEER_TARGET_RATIO:
        missed.append(f"peer/bake {peer['total_s'] / timing['total']:.2f}x < "
                      f"{PEER_TARGET_RATIO:g}x")
    if scaling:
        drift = scaling[max(scaling)]["ms_per_frame"] / scaling[1000]["ms_per_frame"] - 1.0
        if abs(drift) > SCALING_TOLERANCE:
            missed.append(f"{max(scaling)}-frame cost per frame {drift * 100:+.1f}% of "
                          "1000-frame")
    if sweep is not None and sweep[1] > SWEEP_TARGET_RATIO * sweep[0] * math.ceil(
            4 / (os.cpu_count() or 1)):
        missed.append("4-variant sweep slower than its target")
    if characters and growth > CHARACTER_GROWTH:
        missed.append(f"per character-frame +{growth * 100:.1f}% from "
                      f"{min(characters)} to {max(characters)} characters")
    if missed:
        print("MISSED: " + "; ".join(missed))
        return 1
    print("all targets met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
