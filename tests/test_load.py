"""Carrying a load in Blender: the bake keys the carried box, bad loads are refused, live
changes (the physics of the hold and posture: tests/physics/test_load_hold.py)."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.physics import RagdollError
from blender_rigs import key_action, make_armature

REACH_RAD = 1.2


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


def test_convex_hull_load_is_carried(empty_scene):
    obj, box = _carry_scene(empty_scene)
    obj.active_ragdoll.load.use_box = False
    report = bake(obj, empty_scene)
    assert report["load"]["held_frames"] >= 45 and not report["load"]["dropped"]
