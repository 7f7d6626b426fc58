"""Every sample scene bakes to the same keys as recorded: a refactor changes no physics.

The fingerprints are per Blender version (tests/data/key_hashes.json, written by
``python tests/key_hashes.py --record``); a commit that means to change the physics records
them again and says so.
"""

import pytest

from key_hashes import SCENES, bake_scene_fingerprints, blender_version, recorded


@pytest.mark.parametrize("scene", SCENES)
def test_sample_scene_bakes_to_the_recorded_keys(scene):
    table = recorded().get(blender_version())
    if table is None:
        pytest.skip(f"no key fingerprints recorded for Blender {blender_version()}: "
                    "run python tests/key_hashes.py --record with it")
    got = bake_scene_fingerprints(scene)
    assert got == table[scene], (
        f"the bake of {scene}.blend changed keys of {sorted(k for k in got if got[k] != table[scene].get(k))}: "
        "if the physics is meant to change, record again (python tests/key_hashes.py --record) "
        "and say so in the commit")
