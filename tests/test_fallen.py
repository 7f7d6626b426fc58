"""After a fall on the samples: the report says when the body came to rest and how it lies,
the get-up and the walk after it (the physics alone: tests/physics/test_fallen_state.py)."""

import numpy as np
import pytest


def heavy_ball_bake(end=300, **balance):
    """ball_hit with a 10 kg ball at 10 m/s, baked to ``end`` onto the physics rig; returns
    (report, physics rig)."""
    import os

    import bpy

    from active_ragdoll.addon.bake import bake
    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "ball_hit.blend"))
    source, scene = bpy.data.objects["Humanoid"], bpy.context.scene
    source.active_ragdoll.bake_to = "PHYSICS"
    source.active_ragdoll.ball.ball_mass_kg, source.active_ragdoll.ball.ball_speed_ms = 10.0, 10.0
    for name, value in balance.items():
        setattr(source.active_ragdoll.balance, name, value)
    report = bake(source, scene, 1, end)
    return report, bpy.data.objects[report["physics_rig"]]


def baked_heads(rig, frames):
    """(F, bones, 3) world head of every bone of the baked rig at ``frames``."""
    import bpy

    heads = []
    for frame in frames:
        bpy.context.scene.frame_set(int(frame))
        heads.append([np.array(rig.matrix_world @ bone.head) for bone in rig.pose.bones])
    return np.array(heads)


@pytest.mark.slow
def test_the_heavy_ball_fells_the_sample_which_lies_still_then_gets_up_and_walks_on():
    """Measured on the baked physics rig's bones, frame by frame. (The sample's walk ends at
    frame 120, so from then on the animation is its last pose.)"""
    report, rig = heavy_ball_bake()
    fallen, (event,) = report["fallen"], report["get_up"]
    assert fallen["lying"] == "back" and fallen["pelvis_height_m"] < 0.2
    assert event["lying"] == "back" and event["source"] == "built-in"
    fps, dt = 24.0, 1.0 / 24.0
    assert event["standing_frame"] is not None
    assert (event["standing_frame"] - event["rest_frame"]) / fps <= 4.0
    frames = np.arange(event["start_frame"] - 1, event["standing_frame"] + 1)
    heads = baked_heads(rig, frames)
    pelvis = [bone.name for bone in rig.pose.bones].index(report["simulated_bones"][0])
    assert (np.diff(heads[:, pelvis, 2]) / dt).max() <= 1.5
    assert (np.linalg.norm(np.diff(heads, axis=0), axis=-1) / dt).max() <= 8.0
    tail = baked_heads(rig, range(report["frame_end"] - 24, report["frame_end"] + 1))
    assert tail[:, pelvis, 2].min() >= 0.9 * report["root_rest_height_m"], "standing"
    recovered = report["recovered_frame"]  # the first frame with joint error < 0.1 rad
    assert recovered is not None and recovered <= event["standing_frame"] + 24
    assert not any("get-up" in warning for warning in report["warnings"])


def test_stay_down_on_the_sample_lies_still_and_never_gets_up():
    report, _ = heavy_ball_bake(240, stay_down=True)
    assert report["fallen"]["lying"] == "back" and report["fallen"]["rest_frame"] is not None
    assert report["get_up"] == []


@pytest.mark.slow
def test_after_the_get_up_the_walk_goes_on_offset_by_a_constant():
    """ball_hit built with a 16 s walk: after the get-up the baked pelvis moves like the
    animated one turned by the reported heading and shifted by the reported offset, within
    5 cm, and faces the way the animated one does turned by the heading, within 3 degrees
    (from 3 s after standing: the blend back, then the catch-up step). The sample walk's own
    pelvis runs up to 5.6 cm (2.4 on average) from the animation's, its legs carrying it."""
    import importlib.util
    import os

    import bpy

    from active_ragdoll.addon.bake import bake
    from conftest import REPO

    spec = importlib.util.spec_from_file_location(
        "ball_hit_scene", os.path.join(REPO, "sample_scenes", "world_scenes.py"))
    scenes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(scenes)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    source = scenes.build_ball_hit_scene(duration_s=16.0)
    scene = bpy.context.scene
    source.active_ragdoll.bake_to = "PHYSICS"
    source.active_ragdoll.ball.ball_mass_kg, source.active_ragdoll.ball.ball_speed_ms = 10.0, 10.0
    report = bake(source, scene, 1, scene.frame_end)
    rig = bpy.data.objects[report["physics_rig"]]
    (event,) = report["get_up"]
    heading, offset = event["heading_offset_rad"], np.array(event["offset_m"])
    names = report["simulated_bones"]
    pelvis = names[0]
    thighs = [name for name in names if "thigh" in name.lower()]
    baked, animated, turn = [], [], []
    for frame in range(event["standing_frame"] + 72, scene.frame_end + 1):
        scene.frame_set(frame)
        baked.append(np.array(rig.matrix_world @ rig.pose.bones[pelvis].head)[:2])
        animated.append(np.array(source.matrix_world @ source.pose.bones[pelvis].head)[:2])
        facings = []
        for obj in (rig, source):
            left, right = (np.array(obj.matrix_world @ obj.pose.bones[name].head)
                           for name in thighs)
            facing = np.cross(left - right, [0.0, 0.0, 1.0])
            facings.append(np.arctan2(facing[1], facing[0]))
        turn.append((facings[0] - facings[1] - heading + np.pi) % (2 * np.pi) - np.pi)
    baked, animated = np.array(baked), np.array(animated)
    assert np.linalg.norm(animated[-1] - animated[0]) > 2.0, "the animation walks on"
    rotation = np.array([[np.cos(heading), -np.sin(heading)], [np.sin(heading), np.cos(heading)]])
    error = np.linalg.norm(baked - (animated @ rotation.T + offset), axis=1)
    assert error.max() < 0.05
    assert np.degrees(np.abs(turn)).max() < 3.0


@pytest.mark.slow
def test_a_get_up_bake_is_deterministic_and_leaves_the_source_as_it_was():
    import os

    import bpy

    from blender_rigs import action_keys
    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "ball_hit.blend"))
    before = {action.name: action_keys(action) for action in bpy.data.actions}
    first, rig = heavy_ball_bake(260)
    for name, keys in before.items():
        now = action_keys(bpy.data.actions[name])
        assert now.keys() == keys.keys(), name
        assert all(np.array_equal(now[path], keys[path]) for path in keys), name
    baked = action_keys(rig.animation_data.action)
    second, rig = heavy_ball_bake(260)
    assert second["get_up"] == first["get_up"] and first["get_up"][0]["standing_frame"]
    again = action_keys(rig.animation_data.action)
    assert again.keys() == baked.keys()
    assert all(np.array_equal(again[path], baked[path]) for path in baked)


@pytest.mark.slow
def test_after_a_get_up_on_the_stairs_the_feet_are_placed_where_it_stands():
    """The stairs sample hit by the heavy ball falls onto the steps and gets up; the rest of
    its animation is moved there, and its feet are placed again on the treads where it now
    stands (placed where the animation was, they hung 16-18 cm above them). Measured from the
    baked rig's ankles, by ray casts into the steps, from 2.5 s after standing (the blend
    back and the catch-up step). One hit of a chaotic outcome: tools/probe_stairs_get_up.py
    measures the same over 17 hits (2 of them end with a foot off its tread)."""
    import os

    import bpy
    from probe_stairs_get_up import ankles_over_treads

    from active_ragdoll.addon.bake import bake
    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "stairs.blend"))
    source, scene = bpy.data.objects["Humanoid"], bpy.context.scene
    settings = source.active_ragdoll
    settings.bake_to = "PHYSICS"
    ball = settings.ball
    ball.enabled, ball.target_bone = True, "chest"
    ball.ball_mass_kg, ball.ball_speed_ms, ball.ball_launch_frame = 10.0, 10.0, 60
    report = bake(source, scene, 1, 330)
    (event,) = report["get_up"]
    assert event["standing_frame"] is not None and not event["failed"]
    rig = bpy.data.objects[report["physics_rig"]]
    heights = ankles_over_treads(scene, rig, range(event["standing_frame"] + 60, 331, 4))
    assert None not in heights, "a step under each ankle"
    assert max(heights) < 0.10, "each ankle within 10 cm of the tread under it"
