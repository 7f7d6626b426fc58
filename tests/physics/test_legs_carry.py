"""Who carries the body: the external help a bake needs, and the stance legs that replace it.

Physical facts on the Blender-free test humanoid standing still: with no pin the ground
carries all the weight and the help is zero; the old root pin (assist 1) carries most of
the weight itself, so the feet barely press on the floor; with the legs carrying (assist
0.1) the ground carries nearly all of it. The help measure is checked against the pin
actuators' own forces, and against the weight (ground + help = weight while at rest).
"""

import mujoco
import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig
from active_ragdoll.physics.config import GRAVITY_MS2
from active_ragdoll.physics.feet.feet_report import external_help, planted_feet
from physics_helpers import run_frames, standing_simulation

STILL_FRAMES = 48


def stand(**settings):
    """(simulation, Run) of the test humanoid holding its rest pose for STILL_FRAMES."""
    simulation, target = standing_simulation(RagdollConfig(**settings))
    return simulation, run_frames(simulation, [target] * (STILL_FRAMES + 1))


def weight_n(simulation):
    return simulation.model.body_mass[simulation.ragdoll.body_ids].sum() * GRAVITY_MS2


def settled(values):
    """The last second of a still stand (after the first contacts settle)."""
    return values[-24:]


def test_without_a_pin_the_ground_carries_everything_and_the_help_is_zero():
    simulation, run = stand(pin_strength=0.0)
    log = run.log
    assert np.abs(log.external_force_n).max() == 0.0
    assert np.abs(log.external_torque_nm).max() == 0.0
    ground = settled(log.ground_force_n) / weight_n(simulation)
    assert ground.mean() == pytest.approx(1.0, abs=0.03)


def test_the_help_is_the_pin_actuators_force_and_ground_plus_help_is_the_weight():
    simulation, run = stand(assist=1.0)
    model, data, ragdoll = simulation.model, simulation.data, simulation.ragdoll
    pin_force = data.actuator_force[model.actuator_outadr[ragdoll.root_position_actuators]]
    np.testing.assert_allclose(run.log.external_force_n[-1], pin_force, atol=1e-9)
    total = settled(run.log.ground_force_n) + settled(run.log.external_force_n[:, 2])
    assert total.mean() == pytest.approx(weight_n(simulation), rel=0.03)
    assert model.opt.gravity[2] == -GRAVITY_MS2


def test_the_old_pin_carries_most_of_the_weight_and_the_legs_carry_it_at_low_assist():
    old_simulation, old = stand(assist=1.0)
    new_simulation, new = stand(assist=0.1)
    old_ground = settled(old.log.ground_force_n).mean() / weight_n(old_simulation)
    new_ground = settled(new.log.ground_force_n).mean() / weight_n(new_simulation)
    new_help = np.linalg.norm(settled(new.log.external_force_n), axis=1).mean() / weight_n(
        new_simulation)
    assert old_ground < 0.5, "the root pin used to carry more than half the weight"
    assert new_ground > 0.9
    assert new_help < 0.1
    assert new.root_height_m[-1] > 0.95 * old.root_height_m[-1], "it stands as tall"
    model, data = new_simulation.model, new_simulation.data
    springs = data.actuator_force[model.actuator_outadr[new_simulation.ragdoll.leg_springs]]
    assert springs.sum() > 0.8 * weight_n(new_simulation), "the legs' springs push"
    old_springs = old_simulation.data.actuator_force[
        model.actuator_outadr[old_simulation.ragdoll.leg_springs]]
    assert np.abs(old_springs).max() == 0.0, "and are off while the pin does it all"


def test_without_legs_carrying_the_control_is_the_old_root_pin_exactly():
    simulation, _ = stand(assist=1.0)
    assert not simulation.legs_carry
    assert not simulation.interactive


def test_the_report_counts_every_stepped_frame_and_the_planted_ones():
    simulation, run = stand(assist=0.1)
    planted = planted_feet(run.log, run.targets)
    assert len(planted.legs) == 2 and planted.mask.all(), \
        "a still stand has both feet planted throughout"
    help_ = external_help(run.log, planted.mask)
    assert help_["planted_frames"] == STILL_FRAMES - 1
    assert help_["ground_share_planted"] > 0.85
    assert help_["max_fraction_of_weight"] >= help_["mean_fraction_of_weight"]


def test_heels_reach_behind_the_ankles_without_mass_or_rest_contact():
    simulation, _ = standing_simulation()
    model, data, ragdoll = simulation.model, simulation.data, simulation.ragdoll
    assert len(ragdoll.heel_geoms) == 2
    layout = ragdoll.layout
    np.testing.assert_allclose(model.body_mass[ragdoll.body_ids], layout.masses_kg)
    mujoco.mj_forward(model, data)
    for foot, heel in ragdoll.heel_geoms.items():
        ankle = data.xpos[ragdoll.body_ids[foot]]
        toe_direction = data.geom_xpos[ragdoll.geoms[foot]] - ankle
        behind = (data.geom_xpos[heel] - ankle)[:2] @ toe_direction[:2]
        assert behind < 0.0, "the heel is behind the ankle"
        bottom = data.geom_xpos[heel][2] - model.geom_size[heel][0]
        lowest = min(_lowest_point(model, data, geom) for geom in ragdoll.foot_geoms
                     if geom != heel)
        assert bottom == pytest.approx(lowest, abs=0.002), "the heel is level with the sole"


def _lowest_point(model, data, geom):
    """Lowest z of a capsule or sphere geom's surface."""
    axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
    half = model.geom_size[geom][1] if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CAPSULE \
        else 0.0
    return data.geom_xpos[geom][2] - abs(axis[2]) * half - model.geom_size[geom][0]


def test_with_a_low_turn_assist_the_legs_turn_the_pelvis_and_the_pin_lets_go():
    legs, run = stand(assist=0.1, turn_assist=0.1)
    pin, _ = stand(assist=0.1)
    actuator = legs.ragdoll.root_rotation_actuator
    stiffness = [s.model.actuator_gainprm[actuator, 0] for s in (legs, pin)]
    assert stiffness[0] == pytest.approx(0.1 * stiffness[1])
    assert legs.support.turn_share == pytest.approx(0.9)
    assert np.abs(legs.support.torque).max() > 0.0, "the stance legs' joints turn it"
    assert pin.support.turn_share == 0.0 and not np.abs(pin.support.torque).any()
    assert run.root_height_m[-1] > 0.95 * run.root_height_m[0], "it still stands"
