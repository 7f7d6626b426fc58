"""The leg pull: the stance feet push the body toward its animated path through friction.

Physical facts on the Blender-free test humanoid: its animation moves the whole body forward.
Without the pull only the pin's share pulls it there; with it the feet push the body forward
through the ground, with joint torques only, and the outside help falls. The pull acts only
on a body more than 2 cm behind (physics.support's gate).
"""

import numpy as np
from active_ragdoll.physics import RagdollConfig, TargetPose
from active_ragdoll.physics.config import GRAVITY_MS2, SETTINGS_BY_NAME
from physics_helpers import run_frames, standing_simulation

FRAMES = 48


def shifted_stand(leg_pull, shift_m):
    """(simulation, Run) of the test humanoid whose target stands ``shift_m`` ahead in +x."""
    simulation, rest = standing_simulation(RagdollConfig(leg_pull=leg_pull))
    shift = np.array([shift_m, 0.0, 0.0])
    ahead = TargetPose(rest.joint_quat.copy(), rest.root_pos + shift, rest.root_quat.copy(),
                       rest.com_pos + shift)
    return simulation, run_frames(simulation, [rest] + [ahead] * FRAMES)


def com_x(simulation):
    return simulation.data.subtree_com[simulation.ragdoll.body_ids[0]][0]


def horizontal_help_n(run):
    """Mean horizontal force of the pin over the last 24 frames, N."""
    return np.linalg.norm(run.log.external_force_n[-24:, :2], axis=1).mean()


def test_leg_pull_is_on_by_default_and_a_share():
    setting = SETTINGS_BY_NAME["leg_pull"]
    assert setting.default == 1.0
    assert (setting.minimum, setting.maximum) == (0.0, 1.0)


def test_a_body_that_keeps_up_is_left_to_its_joints():
    """A target 3 cm ahead: the body ends 1.1 cm short, under the gate (PULL_GATE_START_M),
    so the pull never acts and the run is the same step for step as without it."""
    without, _ = shifted_stand(0.0, 0.03)
    pulled, _ = shifted_stand(1.0, 0.03)
    assert pulled.support.pull_gate == 0.0
    assert np.array_equal(without.data.qpos, pulled.data.qpos)


def test_a_body_that_lags_is_pushed_by_its_feet_without_outside_help():
    """A target 12 cm ahead, feet included: without the pull only the pin's share drags the
    body (and the feet under it) there, and it stays 4.3 cm short; with it the feet push the
    body through the ground to 2.8 cm short (the gate closes as the lag nears 2 cm), and the
    pin's horizontal force falls from 76 to 44 N."""
    shift = 0.12
    origin = com_x(standing_simulation()[0])
    without, run_without = shifted_stand(0.0, shift)
    pulled, run_pulled = shifted_stand(1.0, shift)
    assert shift - (com_x(without) - origin) > 0.04
    assert shift - (com_x(pulled) - origin) < 0.032
    weight = pulled.model.body_mass[pulled.ragdoll.body_ids].sum() * GRAVITY_MS2
    assert horizontal_help_n(run_pulled) < 0.7 * horizontal_help_n(run_without), (
        "the pull is made by the legs, not by the pin")
    assert horizontal_help_n(run_pulled) / weight < 0.1
