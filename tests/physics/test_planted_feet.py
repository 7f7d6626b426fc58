"""Planted feet found on motion capture (physics.feet.planted_feet), on synthetic sole points.

Each case is a foot's sole points as captured feet move: a foot that pivots on its ball,
one that rolls from heel to toe, one that jitters by millimetres and one that stands still
for the whole clip. Pure numpy: no bpy, no MuJoCo.
"""

import numpy as np
import pytest

from active_ragdoll.physics.feet.feet_report import path_error_figures
from active_ragdoll.physics.feet.planted_feet import (
    capsule_sole_points, planted_feet, planted_points, planted_slips, window_minimum)

FPS = 30
DT = 1.0 / FPS
HEEL_BACK_M, TOE_AHEAD_M = 0.05, 0.13


def sole_points(ankle, yaw, pitch):
    """(F, 2, 3) heel and toe points of a foot whose ankle is at ``ankle`` (F, 3), turned
    by ``yaw`` (F,) about z and pitched by ``pitch`` (F,) (positive: toes down), m."""
    forward = np.stack([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch),
                        -np.sin(pitch)], axis=-1)
    heel = ankle - HEEL_BACK_M * forward
    toe = ankle + TOE_AHEAD_M * forward
    heel[:, 2] -= 0.05
    toe[:, 2] -= 0.05
    return np.stack([heel, toe], axis=1)


def walk_cycle(frames, swing):
    """Ankle heights (F,) of a foot that is down but in ``swing`` frames, where it lifts 12 cm."""
    height = np.full(frames, 0.05)
    height[swing] += 0.12 * np.sin(np.linspace(0.0, np.pi, swing.stop - swing.start))
    return height


def detect(points):
    mask, point_masks = planted_feet([points], [points[..., 2]], DT)
    return mask[:, 0], point_masks[0]


def test_a_foot_standing_still_the_whole_clip_is_planted_at_every_frame():
    """A squat: the feet never move, the body above them does (the old detection found no
    planted frame in a squat)."""
    frames = 4 * FPS
    ankle = np.tile([0.1, 0.0, 0.05], (frames, 1))
    mask, _ = detect(sole_points(ankle, np.zeros(frames), np.zeros(frames)))
    assert mask.all()


def test_a_foot_that_jitters_by_millimetres_stays_planted():
    rng = np.random.default_rng(7)
    frames = 3 * FPS
    ankle = np.tile([0.1, 0.0, 0.05], (frames, 1)) + rng.uniform(-0.003, 0.003, (frames, 3))
    mask, _ = detect(sole_points(ankle, rng.uniform(-0.02, 0.02, frames), np.zeros(frames)))
    assert mask.all()


def test_a_foot_pivoting_on_its_ball_is_planted_while_it_turns():
    """A dance turn: the foot turns 90 degrees in 0.4 s about its ball, whose point stays put
    while the heel sweeps 16 cm (a 0.5 cm/frame speed limit on the foot misses it)."""
    frames = 2 * FPS
    turn = slice(20, 32)
    yaw = np.zeros(frames)
    yaw[turn] = np.linspace(0.0, np.pi / 2, turn.stop - turn.start)
    yaw[turn.stop:] = np.pi / 2
    ball = np.array([0.3, 0.0, 0.0])
    forward = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(frames)], axis=-1)
    ankle = ball - TOE_AHEAD_M * forward + [0.0, 0.0, 0.05]
    points = sole_points(ankle, yaw, np.zeros(frames))
    heel_speed = np.linalg.norm(np.diff(points[:, 0, :2], axis=0), axis=-1)
    assert heel_speed[turn.start:turn.stop - 1].min() > PLANTED_SPEED_OF_A_SWEEP
    mask, point_masks = detect(points)
    assert mask.all()
    assert point_masks[turn, 1].all(), "the ball it turns on is planted"
    assert not point_masks[turn.start + 2:turn.stop, 0].any(), "the sweeping heel is not"


PLANTED_SPEED_OF_A_SWEEP = 0.015


def test_a_foot_rolling_from_heel_to_toe_is_planted_on_its_heel_then_its_toe():
    """A step: heel strike with the toes up, the foot flat, the heel rising about the still
    toe, then the swing. The stance is planted throughout, first on the heel, then the toe."""
    frames = 60
    pitch = np.zeros(frames)
    pitch[0:6] = np.linspace(-0.3, 0.0, 6)           # heel strike, toes up
    pitch[20:30] = np.linspace(0.0, 0.8, 10)          # heel rise about the toe
    swing = slice(30, 45)
    pitch[swing] = 0.8 * np.linspace(1.0, 0.0, 15)
    toe_tip = np.array([0.2, 0.0, 0.0])
    forward = np.stack([np.cos(pitch), np.zeros(frames), -np.sin(pitch)], axis=-1)
    ankle = toe_tip - TOE_AHEAD_M * forward + [0.0, 0.0, 0.05]
    # before the roll the heel stays put instead (it strikes, the foot lowers onto it)
    heel_fixed = np.array([0.2 - TOE_AHEAD_M - HEEL_BACK_M, 0.0, 0.0])
    early = slice(0, 20)
    ankle[early] = heel_fixed + HEEL_BACK_M * forward[early] + [0.0, 0.0, 0.05]
    ankle[swing, 0] += np.linspace(0.0, 0.6, 15)
    ankle[swing, 2] += 0.1 * np.sin(np.linspace(0.0, np.pi, 15))
    ankle[45:] = ankle[44]
    pitch[45:] = 0.0
    points = sole_points(ankle, np.zeros(frames), pitch)
    mask, point_masks = detect(points)
    assert mask[:30].all(), "the stance is planted from heel strike to toe-off"
    assert point_masks[:6, 0].all(), "on the heel while the toes come down"
    assert point_masks[22:30, 1].all(), "on the toe while the heel rises"
    assert not mask[33:42].any(), "the swing is not"


def test_a_foot_held_in_the_air_for_longer_than_the_window_is_not_planted():
    frames = 3 * FPS
    ankle = np.tile([0.1, 0.0, 0.05], (frames, 1))
    ankle[FPS:, 2] += 0.4
    mask, _ = detect(sole_points(ankle, np.zeros(frames), np.zeros(frames)))
    assert mask[:FPS - 2].all()
    assert not mask[FPS:].any()


def test_hysteresis_keeps_a_foot_planted_through_a_frame_just_over_the_speed_limit():
    frames = FPS
    xy = np.zeros((frames, 1, 2))
    xy[15:, 0, 0] = 0.012                             # one step of 1.2 cm
    mask = planted_points(np.zeros((frames, 1)), xy, DT)
    assert mask.all()
    xy[20:, 0, 0] += 0.02                             # one of 2 cm lets it go
    assert not planted_points(np.zeros((frames, 1)), xy, DT)[20, 0]


def test_a_walk_plants_each_stance_and_not_the_swing():
    frames = 2 * FPS
    height = walk_cycle(frames, slice(20, 34))
    x = np.zeros(frames)
    x[20:34] = np.linspace(0.0, 0.7, 14)
    x[34:] = 0.7
    ankle = np.stack([x, np.zeros(frames), height], axis=-1)
    mask, _ = detect(sole_points(ankle, np.zeros(frames), np.zeros(frames)))
    assert mask[:19].all() and mask[36:].all()
    assert not mask[22:32].any()


def test_window_minimum_is_the_lowest_within_the_centred_window():
    values = np.array([5.0, 4.0, 3.0, 9.0, 9.0, 9.0, 1.0])
    assert window_minimum(values, 3).tolist() == [4.0, 3.0, 3.0, 3.0, 9.0, 1.0, 1.0]


def test_sole_points_are_the_lowest_surface_points_under_each_end():
    centres = np.array([[[0.0, 0.0, 0.1], [1.0, 0.0, 0.1]]])
    axes = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    points = capsule_sole_points(centres, axes, [0.05, 0.0], [0.02, 0.03])
    assert np.allclose(points[0], [[0.05, 0.0, 0.08], [-0.05, 0.0, 0.08], [1.0, 0.0, 0.07],
                                   [1.0, 0.0, 0.07]])


def test_slip_is_taken_at_the_planted_point_the_animation_moves_least():
    mask = np.array([[True, True], [True, True], [False, True]])
    animated = np.zeros((3, 2, 3))
    animated[:, 0, 0] = [0.0, 0.004, 0.03]            # heel creeps, then lifts
    simulated = animated.copy()
    simulated[:, 1, 0] = [0.0, 0.01, 0.02]            # the simulated toe slides 1 cm a frame
    frames, own, sim = planted_slips(mask, animated, simulated)
    assert frames.tolist() == [1, 2]
    assert own.tolist() == pytest.approx([0.0, 0.0])
    assert sim.tolist() == pytest.approx([0.01, 0.01])


def test_pelvis_drift_is_the_last_seconds_mean_error_minus_the_firsts():
    error = np.linspace(0.0, 75.0, 5 * FPS)
    figures = path_error_figures(error, DT)
    assert figures["max_error_cm"] == pytest.approx(75.0)
    assert figures["mean_error_cm"] == pytest.approx(37.5)
    assert figures["drift_cm"] == pytest.approx(60.0, abs=0.5)
    steady = path_error_figures(np.full(2 * FPS, 3.0), DT)
    assert steady["drift_cm"] == pytest.approx(0.0)
