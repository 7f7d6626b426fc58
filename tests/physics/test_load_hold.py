"""Carrying a load: grab, hold, drop, the posture that adapts to the mass, the levelling grip."""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.load.feature import LoadFeature
from active_ragdoll.physics.load.hold import LoadSpec
from active_ragdoll.physics.targets import body_frames, target_from_bodies
from active_ragdoll.physics.transforms import quat_exp, quat_multiply
from physics_helpers import load_of, standing_simulation, with_features

REACH_RAD = 1.2
BOX_CENTRE = (0.0, -0.56, 1.17)
BOX_HALF = (0.17, 0.1, 0.1)


def _reach_target(simulation, rest):
    names = simulation.ragdoll.layout.names[1:]
    joint = rest.joint_quat.copy()
    for side in "LR":
        index = names.index(f"upper_arm.{side}")
        joint[index] = quat_multiply(joint[index], quat_exp(np.array([REACH_RAD, 0.0, 0.0])))
    return type(rest)(joint, rest.root_pos, rest.root_quat, rest.com_pos)


def _reaching_with_box(mass_kg, method="whole_body"):
    """(simulation, target): the standing humanoid reaching out to a box of ``mass_kg``
    between its hands, reset to that pose."""
    simulation, rest = standing_simulation()
    pose = np.eye(4)
    pose[:3, 3] = BOX_CENTRE
    load = LoadSpec("Box", mass_kg, pose, half_extents_m=np.array(BOX_HALF))
    simulation = with_features(simulation, [LoadFeature(load, method)])
    target = _reach_target(simulation, rest)
    simulation.reset(1, target)
    return simulation, target


def carry(mass_kg, method="whole_body", frames=48, grab=True):
    """Hold a box in outstretched arms for ``frames``; returns the simulation and per-frame data."""
    simulation, target = _reaching_with_box(mass_kg, method)
    heights, leans, support = [], [], []
    for _ in range(frames):
        simulation.step_frame(target, target, {"grab": grab})
        heights.append(load_of(simulation).pose(simulation)[2, 3])
        leans.append(load_of(simulation).posture.lean_rad)
        support.append(load_of(simulation).posture.support_distance_m())
    return simulation, np.array(heights), np.array(leans), np.array(support)


def test_held_box_stays_in_the_hands():
    simulation, heights, _, _ = carry(10.0)
    assert [e[0] for e in simulation.hold.events] == ["grabbed"]
    assert heights.min() > BOX_CENTRE[2] - 0.2, "a held box does not fall"


def test_without_grab_the_box_falls():
    _, heights, _, _ = carry(10.0, grab=False)
    assert heights[-1] < 0.15


def test_lean_grows_with_mass_and_keeps_balance():
    leans = [carry(mass)[2][10:].mean() for mass in (1e-6, 5.0, 15.0, 30.0)]
    assert all(a < b for a, b in zip(leans, leans[1:])), leans
    _, _, _, support = carry(15.0)
    assert np.mean(support[10:] == 0.0) >= 0.95


def test_the_legs_posture_moves_the_pelvis_back_and_down_and_keeps_the_feet():
    """whole_body_legs's target: the pelvis goes back along the load's direction by the hip
    shift and down, every leg is solved so its ankle and foot keep their world frames, and
    the knees bend more; forward kinematics of a target gives back the same target."""
    simulation = carry(30.0, method="whole_body_legs", frames=24)[0]
    posture, layout = load_of(simulation).posture, simulation.ragdoll.layout
    rest_local = layout.rest_local()
    target = _reach_target(simulation, standing_simulation()[1])
    before = body_frames(layout, rest_local, target)
    again = target_from_bodies(simulation.ragdoll, before)
    np.testing.assert_allclose(body_frames(layout, rest_local, again), before, atol=1e-9)
    assert posture.hip_shift_m > 0.01
    after = body_frames(layout, rest_local, posture.apply(target))
    moved = after[0, :3, 3] - before[0, :3, 3]
    np.testing.assert_allclose(moved[:2], -posture.direction[:2] * posture.hip_shift_m,
                               atol=1e-9)
    assert moved[2] == pytest.approx(-posture.pelvis_drop_m) and moved[2] < 0.0
    for thigh, shin, foot in posture.leg_chains:
        np.testing.assert_allclose(after[foot], before[foot], atol=1e-6)
        bent = [np.arccos(np.clip(np.dot(*(_unit(frames[b, :3, 3] - frames[a, :3, 3])
                                          for a, b in ((thigh, shin), (shin, foot)))), -1, 1))
                for frames in (before, after)]
        assert bent[1] > bent[0] + 0.05


def _unit(vector):
    return vector / np.linalg.norm(vector)


def test_far_too_heavy_load_breaks_the_hold_without_exploding():
    simulation, heights, _, _ = carry(200.0)
    kinds = [e[0] for e in simulation.hold.events]
    assert "dropped" in kinds
    assert np.isfinite(simulation.data.qpos).all()
    assert heights[-1] < 0.3


def test_load_spec_refuses_bad_mass():
    with pytest.raises(RagdollError, match="mass"):
        LoadSpec("Box", -1.0, np.eye(4), half_extents_m=np.ones(3))
    with pytest.raises(RagdollError, match="mass"):
        LoadSpec("Box", float("nan"), np.eye(4), half_extents_m=np.ones(3))


def test_heavier_load_takes_more_effort():
    efforts = []
    for mass in (1.0, 10.0, 25.0):
        simulation, _, _, _ = carry(mass, frames=36)
        efforts.append(np.linalg.norm(
            simulation.data.actuator_force[simulation.joint_force_index], axis=-1).sum())
    assert efforts[0] < efforts[1] < efforts[2]


def _tilt_deg(simulation):
    """Angle (degrees) of the load's up axis from the vertical."""
    return float(np.degrees(np.arccos(np.clip(load_of(simulation).pose(simulation)[2, 2], -1.0, 1.0))))


def _knocked_tilts(mass_kg):
    """Tilts (degrees) of a box held in outstretched arms, frame by frame, after a 40 N*m
    twist about the line between the hands for 0.2 s (once its weight is on the hands)."""
    simulation, target = _reaching_with_box(mass_kg)
    while simulation.hold.carried_share < 1.0 or simulation.frame < 24:
        simulation.step_frame(target, target, {"grab": True})
    hold, data = simulation.hold, simulation.data
    hands = data.xpos[simulation.ragdoll.body_ids[hold.hand_indices]]
    line = (hands[1] - hands[0]) / np.linalg.norm(hands[1] - hands[0])
    tilts = []
    for frame in range(36):
        data.xfrc_applied[hold.body, 3:] = 40.0 * line if frame < 5 else 0.0
        simulation.step_frame(target, target, {"grab": True})
        tilts.append(_tilt_deg(simulation))
    assert [event for event, *_ in hold.events] == ["grabbed"]
    return np.array(tilts)


def test_the_levelling_grip_holds_a_knocked_box_level(monkeypatch):
    """A 20 kg box held at arm's length, twisted about the line between the hands (which
    only the wrists hold): with the levelling grip (physics.load.grip) it turns less and settles
    back; with the grip's spring and damper off it turns further and still rocks."""
    from active_ragdoll.physics.load import grip

    levelled = _knocked_tilts(20.0)
    monkeypatch.setattr(grip, "LEVEL_GAIN", 0.0)
    monkeypatch.setattr(grip, "LEVEL_DAMPING_RATIO", 0.0)
    loose = _knocked_tilts(20.0)
    assert levelled.max() < 0.7 * loose.max(), (levelled.max(), loose.max())
    assert levelled[-12:].max() < loose[-12:].max()
