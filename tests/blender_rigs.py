"""Armatures built in Blender for tests: the humanoid of humanoid_data and simple chains."""

import math

import bpy
import numpy as np

from active_ragdoll.addon.compat import new_fcurve
from humanoid_data import HUMANOID_BONES


def make_armature(name="Humanoid", bones=None, location=(0, 0, 0), scale=(1, 1, 1)):
    """An armature object from a {name: (parent, head, tail)} table, linked to the scene."""
    bones = HUMANOID_BONES if bones is None else bones
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.scale = scale
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    for bone_name, (parent, head, tail) in bones.items():
        edit_bone = data.edit_bones.new(bone_name)
        edit_bone.head, edit_bone.tail = head, tail
        if parent:
            edit_bone.parent = data.edit_bones[parent]
            edit_bone.use_connect = np.allclose(data.edit_bones[parent].tail, head)
    bpy.ops.object.mode_set(mode="OBJECT")
    for pose_bone in obj.pose.bones:
        pose_bone.rotation_mode = "QUATERNION"
    return obj


def key_action(obj, keys, name="Test"):
    """Key rotations on a new layered action and make it the active action.

    Args:
        keys: {bone: [(frame, (w, x, y, z)), ...]}.
    """
    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    channelbag = action.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(
        slot, ensure=True)
    for bone, frames in keys.items():
        for axis in range(4):
            curve = new_fcurve(channelbag, f'pose.bones["{bone}"].rotation_quaternion', axis, bone)
            curve.keyframe_points.add(len(frames))
            curve.keyframe_points.foreach_set(
                "co", [v for frame, quat in frames for v in (frame, quat[axis])])
            curve.update()
    animation = obj.animation_data_create()
    animation.action = action
    animation.action_slot = slot
    return action


def axis_angle(axis, degrees):
    """(w, x, y, z) of a rotation about ``axis`` by ``degrees``."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    half = math.radians(degrees) / 2
    return (math.cos(half), *(axis * math.sin(half)))


def live_humanoid(scene):
    """The test humanoid raising its left arm forward over frames 1-24, in live preview at
    frame 1 (the rig's upper arm flexes about its -X)."""
    obj = make_armature()
    key_action(obj, {"upper_arm.L": [(1, (1, 0, 0, 0)), (24, axis_angle((1, 0, 0), -80))]})
    scene.frame_start, scene.frame_end = 1, 48
    scene.frame_set(1)
    assert bpy.ops.ragdoll.live(armature=obj.name) == {"FINISHED"}
    return obj


def action_keys(action):
    """{(data path, index): key coordinates (2k,) as frame, value pairs} of a layered action."""
    keys = {}
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                for curve in bag.fcurves:
                    co = np.empty(len(curve.keyframe_points) * 2)
                    curve.keyframe_points.foreach_get("co", co)
                    keys[(curve.data_path, curve.array_index)] = co
    return keys


def scene_sharing_objects(scene, name="Other"):
    """A new scene (not the context's) with ``scene``'s frame rate and every one of its
    objects linked into it."""
    other = bpy.data.scenes.new(name)
    other.render.fps, other.render.fps_base = scene.render.fps, scene.render.fps_base
    for obj in scene.objects:
        other.collection.objects.link(obj)
    return other
