"""Every sample scene bakes to the same keys as recorded: a refactor changes no physics.

The fingerprints are per Blender version and CPU kind (tests/data/key_hashes.json, written
by ``python tests/key_hashes.py --record``; see key_hashes.py for why the CPU matters); a
commit that means to change the physics records them again and says so.
"""

import pytest

from key_hashes import SCENES, bake_scene_fingerprints, blender_version, cpu_kind, recorded


@pytest.mark.parametrize("scene", SCENES)
def test_sample_scene_bakes_to_the_recorded_keys(scene):
    table = recorded().get(blender_version())
    if table is None:
        pytest.skip(f"no key fingerprints recorded for Blender {blender_version()}: "
                    "run python tests/key_hashes.py --record with it")
    got = bake_scene_fingerprints(scene)
    mine = table.get(cpu_kind(), {}).get(scene)
    if mine is not None:
        assert got == mine, (
            f"the bake of {scene}.blend changed keys of "
            f"{sorted(k for k in got if got[k] != mine.get(k))} (Blender {blender_version()}, "
            f"CPU kind {cpu_kind()}): if the physics is meant to change, record again "
            "(python tests/key_hashes.py --record) and say so in the commit")
        return
    if not any(got == kind.get(scene) for kind in table.values()):
        pytest.skip(f"no fingerprints of {scene}.blend recorded for CPU kind {cpu_kind()} "
                    f"with Blender {blender_version()}, and the other kinds' "
                    f"({', '.join(sorted(table))}) differ, as other CPUs' last bits do: "
                    "python tests/key_hashes.py --record-cpu on this machine records them")
