"""While the pull acts, a leg off the ground swings as the animation's does in the world.

The pull toward the animation pushes at the soles, below the centre of mass, and pitches the
pelvis back; a swing leg's target relative to that pelvis then swings its foot ahead, the
heel strike brakes the body, and it falls further behind (the corpus's sharp turns lagged
15 cm). physics.support turns a swing hip's target by the pelvis's tilt error, at the
pelvis's real heading, while the pull's gate is open. Checked on the compiled model: the
thigh's orientation in the world.
"""

import mujoco
import numpy as np
import pytest

from active_ragdoll.physics.support import heading_tilt
from active_ragdoll.physics.transforms import quat_conjugate, quat_exp, quat_log, quat_multiply
from physics_helpers import standing_simulation


def same_rotation(a, b, tol=1e-9):
    return abs(abs(float(np.dot(a, b))) - 1.0) < tol


def test_heading_tilt_gives_the_wanted_tilt_at_the_actual_heading():
    rng = np.random.default_rng(7)
    for _ in range(50):
        actual, wanted = (q / np.linalg.norm(q) for q in rng.normal(size=(2, 4)))
        turned = quat_multiply(actual, heading_tilt(actual, wanted))
        about_vertical = quat_multiply(turned, quat_conjugate(wanted))
        assert np.allclose(about_vertical[1:3], 0.0, atol=1e-9), "only a turn about Z apart"
        tilt_only = quat_multiply(turned, quat_conjugate(actual))
        assert abs(tilt_only[3]) < 1e-9, "no turn about Z from the actual heading"


def test_a_swing_thigh_keeps_the_animations_world_tilt_and_a_stance_thigh_moves_with_the_pelvis():
    simulation, target = standing_simulation()
    model, data, ragdoll = simulation.model, simulation.data, simulation.ragdoll
    support, ids = simulation.support, ragdoll.body_ids
    thighs = [leg["thigh"] for leg in support.legs]
    animated = [data.xquat[ids[thigh]].copy() for thigh in thighs]
    heading = quat_exp([0.0, 0.0, 0.5])
    pitched_back = quat_multiply(heading, quat_exp([0.0, -0.2, 0.0]))
    root = ragdoll.root_qpos_adr
    data.qpos[root + 3:root + 7] = quat_multiply(pitched_back, target.root_quat)
    mujoco.mj_kinematics(model, data)
    support.stance = np.array([True, False])
    support.pull_gate = 0.5
    half = dict(support.swing_hip_turns(target))
    support.pull_gate = 1.0
    turns = dict(support.swing_hip_turns(target))
    assert np.linalg.norm(quat_log(half[thighs[1] - 1])) == pytest.approx(
        0.5 * np.linalg.norm(quat_log(turns[thighs[1] - 1]))), "half of it, half open"
    assert list(turns) == [thighs[1] - 1], "only the leg off the ground is turned"
    hip = ragdoll.joint_qpos_adr[thighs[1] - 1] + np.arange(4)
    data.qpos[hip] = quat_multiply(turns[thighs[1] - 1], target.joint_quat[thighs[1] - 1])
    mujoco.mj_kinematics(model, data)
    assert same_rotation(data.xquat[ids[thighs[1]]], quat_multiply(heading, animated[1]))
    assert same_rotation(data.xquat[ids[thighs[0]]], quat_multiply(pitched_back, animated[0]))


def test_no_turn_while_the_body_keeps_up_the_legs_carry_nothing_or_during_a_get_up():
    simulation, target = standing_simulation()
    simulation.support.stance = np.array([False, False])
    assert simulation.support.swing_hip_turns(target) == [], "the pull's gate is shut"
    simulation.support.pull_gate = 1.0
    assert len(simulation.support.swing_hip_turns(target)) == 2
    simulation.set_help_limit(1.0)
    assert simulation.support.swing_hip_turns(target) == []
    simulation.set_help_limit(None)
    simulation.support.set_share(0.0, 0.0)
    assert simulation.support.swing_hip_turns(target) == []
