"""The thrown ball's launch is checked against the baked frames and the colliders (issue 26,
item 11): a ball never thrown was left free below the floor and the ground fired it up
through the world, a ball overlapping the ground was flung away, and a launch outside the
baked frames or a throw that could not arrive went unsaid."""

import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.ball.projectile import PARKED_Z_M
from conftest import REPO
from test_cli import run_cli

BALL_HIT = os.path.join(REPO, "sample_scenes", "ball_hit.blend")


def ball_hit(**ball):
    """The ball_hit sample, opened, with ``ball`` settings set on the Humanoid's ball."""
    bpy.ops.wm.open_mainfile(filepath=BALL_HIT)
    source = bpy.data.objects["Humanoid"]
    for key, value in ball.items():
        setattr(source.active_ragdoll.ball, key, value)
    return source, bpy.context.scene


def ball_heights(scene, first, last):
    """(frames,) z of the ball's shown object over frames ``first``-``last``, as baked."""
    (shown,) = [obj for obj in bpy.data.objects if obj.get("active_ragdoll_projectile")]
    heights = []
    for frame in range(first, last + 1):
        scene.frame_set(frame)
        heights.append(shown.matrix_world.translation.z)
    return np.array(heights)


@pytest.mark.parametrize("ball, start, end", [({}, 60, 120), ({"ball_launch_frame": 0}, 1, 60),
                                              ({"ball_launch_frame": 1_000_000}, 1, 60),
                                              ({}, 1, 40)])
def test_a_launch_outside_the_baked_frames_is_warned_and_the_ball_stays_parked(ball, start,
                                                                              end):
    source, scene = ball_hit(**ball)
    report = bake(source, scene, start, end)
    (said,) = [w for w in report["warnings"] if "ball_launch_frame" in w]
    assert f"outside the baked frames {start}-{end}" in said and "not thrown" in said
    assert ball_heights(scene, start, end).max() < 0.25 * PARKED_Z_M, "parked below the floor"
    assert not report["impacts"]


def test_a_ball_that_starts_inside_the_ground_is_refused():
    source, scene = ball_hit(ball_radius_m=10.0, ball_distance_m=20.0)
    with pytest.raises(RagdollError, match="inside the (ground|collider).*ball_radius_m"):
        bake(source, scene, 1, 60)


@pytest.mark.parametrize("end, warned", [(50, True), (60, False)])
def test_a_throw_that_cannot_arrive_in_the_baked_frames_is_warned(end, warned):
    """Launched at 48, 2 m away at 8 m/s: it arrives at frame 54 of 24 fps."""
    source, scene = ball_hit()
    report = bake(source, scene, 1, end)
    said = [w for w in report["warnings"] if "ball_distance_m" in w]
    assert bool(said) == warned
    if warned:
        assert "frame 54" in said[0] and "after the last baked frame 50" in said[0]


def test_a_far_ball_is_warned():
    source, scene = ball_hit(ball_distance_m=1000.0)
    report = bake(source, scene, 1, 60)
    assert any("1000 m (ball_distance_m)" in w for w in report["warnings"])


@pytest.mark.slow
def test_the_command_line_warns_of_a_launch_before_its_start(tmp_path):
    out = tmp_path / "baked.blend"
    result = run_cli("bake", BALL_HIT, "--start", "60", "--out", str(out))
    assert result.returncode == 0 and out.is_file()
    assert "ball_launch_frame" in result.stdout + result.stderr
