"""The physics rig: a copy of the animated armature that shows the simulated pose.

The source armature keeps its animation and is never written; the physics rig has no
animation of its own until a bake assigns one (the "dual rig" of the thesis).
"""

import bpy
import numpy as np

RIG_SUFFIX = "_ragdoll"
SOURCE_KEY = "active_ragdoll_source"


def rig_name(source):
    """Name of the physics rig of ``source``."""
    return f"{source.name}{RIG_SUFFIX}"


def find_physics_rig(source):
    """The existing physics rig of ``source``, or None."""
    rig = bpy.data.objects.get(rig_name(source))
    if rig is not None and rig.get(SOURCE_KEY) == source.name and rig.type == "ARMATURE":
        return rig
    return None


def ragdoll_sources(scene):
    """The scene's armatures that can become ragdolls (not the physics rigs), by name."""
    return sorted((obj for obj in scene.objects
                   if obj.type == "ARMATURE" and not obj.get(SOURCE_KEY)), key=lambda o: o.name)


def source_of(obj):
    """The animated armature a physics rig mirrors, or ``obj`` itself if it is not a rig."""
    if obj is not None and obj.get(SOURCE_KEY):
        return bpy.data.objects.get(obj[SOURCE_KEY])
    return obj


def _matches(rig, source):
    return rig.data.bones.keys() == source.data.bones.keys()


def ensure_physics_rig(source):
    """Return the physics rig of ``source``, creating or refreshing it when needed.

    A rig whose bones no longer match the source (bones were added, renamed or removed) is
    replaced. The rig sits where the source is, uses quaternion rotation on every bone, and
    has no constraints, drivers or animation that would override the simulated pose.
    """
    rig = find_physics_rig(source)
    if rig is not None and _matches(rig, source):
        if rig.matrix_world != source.matrix_world:
            rig.matrix_world = source.matrix_world
        return rig
    if rig is not None:
        old_data = rig.data
        bpy.data.objects.remove(rig)
        if old_data.users == 0:
            bpy.data.armatures.remove(old_data)

    rig = source.copy()
    rig.data = source.data.copy()
    rig.name = rig_name(source)
    rig.data.name = rig.name
    rig[SOURCE_KEY] = source.name
    rig.animation_data_clear()
    rig.data.animation_data_clear()
    for constraint in list(rig.constraints):
        rig.constraints.remove(constraint)
    for pose_bone in rig.pose.bones:
        for constraint in list(pose_bone.constraints):
            pose_bone.constraints.remove(constraint)
        pose_bone.rotation_mode = "QUATERNION"
    rig.parent = None
    rig.matrix_world = source.matrix_world
    rig.show_in_front = True
    rig.data.display_type = "STICK"
    collections = source.users_collection or (bpy.context.scene.collection,)
    for collection in collections:
        collection.objects.link(rig)
    return rig


def write_pose(rig, location, quaternion, scale):
    """Set the rig's bone channels from arrays (n, 3), (n, 4), (n, 3) in ``rig.pose.bones``
    order.

    The values go in as Blender's float32 (foreach_set's fast path; the same rounding as
    Blender's own conversion of Python floats)."""
    pose_bones = rig.pose.bones
    for attribute, values in (("location", location), ("rotation_quaternion", quaternion),
                              ("scale", scale)):
        pose_bones.foreach_set(attribute, np.ascontiguousarray(values, dtype=np.float32).ravel())
    rig.update_tag(refresh={"DATA"})
