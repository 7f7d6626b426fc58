"""Live preview falls and gets up as the bake does, and shows the ball: ball_hit with the
10 kg ball at 10 m/s, the timeline stepped forward frame by frame to frame 300."""

import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon import live
from conftest import REPO
from physics_helpers import balance_of

END = 300


def live_ball_hit():
    """(pelvis height of the physics rig at frames 2..END, distance from the shown ball to the
    rig's chest at those frames, the ball's height, the live get-up report, the armature's
    standing pelvis height) of ball_hit in live preview."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "ball_hit.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    ball = source.active_ragdoll.ball
    ball.ball_mass_kg, ball.ball_speed_ms = 10.0, 10.0
    scene.frame_set(1)
    live.start(source, scene)
    try:
        rig = bpy.data.objects[f"{source.name}_ragdoll"]
        pelvis = live.live_session(source.name).layout.names[0]
        chest = rig.pose.bones[ball.target_bone]
        heights, ball_to_chest, ball_z = [], [], []
        for frame in range(2, END + 1):
            scene.frame_set(frame)
            assert source.active_ragdoll.live, source.active_ragdoll.live_error
            heights.append((rig.matrix_world @ rig.pose.bones[pelvis].head).z)
            shown = bpy.data.objects[f"{source.name}_ball"].matrix_world.translation
            ball_to_chest.append((shown - rig.matrix_world @ chest.head).length)
            ball_z.append(shown.z)
        simulation = live.live_session(source.name).simulation
        assert simulation.frame == END, "it stepped every frame, never reset"
        standing = (source.matrix_world @ source.data.bones[pelvis].head_local).z
        return (np.array(heights), np.array(ball_to_chest), np.array(ball_z),
                balance_of(simulation).get_up.report(), standing)
    finally:
        source.active_ragdoll.live = False
        live.forget()


def test_live_preview_falls_and_gets_up_as_the_bake_does():
    """The shown ball is where the simulated one is. Measured: live and bake give the same
    get-up (fall frame 51, at rest from 124, up from 143, standing at 213), the pelvis down
    to 0.08 m and back at 0.89 m (0.95 m standing)."""
    from test_fallen import heavy_ball_bake

    heights, ball_to_chest, ball_z, events, standing = live_ball_hit()
    launch = 48 - 2  # index of the ball's launch frame
    assert ball_z[:launch].max() < -1.0, "the shown ball waits below the floor"
    assert ball_to_chest[launch:launch + 12].min() < 0.3, "then hits the chest"
    assert heights.min() < 0.2 * standing, "it fell"
    assert heights[-24:].min() >= 0.9 * standing, "and stands again near the end"
    (event,) = events
    assert event["source"] == "built-in" and not event["failed"]
    report, _ = heavy_ball_bake(END)
    (baked,) = report["get_up"]
    for key in ("fall_frame", "rest_frame", "start_frame", "standing_frame", "lying", "motion"):
        assert event[key] == baked[key], key


@pytest.mark.slow
def test_live_preview_places_the_feet_where_it_got_up_on_the_stairs():
    """As the bake does (test_fallen): after a get-up on the stairs each ankle ends within
    10 cm of the tread under it, measured on the live physics rig by ray casts."""
    from probe_stairs_get_up import ankles_over_treads

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "stairs.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    ball = source.active_ragdoll.ball
    ball.enabled, ball.target_bone = True, "chest"
    ball.ball_mass_kg, ball.ball_speed_ms, ball.ball_launch_frame = 10.0, 10.0, 60
    scene.frame_end = 330
    scene.frame_set(1)
    live.start(source, scene)
    try:
        rig = bpy.data.objects[f"{source.name}_ragdoll"]
        heights = {}
        for frame in range(2, 331):
            heights[frame] = [np.inf if height is None else height
                              for height in ankles_over_treads(scene, rig, [frame])]
            assert source.active_ragdoll.live, source.active_ragdoll.live_error
        (event,) = balance_of(live.live_session(source.name).simulation).get_up.report()
    finally:
        source.active_ragdoll.live = False
        live.forget()
    assert event["standing_frame"] is not None
    after = [height for frame, pair in heights.items()
             if frame >= event["standing_frame"] + 60 for height in pair]
    assert after and max(after) < 0.10
