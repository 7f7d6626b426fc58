"""The Blender side: pose maths, the physics rig, baking keys, bad input."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.armature_io import ArmatureBridge, basis_channels
from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.session import RagdollSession, build_sessions
from active_ragdoll.physics import RagdollError
from blender_rigs import action_keys, axis_angle, key_action, make_armature, scene_sharing_objects
from humanoid_data import HUMANOID_BONES

ARM_KEYS = {
    "upper_arm.L": [(1, (1, 0, 0, 0)), (12, axis_angle((1, 0, 0), 60)), (24, (1, 0, 0, 0))],
    "forearm.L": [(1, (1, 0, 0, 0)), (12, axis_angle((1, 0, 0), 40)), (24, (1, 0, 0, 0))],
}


def _animated_humanoid(scene, **kwargs):
    obj = make_armature(**kwargs)
    key_action(obj, ARM_KEYS)
    scene.frame_start, scene.frame_end = 1, 24
    return obj


def _curve_data(action):
    """Every key of every F-curve of a layered action, as a comparable structure."""
    return sorted((path, index, co.tobytes()) for (path, index), co in action_keys(action).items())


@pytest.mark.parametrize("transform", [
    {}, {"location": (1.0, -2.0, 0.5), "scale": (2.0, 2.0, 2.0)}])
def test_pose_round_trips_through_mujoco(empty_scene, transform):
    obj = make_armature(**transform)
    obj.rotation_euler = (0.2, -0.1, 0.7) if transform else (0, 0, 0)
    rng = np.random.default_rng(1)
    for pose_bone in obj.pose.bones:
        axis = rng.normal(size=3)
        pose_bone.rotation_quaternion = axis_angle(axis, rng.uniform(-40, 40))
    obj.pose.bones["hips"].location = (0.1, -0.2, 0.05)
    bpy.context.view_layer.update()
    session = RagdollSession(obj, bpy.context.scene, fps=24.0)
    pose, target, _ = session.read_target(obj, bpy.context.evaluated_depsgraph_get())
    session.simulation.reset(1, target)
    basis = session.bridge.compose_basis(pose[None], session.layout.bones,
                                         session.simulation.body_world()[None],
                                         np.array(obj.matrix_world))[0]
    expected = np.array([np.array(obj.pose.bones[name].matrix_basis)
                         for name in session.bridge.names])
    assert np.abs(basis - expected).max() < 1e-5


def test_bake_writes_every_frame_and_keeps_source(empty_scene):
    obj = _animated_humanoid(empty_scene)
    obj.active_ragdoll.bake_to = "PHYSICS"
    source_action = obj.animation_data.action
    before = _curve_data(source_action)
    rest_before = [tuple(b.head_local) + tuple(b.tail_local) for b in obj.data.bones]
    empty_scene.frame_set(7)
    report = bake(obj, empty_scene)
    assert empty_scene.frame_current == 7
    assert _curve_data(source_action) == before
    assert obj.animation_data.action == source_action
    assert [tuple(b.head_local) + tuple(b.tail_local) for b in obj.data.bones] == rest_before

    rig = bpy.data.objects["Humanoid_ragdoll"]
    action = rig.animation_data.action
    assert action.name == report["output_action"] == "Humanoid_physics"
    for _, _, co in _curve_data(action):
        keys = np.frombuffer(co).reshape(-1, 2)
        assert np.array_equal(keys[:, 0], np.arange(1, 25))
        assert np.isfinite(keys).all()
    assert report["frames"] == 24 and report["fps"] == 24.0
    assert report["substeps"] * report["physics_dt_s"] == pytest.approx(1 / 24)
    assert not report["fell"]


def test_baked_pose_follows_the_physics_not_a_copy(empty_scene):
    obj = _animated_humanoid(empty_scene)
    obj.active_ragdoll.bake_to = "PHYSICS"
    report = bake(obj, empty_scene)
    rig = bpy.data.objects["Humanoid_ragdoll"]
    empty_scene.frame_set(12)
    baked = np.array(rig.pose.bones["upper_arm.L"].matrix)
    animated = np.array(obj.pose.bones["upper_arm.L"].matrix)
    error = np.abs(baked - animated).max()
    assert 1e-4 < error < 0.2, "tracks closely, but gravity and inertia leave a trace"
    assert report["tracking"]["mean_joint_error_rad"] < 0.05


def test_two_bakes_are_identical(empty_scene):
    obj = _animated_humanoid(empty_scene)
    bake(obj, empty_scene)
    first = _curve_data(bpy.data.objects["Humanoid_ragdoll"].animation_data.action)
    bake(obj, empty_scene)
    second = _curve_data(bpy.data.objects["Humanoid_ragdoll"].animation_data.action)
    assert first == second
    assert [a.name for a in bpy.data.actions].count("Humanoid_physics") == 1


def test_failed_bake_leaves_nothing_behind(empty_scene):
    obj = _animated_humanoid(empty_scene)
    obj.active_ragdoll.physics_hz = 60.0
    obj.active_ragdoll.kp = 1e5
    obj.active_ragdoll.kd = 0.0
    obj.active_ragdoll.max_torque_nm = 1e6
    key_action(obj, {"upper_arm.L": [(1, (1, 0, 0, 0)), (3, axis_angle((1, 0, 0), 170)),
                                     (5, (1, 0, 0, 0))]}, name="Violent")
    actions_before = {a.name for a in bpy.data.actions}
    with pytest.raises(RagdollError, match="unstable"):
        bake(obj, empty_scene)
    assert {a.name for a in bpy.data.actions} == actions_before
    assert "Humanoid_ragdoll" not in bpy.data.objects


def test_armature_without_animation_stands_in_rest_pose(empty_scene):
    obj = make_armature()
    empty_scene.frame_start, empty_scene.frame_end = 1, 48
    report = bake(obj, empty_scene)
    assert not report["fell"]
    assert report["root_height_m"]["min"] > 0.9 * report["root_rest_height_m"]
    assert report["tracking"]["mean_joint_error_rad"] < 0.02


def test_short_bones_copy_the_target(empty_scene):
    table = dict(HUMANOID_BONES)
    table["tip.L"] = ("hand.L", (0.27, -0.02, 0.70), (0.27, -0.02, 0.6999))
    obj = make_armature(bones=table)
    key_action(obj, {"tip.L": [(1, (1, 0, 0, 0)), (24, axis_angle((0, 0, 1), 30))]})
    empty_scene.frame_start, empty_scene.frame_end = 1, 24
    report = bake(obj, empty_scene)
    assert "tip.L" not in report["simulated_bones"]
    rig = bpy.data.objects["Humanoid_ragdoll"]
    empty_scene.frame_set(24)
    assert np.allclose(rig.pose.bones["tip.L"].rotation_quaternion,
                       axis_angle((0, 0, 1), 30), atol=1e-5)


def test_non_uniform_scale_is_refused(empty_scene):
    obj = _animated_humanoid(empty_scene, scale=(1.0, 2.0, 1.0))
    with pytest.raises(RagdollError, match="non-uniform"):
        bake(obj, empty_scene)


@pytest.mark.parametrize("name, value, message", [
    ("kp", -10.0, "between"), ("kd", float("nan"), "finite"), ("total_mass_kg", 0.0, "between")])
def test_bad_gains_are_refused(empty_scene, name, value, message):
    obj = _animated_humanoid(empty_scene)
    setattr(obj.active_ragdoll, name, value)
    with pytest.raises(RagdollError, match=message):
        bake(obj, empty_scene)
    assert "Humanoid_ragdoll" not in bpy.data.objects


def test_armature_without_bones_is_refused(empty_scene):
    data = bpy.data.armatures.new("Empty")
    obj = bpy.data.objects.new("Empty", data)
    empty_scene.collection.objects.link(obj)
    with pytest.raises(RagdollError, match="no bones"):
        bake(obj, empty_scene)


def test_bake_operator_reports_instead_of_crashing(empty_scene):
    with pytest.raises(RuntimeError, match="Select an armature"):
        bpy.ops.ragdoll.bake()
    with pytest.raises(RuntimeError, match="No object named 'Nobody'"):
        bpy.ops.ragdoll.bake(armature="Nobody")
    obj = _animated_humanoid(empty_scene)
    assert bpy.ops.ragdoll.bake(armature=obj.name) == {"FINISHED"}
    assert "Humanoid_physics" in bpy.data.actions
    assert obj.active_ragdoll.last_report


def test_basis_channels_are_sign_continuous():
    angles = np.linspace(0, 4 * np.pi, 50)
    quats = np.stack([np.cos(angles / 2), np.zeros(50), np.zeros(50), np.sin(angles / 2)], -1)
    basis = np.tile(np.eye(4), (50, 1, 1, 1))
    from active_ragdoll.physics.transforms import matrix_from_quat

    basis[:, 0, :3, :3] = matrix_from_quat(quats)
    _, quaternion, scale = basis_channels(basis)
    assert np.all(np.sum(quaternion[1:, 0] * quaternion[:-1, 0], -1) > 0)
    assert np.allclose(scale, 1.0)


def test_bridge_orders_parents_first(empty_scene):
    obj = make_armature()
    bridge = ArmatureBridge(obj)
    assert all(parent < index for index, parent in enumerate(bridge.parents))
    assert set(bridge.names) == {b.name for b in obj.data.bones}


def test_sessions_read_the_colliders_of_the_scene_they_are_given(walk_scene):
    source = bpy.data.objects["Humanoid"]
    other = bpy.data.scenes.new("Other")
    other.collection.objects.link(source)
    corners = [(x, y, z) for x in (-0.3, 0.3) for y in (-0.3, 0.3) for z in (0.0, 0.5)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh = bpy.data.meshes.new("Crate")
    mesh.from_pydata(corners, [], faces)
    crate = bpy.data.objects.new("Crate", mesh)
    crate.location = (3.0, 0.0, 0.0)
    crate.ragdoll_collider = True
    other.collection.objects.link(crate)
    assert bpy.context.scene is not other
    assert "Crate" in [c.name for c in build_sessions([source], other)[0].colliders]
    assert "Crate" not in [c.name for c in build_sessions([source], walk_scene)[0].colliders]


def test_a_bake_reads_the_animation_of_the_scene_it_is_given(walk_scene):
    """A scene that is not the context's: its own frames are evaluated, not the context's."""
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll.bake_to = "PHYSICS"
    report = bake(source, walk_scene, 1, 12)
    expected = action_keys(bpy.data.actions[report["output_action"]])
    other = scene_sharing_objects(walk_scene)
    walk_scene.frame_set(30)  # the context's scene shows another pose
    assert bpy.context.scene is not other
    report = bake(source, other, 1, 12)
    keys = action_keys(bpy.data.actions[report["output_action"]])
    assert keys.keys() == expected.keys()
    assert all(np.array_equal(keys[key], expected[key]) for key in expected)
    assert walk_scene.frame_current == 30
