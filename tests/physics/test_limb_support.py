"""The limbs' supports (physics.support): besides the soles, hands, elbows, knees, thighs and a
back carry a share of the weight where they and the animation are on the ground. What MuJoCo
compiled is read back: each is a site actuator between the pelvis's site and the body's
centre of mass whose length, once its gear is turned to the world's vertical, is the pelvis's
height above that body in metres, and whose gains carry the share of the weight it is given."""

import mujoco
import numpy as np

from active_ragdoll.physics.config import GRAVITY_MS2
from active_ragdoll.physics.support import LIMB_SUPPORT_ROLES, lever_shares, limb_support_bodies
from physics_helpers import standing_simulation


def test_every_limb_support_compiles_as_a_vertical_servo_from_the_pelvis():
    simulation, _ = standing_simulation()
    model, data, ragdoll = simulation.model, simulation.data, simulation.ragdoll
    bodies = limb_support_bodies(ragdoll.layout)
    assert {ragdoll.layout.roles[body] for body in bodies} == set(LIMB_SUPPORT_ROLES)
    assert len(ragdoll.limb_supports) == len(bodies) == 12
    pelvis_site = model.site(f"{ragdoll.layout.names[0]}_legs").id
    for body, actuator in zip(bodies, ragdoll.limb_supports):
        assert model.actuator_trntype[actuator] == mujoco.mjtTrn.mjTRN_SITE
        site, reference = model.actuator_trnid[actuator]
        assert reference == pelvis_site
        assert model.site_bodyid[site] == ragdoll.body_ids[body]

    support = simulation.support
    support._write_limbs(np.full(len(bodies), 0.5), support.mass_kg)
    mujoco.mj_forward(model, data)
    lengths = data.actuator_length[model.actuator_outadr[ragdoll.limb_supports]]
    sites = model.actuator_trnid[ragdoll.limb_supports, 0]
    heights = data.site_xpos[pelvis_site, 2] - data.site_xpos[sites, 2]
    np.testing.assert_allclose(lengths, heights, atol=1e-9)
    assert np.ptp(heights) > 0.5, "the hands hang below the pelvis, the chest is above it"

    # Half the body's weight each, pushing the pelvis up (a positive force lengthens).
    data.ctrl[model.actuator_ctrladr[ragdoll.limb_supports]] = lengths
    mujoco.mj_forward(model, data)
    forces = data.actuator_force[model.actuator_outadr[ragdoll.limb_supports]]
    np.testing.assert_allclose(forces, 0.5 * support.mass_kg * GRAVITY_MS2, rtol=1e-6)


def test_the_supports_share_the_weight_so_their_mean_lies_under_the_centre_of_mass():
    com = np.array([0.25, 0.0, 0.9])
    hand, knee, foot = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), None
    shares = lever_shares([hand, foot, knee], com)
    np.testing.assert_allclose(shares, [0.75, 0.0, 0.25], atol=1e-3)
    triangle = [np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])]
    shares = lever_shares(triangle, np.array([0.25, 0.25, 0.9]))
    np.testing.assert_allclose(shares @ np.array(triangle)[:, :2], [0.25, 0.25], atol=2e-3)
    assert abs(shares.sum() - 1.0) < 1e-12 and (shares >= 0.0).all()
    beyond = lever_shares([hand, knee], np.array([2.0, 0.0, 0.9]))
    np.testing.assert_allclose(beyond, [0.0, 1.0], err_msg="a centre of mass past the knee")
