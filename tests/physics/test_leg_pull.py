"""The leg pull: the stance feet push the body toward its animated path through friction.

Physical facts on the Blender-free test humanoid: its animation moves the whole body 6 cm
forward. Without the pull only the pin's share pulls it there; with it the feet push the
body forward through the ground, with joint torques only, and the outside help falls.
"""

import numpy as np
from active_ragdoll.physics import RagdollConfig, TargetPose
from active_ragdoll.physics.config import GRAVITY_MS2, SETTINGS_BY_NAME
from physics_helpers import run_frames, standing_simulation

SHIFT_M = 0.06
FRAMES = 48


def shifted_stand(leg_pull):
    """(simulation, Run) of the test humanoid whose target stands SHIFT_M ahead in +x."""
    simulation, rest = standing_simulation(RagdollConfig(leg_pull=leg_pull))
    shift = np.array([SHIFT_M, 0.0, 0.0])
    ahead = TargetPose(rest.joint_quat.copy(), rest.root_pos + shift, rest.root_quat.copy(),
                       rest.com_pos + shift)
    return simulation, run_frames(simulation, [rest] + [ahead] * FRAMES)


def com_x(simulation):
    return simulation.data.subtree_com[simulation.ragdoll.body_ids[0]][0]


def test_leg_pull_is_off_by_default_and_a_share():
    setting = SETTINGS_BY_NAME["leg_pull"]
    assert setting.default == 0.0
    assert (setting.minimum, setting.maximum) == (0.0, 1.0)


def test_with_the_pull_the_feet_push_the_body_to_its_target_without_outside_help():
    """The whole animation, feet included, moves 6 cm: without the pull only the pin's
    share drags the body (and the feet under it) there, and it stays 2.4 cm short; with it
    the feet push the body through the ground to within a centimetre, and the pin's force
    falls to a sixth."""
    origin = com_x(standing_simulation()[0])
    without, run_without = shifted_stand(0.0)
    pulled, run_pulled = shifted_stand(1.0)
    assert SHIFT_M - (com_x(without) - origin) > 0.015
    assert abs(SHIFT_M - (com_x(pulled) - origin)) < 0.01
    weight = pulled.model.body_mass[pulled.ragdoll.body_ids].sum() * GRAVITY_MS2
    help_without = np.linalg.norm(run_without.log.external_force_n[-24:, :2], axis=1).mean()
    help_pulled = np.linalg.norm(run_pulled.log.external_force_n[-24:, :2], axis=1).mean()
    assert help_pulled < 0.3 * help_without, "the pull is made by the legs, not by the pin"
    assert help_pulled / weight < 0.02
