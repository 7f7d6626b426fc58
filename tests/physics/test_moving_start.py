"""A bake starts the ragdoll moving as its animation moves at the first frame.

Motion capture starts mid-stride: started at rest, a walker lags its animation by the
distance its legs need to reach the walk's speed, and never makes it up.
"""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig, TargetPose
from physics_helpers import FPS, standing_simulation

SPEED_MS = 1.2


def glide(rest, frames, height_m=1.0):
    """Targets of the rest pose lifted ``height_m`` and moving along +x at SPEED_MS."""
    targets = []
    for frame in range(frames):
        shift = np.array([SPEED_MS * frame / FPS, 0.0, height_m])
        targets.append(TargetPose(rest.joint_quat.copy(), rest.root_pos + shift,
                                  rest.root_quat.copy(), rest.com_pos + shift))
    return targets


def root_x_after(moving, frames=6):
    """Root x travelled in ``frames`` frames by a free ragdoll (no pin, no joint servos)
    thrown into the air, started at rest or with the animation's velocity."""
    simulation, rest = standing_simulation(RagdollConfig(pin_strength=0.0, kp=0.0))
    targets = glide(rest, frames + 1)
    simulation.world.reset(1, [targets[0]], [targets[1]] if moving else None)
    start = simulation.data.qpos[0]
    for index in range(frames):
        simulation.step_frame(targets[index], targets[index + 1])
    return simulation.data.qpos[0] - start


def test_reset_gives_the_animations_velocity():
    simulation, rest = standing_simulation()
    targets = glide(rest, 2)
    simulation.world.reset(1, [targets[0]], [targets[1]])
    dof = simulation.ragdoll.root_dof_adr
    assert simulation.data.qvel[dof:dof + 3] == pytest.approx([SPEED_MS, 0.0, 0.0], abs=1e-6)
    joints = simulation.ragdoll.joint_dof_adr[:, None] + np.arange(3)
    assert np.abs(simulation.data.qvel[joints]).max() < 1e-6


def test_a_body_started_moving_flies_on_and_one_started_at_rest_does_not():
    travelled = SPEED_MS * 6 / FPS
    assert root_x_after(moving=True) == pytest.approx(travelled, rel=0.02)
    assert abs(root_x_after(moving=False)) < 0.01 * travelled
