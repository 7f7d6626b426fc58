"""Carrying a load: grab, hold, drop, and the posture that adapts to the mass."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.load.feature import LoadFeature
from active_ragdoll.physics.load.hold import LoadSpec
from active_ragdoll.physics.targets import body_frames, target_from_bodies
from active_ragdoll.physics.transforms import quat_exp, quat_multiply
from blender_rigs import key_action, make_armature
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
        simulation.step_frame(target, target, grab=grab)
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


def _carry_scene(scene, mass=10.0):
    """The test humanoid reaching forward, a box between its hands, grab keyed on at frame 2."""
    obj = make_armature()
    reach = (np.cos(REACH_RAD / 2), np.sin(REACH_RAD / 2), 0.0, 0.0)
    key_action(obj, {f"upper_arm.{s}": [(1, reach), (48, reach)] for s in "LR"})
    scene.frame_set(1)
    hands = [obj.matrix_world @ ((obj.pose.bones[f"hand.{s}"].head + obj.pose.bones[f"hand.{s}"].tail)
                                 / 2) for s in "LR"]
    centre = (hands[0] + hands[1]) / 2
    hand_radius = 0.2 * obj.data.bones["hand.L"].length
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=centre)
    box = bpy.context.active_object
    box.name = "Box"
    box.scale = (abs(hands[0].x - hands[1].x) - 2 * hand_radius + 0.01, 0.2, 0.2)
    settings = obj.active_ragdoll.load
    settings.object, settings.load_mass_kg = box, mass
    settings.grab = False
    obj.keyframe_insert("active_ragdoll.load.grab", frame=1)
    settings.grab = True
    obj.keyframe_insert("active_ragdoll.load.grab", frame=2)
    scene.frame_start, scene.frame_end = 1, 48
    return obj, box


def test_bake_keys_the_carried_box_and_reports(empty_scene):
    obj, box = _carry_scene(empty_scene)
    bpy.context.view_layer.update()
    box_matrix = [tuple(row) for row in box.matrix_world]
    report = bake(obj, empty_scene)
    load = report["load"]
    assert load["mass_kg"] == 10.0 and load["held_frames"] >= 45 and not load["dropped"]
    assert load["grab_frames"] == [2, 48]
    assert load["com_support_distance_m"]["max"] >= 0.0
    copy = bpy.data.objects["Box_physics"]
    assert copy.animation_data.action.name == load["output_action"] == "Box_physics"
    assert [tuple(row) for row in box.matrix_world] == box_matrix, "the load itself is untouched"
    assert box.animation_data is None
    empty_scene.frame_set(48)
    assert copy.matrix_world.translation.z > 0.9, "the baked box is still in the hands"


def test_zero_kg_load_is_the_same_as_no_load(empty_scene):
    obj, _ = _carry_scene(empty_scene, mass=0.0)
    with_zero = bake(obj, empty_scene)
    assert "load" not in with_zero and any("0 kg" in w for w in with_zero["warnings"])
    keys_zero = _action_keys(bpy.data.objects["Humanoid_ragdoll"])
    obj.active_ragdoll.load.object = None
    without = bake(obj, empty_scene)
    assert np.abs(keys_zero - _action_keys(bpy.data.objects["Humanoid_ragdoll"])).max() < 1e-6
    assert any("no load" in w for w in without["warnings"]), "grab keyed, no load: warned"


def _action_keys(rig):
    values = []
    for layer in rig.animation_data.action.layers:
        for bag in layer.strips[0].channelbags:
            for curve in bag.fcurves:
                co = np.empty(len(curve.keyframe_points) * 2)
                curve.keyframe_points.foreach_get("co", co)
                values.append(co)
    return np.concatenate(values)


@pytest.mark.parametrize("problem", ["negative", "nan", "parented", "not_mesh"])
def test_bad_load_is_refused(empty_scene, problem):
    obj, box = _carry_scene(empty_scene)
    if problem == "negative":
        obj.active_ragdoll.load.load_mass_kg = -3.0
    elif problem == "nan":
        obj.active_ragdoll.load.load_mass_kg = float("nan")
    elif problem == "parented":
        box.parent = obj
    else:
        empty = bpy.data.objects.new("Marker", None)
        empty_scene.collection.objects.link(empty)
        obj.active_ragdoll.load.object = empty
    actions = {a.name for a in bpy.data.actions}
    with pytest.raises(RagdollError, match="mass|part of the rig|not a mesh"):
        bake(obj, empty_scene)
    assert {a.name for a in bpy.data.actions} == actions


def test_add_load_operator_sets_the_load(empty_scene):
    obj = make_armature()
    bpy.ops.mesh.primitive_cube_add(size=0.3, location=(0, -0.6, 0.15))
    box = bpy.context.active_object
    assert bpy.ops.ragdoll.add_load(armature=obj.name, load=box.name, load_mass_kg=5.0) == {"FINISHED"}
    assert obj.active_ragdoll.load.object == box and obj.active_ragdoll.load.load_mass_kg == 5.0
    with pytest.raises(RuntimeError, match="must be a mesh"):
        bpy.ops.ragdoll.add_load(armature=obj.name, load=obj.name)


def test_live_load_mass_change_needs_no_rebuild(empty_scene):
    from active_ragdoll.addon import live

    obj, _ = _carry_scene(empty_scene)
    empty_scene.frame_set(1)
    bpy.ops.ragdoll.live(armature=obj.name)
    for frame in range(2, 6):
        empty_scene.frame_set(frame)
    session = live.live_session(obj.name)
    assert session.simulation.hold.held
    obj.active_ragdoll.load.load_mass_kg = 25.0
    empty_scene.frame_set(6)
    assert live.live_session(obj.name) is session
    load_body = session.simulation.hold.body
    assert session.simulation.model.body_mass[load_body] == pytest.approx(25.0)
    copy = bpy.data.objects["Box_physics"]
    assert copy.matrix_world.translation.z > 0.9, "the live box moves with the hands"


def test_heavier_load_takes_more_effort():
    efforts = []
    for mass in (1.0, 10.0, 25.0):
        simulation, _, _, _ = carry(mass, frames=36)
        efforts.append(np.linalg.norm(
            simulation.data.actuator_force[simulation.joint_force_index], axis=-1).sum())
    assert efforts[0] < efforts[1] < efforts[2]


def test_convex_hull_load_is_carried(empty_scene):
    obj, box = _carry_scene(empty_scene)
    obj.active_ragdoll.load.use_box = False
    report = bake(obj, empty_scene)
    assert report["load"]["held_frames"] >= 45 and not report["load"]["dropped"]


def _tilt_deg(simulation):
    """Angle (degrees) of the load's up axis from the vertical."""
    return float(np.degrees(np.arccos(np.clip(load_of(simulation).pose(simulation)[2, 2], -1.0, 1.0))))


def _knocked_tilts(mass_kg):
    """Tilts (degrees) of a box held in outstretched arms, frame by frame, after a 40 N*m
    twist about the line between the hands for 0.2 s (once its weight is on the hands)."""
    simulation, target = _reaching_with_box(mass_kg)
    while simulation.hold.carried_share < 1.0 or simulation.frame < 24:
        simulation.step_frame(target, target, grab=True)
    hold, data = simulation.hold, simulation.data
    hands = data.xpos[simulation.ragdoll.body_ids[hold.hand_indices]]
    line = (hands[1] - hands[0]) / np.linalg.norm(hands[1] - hands[0])
    tilts = []
    for frame in range(36):
        data.xfrc_applied[hold.body, 3:] = 40.0 * line if frame < 5 else 0.0
        simulation.step_frame(target, target, grab=True)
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
