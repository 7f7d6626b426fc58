"""The same motion on rigs whose rest pose differs (issue 17): bones turned at random about
their heads, the whole rest lying on its back, or every bone resting along its parent's X
axis, keyed so every bone's segment moves in the world as on the original rig."""

import bpy
import mathutils
import numpy as np

from active_ragdoll.addon.armature_io import ArmatureBridge
from active_ragdoll.addon.compat import new_fcurve


def rotation(axis, degrees):
    """(4, 4) rotation about ``axis`` by ``degrees``."""
    out = np.eye(4)
    out[:3, :3] = np.array(mathutils.Matrix.Rotation(np.radians(degrees), 3, axis))
    return out


def sampled_poses(obj, scene, frames):
    """(F, n, 4, 4) pose matrices (armature space, parent-first bone order) at ``frames``."""
    bridge = ArmatureBridge(obj)
    poses = []
    for frame in frames:
        scene.frame_set(int(frame))
        poses.append(bridge.pose_matrices(obj.evaluated_get(
            bpy.context.evaluated_depsgraph_get())))
    return bridge, np.array(poses)


def lying_rest(bridge, yaw_deg):
    """Rest frames (n, 4, 4) of the whole rest pose turned about Z by ``yaw_deg`` and laid on
    its back (turned 90 degrees about X), 10 cm above the ground."""
    turn = rotation("X", 90.0) @ rotation("Z", yaw_deg)
    turn[2, 3] = 0.1 - (turn @ bridge.rest_armature)[:, 2, 3].min()
    return turn @ bridge.rest_armature


def along_parent_x_rest(bridge, rolls_deg):
    """Rest frames (n, 4, 4) with every child bone's head on its parent's X axis, at the
    original distance from the parent's head, pointing along that X axis, rolled about its
    own Y by ``rolls_deg`` (n,): the tangle of a BVH file whose offsets all lie along X."""
    rest = bridge.rest_armature
    out = rest.copy()
    to_x = rotation("Z", -90.0)
    for bone, parent in enumerate(bridge.parents):
        if parent < 0:
            continue
        offset = np.linalg.norm(rest[bone, :3, 3] - rest[parent, :3, 3])
        local = to_x @ rotation("Y", rolls_deg[bone])
        local[:3, 3] = (offset, 0.0, 0.0)
        out[bone] = out[parent] @ local
    return out


def random_rotation(rng):
    """(3, 3) uniformly random rotation."""
    quat = rng.normal(size=4)
    return np.array(mathutils.Quaternion(quat / np.linalg.norm(quat)).to_matrix())


def rotated_rest(bridge, rng):
    """(rest (n, 4, 4), turns (n, 4, 4)): each bone's rest frame turned about its head by a
    random rotation, a bone without children only about its own Y axis (random roll: its
    tail is all that says where its segment lies). Poses ``P @ turns`` move every bone's
    segment as before."""
    has_children = np.zeros(len(bridge.names), dtype=bool)
    has_children[bridge.parents[bridge.parents >= 0]] = True
    turns = np.tile(np.eye(4), (len(bridge.names), 1, 1))
    for bone in range(len(bridge.names)):
        turns[bone, :3, :3] = (random_rotation(rng) if has_children[bone]
                               else rotation("Y", rng.uniform(-180.0, 180.0))[:3, :3])
    return bridge.rest_armature @ turns, turns


def rig_with_rest(source, bridge, rest, poses, frames, name):
    """A new armature with ``source``'s bones resting at ``rest`` (n, 4, 4, armature space),
    keyed so that its pose matrices are ``poses`` (F, n, 4, 4) at ``frames``."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    obj.matrix_world = source.matrix_world
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    for bone, bone_name in enumerate(bridge.names):
        edit = data.edit_bones.new(bone_name)
        edit.head, edit.tail = (0.0, 0.0, 0.0), (0.0, bridge.lengths[bone], 0.0)
        edit.matrix = mathutils.Matrix(rest[bone].tolist())
        if bridge.parents[bone] >= 0:
            edit.parent = data.edit_bones[bridge.names[bridge.parents[bone]]]
    bpy.ops.object.mode_set(mode="OBJECT")
    rest = ArmatureBridge(obj).rest_armature  # as Blender stored it (float32, roll)
    parents = bridge.parents
    relative = rest.copy()
    child = parents >= 0
    relative[child] = np.linalg.inv(rest[parents[child]]) @ rest[child]
    basis = np.linalg.inv(relative)[None] @ poses
    basis[:, child] = (np.linalg.inv(relative[child])[None]
                       @ np.linalg.solve(poses[:, parents[child]], poses[:, child]))
    action = bpy.data.actions.new(f"{name}_motion")
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    bag = action.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    for bone, bone_name in enumerate(bridge.names):
        obj.pose.bones[bone_name].rotation_mode = "QUATERNION"
        matrices = [mathutils.Matrix(m.tolist()) for m in basis[:, bone]]
        channels = {"location": [m.to_translation() for m in matrices],
                    "rotation_quaternion": [m.to_quaternion() for m in matrices],
                    "scale": [m.to_scale() for m in matrices]}
        for signs in range(1, len(matrices)):
            quats = channels["rotation_quaternion"]
            if quats[signs].dot(quats[signs - 1]) < 0:
                quats[signs].negate()
        for channel, values in channels.items():
            for axis in range(len(values[0])):
                curve = new_fcurve(bag, f'pose.bones["{bone_name}"].{channel}', axis, bone_name)
                curve.keyframe_points.add(len(frames))
                curve.keyframe_points.foreach_set(
                    "co", [v for frame, value in zip(frames, values)
                           for v in (frame, value[axis])])
                for point in curve.keyframe_points:
                    point.interpolation = "LINEAR"
                curve.update()
    animation = obj.animation_data_create()
    animation.action = action
    animation.action_slot = slot
    return obj


def world_bone_frames(obj, scene, frames):
    """(F, n, 4, 4) world matrices of ``obj``'s bones (parent-first order) at ``frames``."""
    bridge, poses = sampled_poses(obj, scene, frames)
    return bridge, np.array(obj.matrix_world) @ poses
