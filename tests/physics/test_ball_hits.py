"""Balls thrown at a standing ragdoll: a light one staggers it, a heavy one fells it, then it
recovers or stays down; a ball stepped after its launch frame stays parked."""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.balance.feature import BalanceFeature
from active_ragdoll.physics.balance.weak_balance import BalanceSettings
from active_ragdoll.physics.ball.feature import BallFeature
from active_ragdoll.physics.ball.projectile import PARKED_Z_M, ProjectileSpec
from physics_helpers import balance_of, body_index, standing_simulation, with_features


def throw(mass_kg, speed_ms, frames=120, **balance):
    """A standing ragdoll hit in the chest at frame 24; per-frame chest position and root height."""
    simulation, target = standing_simulation()
    chest = body_index(simulation, "chest")
    ball = ProjectileSpec("Ball", mass_kg, 0.1, speed_ms, 24, chest, 2.0)
    simulation = with_features(simulation, [BallFeature(ball),
                                            BalanceFeature(BalanceSettings(**balance))])
    ragdoll = simulation.ragdoll
    simulation.reset(1, target)
    chest_pos, root, errors = [], [], []
    for _ in range(frames):
        simulation.step_frame(target, target)
        chest_pos.append(simulation.data.xipos[ragdoll.body_ids[chest]].copy())
        root.append(simulation.data.qpos[2])
        adr = ragdoll.joint_qpos_adr[:, None] + np.arange(4)
        errors.append(2 * np.arccos(np.clip(np.abs(np.sum(
            simulation.data.qpos[adr] * target.joint_quat, -1)), 0, 1)).mean())
    return simulation, np.array(chest_pos), np.array(root), np.array(errors), target


def test_light_ball_staggers_and_recovers():
    simulation, chest, root, _, target = throw(0.5, 8.0)
    rest = chest[20]
    displacement = np.linalg.norm(chest - rest, axis=1)
    hit = balance_of(simulation).impacts[0]
    assert hit["body"] == "chest" and not hit["broke_balance"] and hit["impulse_ns"] > 1.0
    assert displacement.max() > 0.03
    assert root.min() > 0.7 * target.root_pos[2], "no fall"
    two_seconds_after = hit["frame"] + 48
    assert displacement[two_seconds_after - 2:].max() < 0.05, "back within 2 s"


def test_heavy_ball_breaks_the_balance_and_it_falls_then_recovers():
    simulation, _, root, errors, target = throw(10.0, 10.0, frames=200)
    assert balance_of(simulation).impacts[0]["broke_balance"]
    assert root.min() < 0.4 * target.root_pos[2]
    assert np.isfinite(root).all()
    assert errors[-1] < 0.1, "strength recovery brings the joints back to the animation"


def test_stay_down_keeps_it_limp():
    _, _, root, _, target = throw(10.0, 10.0, frames=200, stay_down=True)
    assert root[-1] < 0.4 * target.root_pos[2]


def test_negative_threshold_is_refused():
    with pytest.raises(RagdollError, match="balance_threshold_ns"):
        BalanceSettings(balance_threshold_ns=-1.0)


def test_a_ball_stepped_after_its_launch_frame_stays_parked():
    """Stepping that starts after the launch (a preview scrubbed past it) keeps the ball
    parked instead of leaving it free below the floor, where the ground flung it up."""
    simulation, target = standing_simulation()
    chest = body_index(simulation, "chest")
    ball = ProjectileSpec("Ball", 0.5, 0.1, 8.0, 24, chest, 2.0)
    simulation = with_features(simulation, [BallFeature(ball)])
    simulation.reset(30, target)
    thrower = simulation.feature(BallFeature).thrower
    heights = []
    for _ in range(24):
        simulation.step_frame(target, target)
        heights.append(simulation.data.xpos[thrower.body][2])
    assert max(heights) < 0.25 * PARKED_Z_M, "parked far below the floor"
    assert np.ptp(heights) < 1e-6, "put back every frame"
