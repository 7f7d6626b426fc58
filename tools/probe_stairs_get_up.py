"""How often a fall on the stairs gets up with a foot off its tread: one figure over many hits.

    .venv/bin/python tools/probe_stairs_get_up.py              # 17 hits, 2 bakes at a time
    .venv/bin/python tools/probe_stairs_get_up.py --jobs 1
    .venv/bin/python tools/probe_stairs_get_up.py --hit 60 10   # one hit, in this process

tests/test_fallen.py checks one hit (the heavy ball at the chest at frame 60, 10 m/s), and
the end of a fall is chaotic: a change that moves the walk by millimetres before the hit
lands the body elsewhere on the steps. This bakes the stairs sample with the ball launched
at other frames and speeds and measures, as that test does, how high each baked ankle is
above the tread under it from 2.5 s after the body stands (the blend back and the catch-up
step) to the end. A get-up that ends in another stance than the held pose's cannot step to
it, so some feet end on a step's edge or hanging over a lower tread (docs/DESIGN.md,
"Motion capture"). Each hit bakes in a process of its own (``--hit``); prints one line per
hit and the count over 10 cm.
"""

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STAIRS = os.path.join(ROOT, "sample_scenes", "stairs.blend")
# (launch frame, speed m/s) of the heavy ball (10 kg at the chest); the first is the test's.
HITS = ((60, 10.0), (56, 10.0), (57, 10.0), (58, 10.0), (59, 10.0), (61, 10.0), (62, 10.0),
        (63, 10.0), (64, 10.0), (65, 10.0), (66, 10.0), (67, 10.0), (60, 9.0), (60, 9.5),
        (60, 10.5), (60, 11.0), (60, 12.0))
OFF_TREAD_M = 0.10
LAST_FRAME = 330


def bake_hit(frame, speed):
    """{"standing", "highest_ankle_m"} of the stairs sample hit by the heavy ball launched at
    ``frame`` at ``speed`` m/s, baked in this process (needs bpy): the frame the body stood
    after its get-up (None if it never did) and the highest its ankles stood over a surface
    from 60 frames after that to LAST_FRAME."""
    import bpy

    import active_ragdoll
    from active_ragdoll.addon.bake import bake

    active_ragdoll.register()
    bpy.ops.wm.open_mainfile(filepath=STAIRS)
    source, scene = bpy.data.objects["Humanoid"], bpy.context.scene
    settings = source.active_ragdoll
    settings.bake_to = "PHYSICS"
    ball = settings.ball
    ball.enabled, ball.target_bone = True, "chest"
    ball.ball_mass_kg, ball.ball_launch_frame, ball.ball_speed_ms = 10.0, frame, speed
    report = bake(source, scene, 1, LAST_FRAME)
    standing = [event["standing_frame"] for event in report["get_up"] if event["standing_frame"]]
    if not standing:
        return {"standing": None, "highest_ankle_m": None}
    rig = bpy.data.objects[report["physics_rig"]]
    heights = [height for height in ankles_over_treads(
        scene, rig, range(standing[-1] + 60, LAST_FRAME + 1, 4)) if height is not None]
    return {"standing": standing[-1], "highest_ankle_m": max(heights) if heights else None}


def ankles_over_treads(scene, rig, frames):
    """[height (m) or None] of each baked ankle (the heads of foot.L and foot.R) above the
    surface under it, at each of ``frames``: a ray cast down from 0.5 m above the ankle with
    the rig hidden (None where it hits nothing). Needs bpy (run inside Blender)."""
    import bpy
    import mathutils

    ankles = [rig.pose.bones[name] for name in ("foot.L", "foot.R")]
    heights = []
    for frame in frames:
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        rig.hide_set(True)
        for ankle in ankles:
            head = rig.matrix_world @ ankle.head
            hit, location, *_ = scene.ray_cast(depsgraph, head + mathutils.Vector((0, 0, 0.5)),
                                               (0.0, 0.0, -1.0))
            heights.append(head.z - location.z if hit else None)
        rig.hide_set(False)
    return heights


def probe(hit):
    """{"standing", "highest_ankle_m"} of the stairs sample hit at ``hit`` (frame, m/s)."""
    frame, speed = hit
    done = subprocess.run([sys.executable, os.path.abspath(__file__), "--hit", str(frame),
                           str(speed)], capture_output=True, text=True, cwd=ROOT)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    if done.returncode or not lines:
        raise SystemExit(f"the bake of the hit at frame {frame}, {speed} m/s failed:\n"
                         f"{done.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="bakes at a time (default 2)")
    parser.add_argument("--hit", nargs=2, type=float, metavar=("FRAME", "SPEED"),
                        help="bake one hit in this process and print its RESULT line")
    args = parser.parse_args(argv)
    if args.hit:
        print("RESULT " + json.dumps(bake_hit(int(args.hit[0]), args.hit[1])))
        return
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(probe, HITS))
    off = 0
    for (frame, speed), result in zip(HITS, results):
        height = result["highest_ankle_m"]
        failed = result["standing"] is None or height is None or height >= OFF_TREAD_M
        off += failed
        shown = ("never stood" if result["standing"] is None else
                 "no surface under its ankles" if height is None else f"{height:.2f} m")
        print(f"ball at frame {frame}, {speed:4.1f} m/s: stood at frame {result['standing']}, "
              f"highest ankle over its tread {shown}{'  OFF' if failed else ''}")
    print(f"{off} of {len(HITS)} falls got up with a foot {OFF_TREAD_M:.2f} m or more off its "
          "tread")


if __name__ == "__main__":
    main()
