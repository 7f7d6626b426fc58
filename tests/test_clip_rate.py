"""A clip made at another frame rate than the scene's is named (issue 26, small things): a
120 fps clip keyed one key per frame plays at a fifth of its speed in a 24 fps scene, and
the bake said nothing."""

import pytest

from active_ragdoll.addon.bake import bake


def waving_armature(scene, key_spacing, clip_fps):
    """The test humanoid with a forearm keyed every ``key_spacing`` frames over frames 1-13
    by an action whose ``fps`` property is ``clip_fps`` (None: unset)."""
    from blender_rigs import make_armature

    source = make_armature()
    bone = source.pose.bones["forearm.L"]
    bone.rotation_mode = "XYZ"
    frame, index = 1.0, 0
    while frame <= 13.0:
        bone.rotation_euler = (0.3 * (index % 2), 0.0, 0.0)
        bone.keyframe_insert("rotation_euler", frame=frame)
        frame, index = frame + key_spacing, index + 1
    if clip_fps is not None:
        source.animation_data.action["fps"] = clip_fps
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_start, scene.frame_end = 1, 12
    return source


@pytest.mark.parametrize("key_spacing, clip_fps, said", [
    (1.0, 120, "plays at 0.2 times its speed; set the scene to 120 fps, or give its NLA "
               "strip a scale of 0.2"),
    (1.0, 12.0, "plays at 2 times its speed"),
    (0.2, 120, None),
    (1.0, 24, None),
    (1.0, None, None),
])
def test_a_clip_of_another_frame_rate_is_warned(empty_scene, key_spacing, clip_fps, said):
    source = waving_armature(empty_scene, key_spacing, clip_fps)
    report = bake(source, empty_scene)
    found = [w for w in report["warnings"] if "fps' property" in w]
    if said is None:
        assert not found
    else:
        (warning,) = found
        assert said in warning and f"made at {clip_fps:g} fps" in warning
