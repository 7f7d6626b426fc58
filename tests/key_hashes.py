"""Fingerprints of every sample scene's baked keys: what a refactor must leave unchanged.

The keys depend on the CPU as well as on the Blender version: numpy and MuJoCo pick their
SIMD code by the CPU, and the walk turns the last-bit differences of an AVX-512 machine into
other keys than an AVX2 machine's. So fingerprints are kept per Blender version and CPU kind
(``cpu_kind``): a bake must equal its own kind's; on a kind not recorded, it passes when it
equals another kind's and is skipped otherwise.

``python tests/key_hashes.py --record`` bakes every sample scene and writes the fingerprints
of the running Blender version and CPU kind into ``tests/data/key_hashes.json``; of the
other kinds' it drops the scenes whose keys changed here (the physics changed for them) and
keeps the rest (same keys here, same physics there). ``--record-cpu`` adds or replaces only
this CPU kind's, for a machine whose bakes of the same code differ. ``test_key_hashes.py``
compares against them. Record again only in a commit that means to change the physics, and
say so in its message.
"""

import atexit
import hashlib
import json
import os
import sys

TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(TESTS)
HASHES = os.path.join(TESTS, "data", "key_hashes.json")
SCENES = ("walk", "lift_carry", "ball_hit", "stairs", "terrain", "two_walkers")


def blender_version():
    import bpy

    return ".".join(map(str, bpy.app.version))


def cpu_kind():
    """The CPU kind that a bake's last bits depend on, e.g. 'x86_64-avx512'."""
    import platform

    from numpy.core._multiarray_umath import __cpu_features__ as features

    level = next((name for flag, name in (("AVX512_SKX", "avx512"), ("AVX2", "avx2"))
                  if features.get(flag)), "base")
    return f"{platform.machine()}-{level}"


def action_fingerprint(action):
    """sha256 of an action's keys: every curve's data path, index and (frame, value) pairs,
    as Blender stores them (float32), in a fixed order."""
    import numpy as np

    digest = hashlib.sha256()
    curves = [curve for layer in action.layers for strip in layer.strips
              for bag in strip.channelbags for curve in bag.fcurves]
    for curve in sorted(curves, key=lambda c: (c.data_path, c.array_index)):
        co = np.empty(len(curve.keyframe_points) * 2, dtype=np.float32)
        curve.keyframe_points.foreach_get("co", co)
        digest.update(f"{curve.data_path}[{curve.array_index}]".encode())
        digest.update(co.tobytes())
    return digest.hexdigest()


def bake_scene_fingerprints(name):
    """{action name: fingerprint} of the actions a bake of sample scene ``name`` writes."""
    import bpy

    from active_ragdoll.addon.bake import bake_together
    from active_ragdoll.addon.physics_rig import ragdoll_sources

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", f"{name}.blend"))
    scene = bpy.context.scene
    before = set(bpy.data.actions.keys())
    sources = ragdoll_sources(scene)
    for source in sources:
        source.active_ragdoll.bake_to = "PHYSICS"
    bake_together(sources, scene)
    return {action.name: action_fingerprint(action) for action in bpy.data.actions
            if action.name not in before}


def recorded():
    """{Blender version: {CPU kind: {scene: {action: fingerprint}}}} from
    tests/data/key_hashes.json ('x86_64-earlier': recorded before kinds were told apart)."""
    if not os.path.exists(HASHES):
        return {}
    with open(HASHES, encoding="utf-8") as stream:
        return json.load(stream)


def main():
    if sys.argv[1:] not in (["--record"], ["--record-cpu"]):
        print(__doc__)
        return 2
    sys.path.insert(0, TESTS)
    import conftest  # noqa: F401  (Blender user folder, sys.path)

    import active_ragdoll

    active_ragdoll.register()
    table = recorded()
    kinds = table.get(blender_version(), {})
    baked = {name: bake_scene_fingerprints(name) for name in SCENES}
    if sys.argv[1] == "--record":
        before = kinds.get(cpu_kind(), {})
        changed = {name for name in SCENES if before.get(name) != baked[name]}
        kinds = {kind: {name: keys for name, keys in scenes.items() if name not in changed}
                 for kind, scenes in kinds.items()}
    kinds[cpu_kind()] = baked
    table[blender_version()] = kinds
    os.makedirs(os.path.dirname(HASHES), exist_ok=True)
    with open(HASHES, "w", encoding="utf-8") as stream:
        json.dump(table, stream, indent=1, sort_keys=True)
        stream.write("\n")
    print(f"recorded {blender_version()} on {cpu_kind()} in {HASHES}")
    return 0


if __name__ == "__main__":
    code = main()
    # Exit without the C++ static destructors: Blender 4.5's bpy deadlocks in them while an
    # operator or handler is still registered (see tools/test_matrix.py).
    atexit._run_exitfuncs()
    sys.stdout.flush()
    os._exit(code)
