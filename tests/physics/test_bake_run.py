"""physics.bake_run without Blender: a run asks a frame source for every frame and steps them.

The frame source here is plain numpy (the test humanoid swinging its arms), so these tests
also show that the bake engine needs nothing from Blender.
"""

from functools import partial

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig, TargetPose
from active_ragdoll.physics import bake_run
from active_ragdoll.physics.bake_run import CharacterFrames, run_bake
from active_ragdoll.physics.balance.feature import BalanceFeature
from active_ragdoll.physics.balance.weak_balance import BalanceSettings
from active_ragdoll.physics.ball.feature import BallFeature
from active_ragdoll.physics.ball.projectile import ProjectileSpec
from physics_helpers import (arm_swing_targets, balance_of, body_index, standing_simulation,
                             with_features)

FRAMES = 60


class ListSource:
    """A frame source over precomputed targets; remembers which frames it was asked for."""

    def __init__(self, targets):
        self.targets_list = targets
        self.read_calls = []

    def read(self, start, stop):
        self.read_calls.append((start, stop))

    def targets(self, character, start, stop):
        return TargetPose.stack(self.targets_list[start:stop])

    def characters(self):
        count = len(self.targets_list)
        return [CharacterFrames(poses=np.zeros((count, 0, 4, 4)),
                                targets=TargetPose.stack(self.targets_list),
                                world=np.zeros((count, 0, 4, 4)),
                                inputs={})]

    def collider_poses(self):
        return {}


def _frames_read(calls):
    return [frame for start, stop in calls for frame in range(start, stop)]


@pytest.mark.parametrize("assist, strategy", [(1.0, "chunked"), (0.1, "interactive")])
def test_a_run_reads_every_frame_once_in_order_and_tracks_it(assist, strategy):
    """With the root pin doing it all, MuJoCo steps chunks of frames while the next are read;
    with the legs carrying the body, each frame's control depends on the state."""
    targets = arm_swing_targets(FRAMES, amplitude_deg=40.0)
    simulation, _ = standing_simulation(RagdollConfig(assist=assist))
    source = ListSource(targets)
    run = run_bake([simulation], np.arange(1, FRAMES + 1), source)
    assert run.strategy == strategy
    assert _frames_read(source.read_calls) == list(range(FRAMES))
    summary = run.records[0].log.summary(TargetPose.stack(targets))
    assert not summary["fell"]
    assert summary["tracking"]["mean_joint_error_rad"] < 0.05
    arm = body_index(simulation, "upper_arm.L") - 1
    swing = run.records[0].log.joint_error_rad(TargetPose.stack(targets))[:, arm]
    assert swing.max() < 0.2, "the arm follows a 40 degree swing"


def test_a_feature_that_acts_on_the_state_makes_the_run_step_frame_by_frame():
    simulation, target = standing_simulation()
    chest = body_index(simulation, "chest")
    ball = ProjectileSpec("Ball", 2.0, 0.1, 6.0, 12, chest, 2.0)
    simulation = with_features(simulation, [BallFeature(ball), BalanceFeature(BalanceSettings())])
    assert simulation.interactive
    source = ListSource([target] * FRAMES)
    run = run_bake([simulation], np.arange(1, FRAMES + 1), source)
    assert run.strategy == "interactive"
    assert _frames_read(source.read_calls) == list(range(FRAMES))
    pose = run.records[0].feature_reports()["ball"]["ball_pose"]
    assert pose.shape == (FRAMES, 4, 4)
    assert pose[5, 2, 3] < -1.0 < pose[12, 2, 3], "parked below the floor, then thrown"
    assert balance_of(simulation).impacts, "the ball hit the character"


def test_air_drag_is_a_feature_and_a_shared_world_takes_the_strongest():
    from active_ragdoll.physics import CharacterSpec, build_world
    from active_ragdoll.physics.config import AIR_DENSITY_KG_M3
    from active_ragdoll.physics.drag import DragFeature

    simulation, _ = standing_simulation()
    layout, config = simulation.ragdoll.layout, simulation.config
    still = build_world([CharacterSpec(layout, config, prefix="A/")], 24)
    assert still.model.opt.density == 0.0
    windy = build_world([CharacterSpec(layout, config, (DragFeature(1.0),), "A/"),
                         CharacterSpec(layout, config, (DragFeature(3.0),), "B/")], 24)
    assert windy.model.opt.density == 3.0 * AIR_DENSITY_KG_M3


def test_a_frame_by_frame_run_steps_the_controls_each_frame_would_get_alone():
    """Controls planned for many frames at once are the ones each frame computes alone, with
    the gains of that frame: the velocity feed-forward holds the joints' damping, and a blow
    that makes the body limp (its damping 20 times less) once kicked a leg with the damping
    planned before it (800 N*m at the hip, the body turned over)."""
    targets = arm_swing_targets(FRAMES, amplitude_deg=40.0)

    def run(planned, limp_at=20):
        simulation, _ = standing_simulation(RagdollConfig(assist=0.1))
        world = simulation.world
        world.reset(1, [targets[0]])
        source = ListSource(targets)
        plan = bake_run._PlannedRows(world, source.characters())
        controls = []
        for index in range(1, FRAMES):
            if index == limp_at:
                config = simulation.base_config
                simulation.apply_gains(config.with_values(kp=config.kp * 0.05,
                                                          kd=config.kd * 0.05), keep_base=True)
            world.step_frame([targets[index - 1]], [targets[index]], None,
                             partial(plan.rows, index - 1) if planned else None)
            controls.append(world.data.ctrl.copy())
        return np.array(controls), world.data.qpos.copy()

    planned, planned_end = run(True)
    alone, alone_end = run(False)
    np.testing.assert_array_equal(planned, alone)
    np.testing.assert_array_equal(planned_end, alone_end)
