"""A looping walk's jump back to its start is named as such (issue 26, item 13): a long bake
of a repeated walk warned that "something held it back" when the animation's root had
jumped 5 m from one frame to the next."""

import bpy

from active_ragdoll.addon.bake import bake


def test_a_loop_that_starts_over_is_named_in_the_warning(walk_scene):
    source = bpy.data.objects["Humanoid"]
    source.animation_data.nla_tracks["Walk"].strips[0].repeat = 3
    report = bake(source, walk_scene, 100, 260)
    (said,) = [w for w in report["warnings"] if "root left the animation" in w]
    assert "at frame 120 because the animation's root jumps 5.1" in said
    assert "from frame 119 to 120" in said and "it jumps 1 more time in the baked frames" in said
    assert "held it back" not in said
    assert report["left_animation_frame"] == 120
