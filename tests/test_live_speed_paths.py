"""The live preview's one-frame paths give what the general (many-frame) paths give."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon import live
from active_ragdoll.addon.armature_io import basis_channels
from active_ragdoll.addon.physics_rig import ensure_physics_rig
from active_ragdoll.addon.session import RagdollSession
from active_ragdoll.physics import target_from_world
from active_ragdoll.physics import transforms
from blender_rigs import axis_angle, live_humanoid, make_armature
from humanoid_data import HUMANOID_BONES

TOLERANCE = 1e-12


def _short_bones_table():
    """The humanoid under a separate (unsimulated) root, with a bone too short to simulate
    (it copies the target) under the left hand and a finger below that (simulated when its
    role is set)."""
    table = {"root": (None, (0.0, 0.0, 0.0), (0.0, 0.3, 0.0))}
    for name, (parent, head, tail) in HUMANOID_BONES.items():
        table[name] = (parent or "root", head, tail)
    table["tip.L"] = ("hand.L", (0.27, -0.02, 0.70), (0.27, -0.02, 0.6999))
    table["finger.L"] = ("tip.L", (0.27, -0.02, 0.6999), (0.27, -0.02, 0.62))
    return table


def _turned_bones_table():
    """The humanoid with every bone that has children pointing its tail off the chain in a
    random direction: its body's frame is turned from its bone's (body_offsets)."""
    parents = {parent for parent, _, _ in HUMANOID_BONES.values() if parent}
    rng = np.random.default_rng(5)
    table = {}
    for name, (parent, head, tail) in HUMANOID_BONES.items():
        if name in parents:
            direction = rng.normal(size=3)
            tail = tuple(np.array(head) + np.linalg.norm(np.subtract(tail, head))
                         * direction / np.linalg.norm(direction))
        table[name] = (parent, head, tail)
    return table


def _posed(bones, rotation, location, scale):
    obj = make_armature(bones=bones, location=location, scale=scale)
    obj.rotation_euler = rotation
    if "finger.L" in obj.pose.bones:
        obj.pose.bones["finger.L"].active_ragdoll.role = "generic"
    rng = np.random.default_rng(3)
    for pose_bone in obj.pose.bones:
        pose_bone.rotation_quaternion = axis_angle(rng.normal(size=3), rng.uniform(-40, 40))
    obj.pose.bones["hips"].location = (0.1, -0.2, 0.05)
    obj.pose.bones["head"].scale = (1.2, 0.9, 1.1)
    bpy.context.view_layer.update()
    return obj


RIGS = [(False, (0, 0, 0), (0, 0, 0), (1, 1, 1)),
        (False, (0.2, -0.1, 0.7), (1.0, -2.0, 0.5), (2.0, 2.0, 2.0)),
        (True, (0.3, 0.2, -0.4), (0.5, 0.5, 0.0), (0.8, 0.8, 0.8)),
        ("turned", (0.1, 0.0, 0.3), (0.0, 1.0, 0.0), (1, 1, 1))]


@pytest.mark.parametrize("short_bones, rotation, location, scale", RIGS)
def test_one_frame_target_and_channels_match_the_general_paths(empty_scene, short_bones,
                                                                rotation, location, scale):
    tables = {False: None, True: _short_bones_table(), "turned": _turned_bones_table()}
    obj = _posed(tables[short_bones], rotation, location, scale)
    session = RagdollSession(obj, bpy.context.scene, fps=24.0)
    frames = session.live_frames()
    if short_bones is not True:  # (the short-bones rig's root also points off its chain)
        assert (session.bridge.body_offsets is not None) == (short_bones == "turned")
    if short_bones is True:
        simulated = set(session.layout.bones)
        assert session.bridge.copying_levels(session.layout.bones), "bones copy the target"
        assert any(parent >= 0 and parent not in simulated
                   for parent in session.bridge.parents), "some parents are not simulated"
    depsgraph = bpy.context.evaluated_depsgraph_get()
    pose, target, _ = session.read_target(obj, depsgraph)
    matrix = np.array(obj.evaluated_get(depsgraph).matrix_world)
    expected = target_from_world(session.ragdoll, session.bridge.world_frames(matrix, pose))
    for field in ("joint_quat", "root_pos", "root_quat", "com_pos"):
        assert np.abs(getattr(target, field) - getattr(expected, field)).max() < TOLERANCE

    simulation = session.simulation
    simulation.reset(1, target)
    for _ in range(3):
        simulation.step_frame(target, target)
    rig = ensure_physics_rig(obj)
    data, bodies = simulation.data, simulation.ragdoll.body_ids
    ours = frames.channels(pose, data.xmat[bodies].reshape(-1, 3, 3), data.xpos[bodies],
                           rig.matrix_world)
    basis = session.bridge.compose_basis(pose[None], session.layout.bones,
                                         simulation.body_world()[None], np.array(rig.matrix_world))
    general = [values[0][session.bridge.blender_order] for values in basis_channels(basis)]
    for mine, theirs in zip(ours, general):
        assert np.abs(mine - theirs).max() < TOLERANCE


def test_live_rebuilds_when_the_rest_pose_or_scale_changes(empty_scene):
    obj = live_humanoid(empty_scene)
    session = live.live_session(obj.name)
    empty_scene.frame_set(2)
    assert live.live_session(obj.name) is session, "nothing changed: the session is kept"
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    obj.data.edit_bones["forearm.L"].tail.z -= 0.05
    bpy.ops.object.mode_set(mode="OBJECT")
    empty_scene.frame_set(3)
    rebuilt = live.live_session(obj.name)
    assert rebuilt is not session, "a rest pose change rebuilds the model"
    obj.scale = (1.5, 1.5, 1.5)
    empty_scene.frame_set(4)
    assert live.live_session(obj.name) is not rebuilt, "an object scale change rebuilds it too"


def test_quaternion_helpers():
    rng = np.random.default_rng(5)
    quats = rng.normal(size=(200, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    half_turns = [(0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1), (0, 0.6, -0.8, 0),
                  (0, 2 ** -0.5, -(2 ** -0.5), 0), (1, 0, 0, 0)]
    quats = np.concatenate([quats, np.array(half_turns, dtype=float)])
    back = transforms.quat_from_matrix(transforms.matrix_from_quat(quats))
    assert np.all(back[:, 0] >= 0.0)
    assert np.abs(np.abs(np.sum(back * quats, -1)) - 1.0).max() < 1e-12
    assert np.allclose(transforms.quat_from_matrix(np.eye(3)), (1, 0, 0, 0))
    assert transforms.quat_from_matrix(np.tile(np.eye(3), (2, 3, 1, 1))).shape == (2, 3, 4)

    a, b = quats[:100], quats[100:200]
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    hamilton = np.stack([aw * bw - ax * bx - ay * by - az * bz,
                         aw * bx + ax * bw + ay * bz - az * by,
                         aw * by - ax * bz + ay * bw + az * bx,
                         aw * bz + ax * by - ay * bx + az * bw], -1)
    assert np.array_equal(transforms.quat_multiply(a, b), hamilton)
    assert transforms.quat_multiply(a[:5, None], b[None, :7]).shape == (5, 7, 4)

    u, v = rng.normal(size=(2, 30, 3))
    assert np.array_equal(transforms.cross(u, v), np.cross(u, v))
    assert np.array_equal(transforms.cross(u[0], v[0]), np.cross(u[0], v[0]))
