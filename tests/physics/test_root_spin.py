"""The root's orientation servo follows a fast spin: the animation's angular velocity is fed
forward by motors outside the servo's torque clamp, as the joints' is.

Before, the feed-forward rode inside the clamp (a lead on the servo's setpoint) while the
root's damping acted on its absolute spin, so no spin faster than the clamp over the damping
(0.5 rad x 2 pi 2.5 Hz / 2 = 3.9 rad/s) could be followed: the corpus's dance_a, spinning at
5 rad/s, fell 135 degrees behind its animation and then unwound the other way.
"""

import mujoco
import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig, TargetPose, target_from_world
from active_ragdoll.physics.transforms import (matrix_from_quat, quat_conjugate, quat_exp,
                                               quat_log, quat_multiply)
from humanoid_data import make_skeleton
from physics_helpers import FPS, run_frames, standing_simulation

SPIN_RAD_S = 6.0


def spinning_targets(simulation, rest_world, seconds, lift_m=1.0):
    """Targets of the rest pose lifted ``lift_m`` and turning about the vertical through the
    root at SPIN_RAD_S."""
    root = rest_world[0, :3, 3] + [0.0, 0.0, lift_m]
    targets = []
    for frame in range(int(seconds * FPS) + 1):
        turn = np.eye(4)
        turn[:3, :3] = matrix_from_quat(quat_exp([0.0, 0.0, SPIN_RAD_S * frame / FPS]))
        turn[:3, 3] = root - turn[:3, :3] @ rest_world[0, :3, 3]
        targets.append(target_from_world(simulation.ragdoll, turn @ rest_world))
    return targets


def heading_lag_rad(run, targets):
    """(F,) angle between the simulated and the animated root orientation, radians."""
    root = run.log.simulation.ragdoll.root_qpos_adr
    quats = run.log.qpos[:, root + 3:root + 7]
    wanted = np.array([t.root_quat for t in targets[1:len(quats) + 1]])
    return 2.0 * np.arccos(np.clip(np.abs((quats * wanted).sum(axis=1)), 0.0, 1.0))


def turned_about_vertical(target, angle_rad):
    """``target`` with its root turned by ``angle_rad`` about the world's vertical."""
    return TargetPose(target.joint_quat, target.root_pos,
                      quat_multiply(quat_exp([0.0, 0.0, angle_rad]), target.root_quat),
                      target.com_pos)


def setpoint_turn(simulation, rows, target):
    """Angle, radians, of the root servo's setpoint at the frame's first step from ``target``'s
    root orientation."""
    setpoint = rows[0, simulation._root_quat_ctrl]
    return float(np.linalg.norm(quat_log(quat_multiply(setpoint,
                                                       quat_conjugate(target.root_quat)))))


def test_a_body_held_up_by_the_pin_follows_a_spin_faster_than_the_old_limit():
    simulation, _ = standing_simulation(RagdollConfig(assist=1.0))
    targets = spinning_targets(simulation, make_skeleton().rest_world, seconds=1.5)
    simulation.reset(0, targets[0])
    run = run_frames(simulation, targets)
    lag = heading_lag_rad(run, targets)
    assert lag.max() < 0.25, "within 15 degrees of a 6 rad/s spin"
    assert lag[-FPS // 2:].mean() < 0.1
    dof, root = simulation.ragdoll.root_dof_adr, simulation.ragdoll.root_qpos_adr
    turns = matrix_from_quat(run.log.qpos[-FPS // 2:, root + 3:root + 7])
    spin = np.einsum("fij,fj->fi", turns, run.log.qvel[-FPS // 2:, dof + 3:dof + 6])[:, 2]
    assert spin.mean() > 0.9 * SPIN_RAD_S, "it spins as fast as its animation"


def test_the_spin_motors_turn_the_root_about_the_worlds_axes_by_the_damping_times_the_spin():
    simulation, target = standing_simulation()
    model, data, ragdoll = simulation.model, simulation.data, simulation.ragdoll
    motors = ragdoll.root_spin_motors
    assert len(motors) == 3
    root = ragdoll.root_qpos_adr
    data.qpos[root + 3:root + 7] = quat_exp([0.3, -0.2, 0.9])
    dofs = ragdoll.root_dof_adr + np.arange(3, 6)
    generalized = []
    for torque in (0.0, 1.0):
        data.ctrl[model.actuator_ctrladr[motors[2]]] = torque
        mujoco.mj_forward(model, data)
        generalized.append(data.qfrc_actuator[dofs].copy())
    world = data.xmat[ragdoll.body_ids[0]].reshape(3, 3) @ (generalized[1] - generalized[0])
    assert np.allclose(world, [0.0, 0.0, 1.0], atol=1e-9), "1 N*m about the world's Z"

    turned = turned_about_vertical(target, 0.1)
    rows = simulation.control_rows(target, turned)
    damping = model.dof_damping[dofs]
    assert np.allclose(damping, damping[0]) and damping[0] > 0.0
    spin = np.array([0.0, 0.0, 0.1 * FPS])
    assert np.allclose(rows[:, model.actuator_ctrladr[motors]], damping[0] * spin), (
        "the root's damping times the animation's spin, in the world")
    assert setpoint_turn(simulation, rows, target) == pytest.approx(
        0.1 * simulation._substep_fractions[0], rel=1e-3), "the servo's setpoint is not led"


def test_during_a_get_up_the_spin_stays_inside_the_servos_clamp():
    simulation, target = standing_simulation()
    simulation.set_help_limit(0.1)
    turned = turned_about_vertical(target, 0.1)
    rows = simulation.control_rows(target, turned)
    motors = simulation.model.actuator_ctrladr[simulation.ragdoll.root_spin_motors]
    assert not rows[:, motors].any(), "no feed-forward outside the clamp"
    assert setpoint_turn(simulation, rows, target) > 2.0 * 0.1 * (
        simulation._substep_fractions[0]), "the setpoint leads instead"
    simulation.set_help_limit(None)
    rows = simulation.control_rows(target, turned)
    assert rows[:, motors].any(), "once it stands the motors feed the spin forward again"
