"""The physics rig: a copy of the animated armature that shows the simulated pose.

The source armature keeps its animation and is never written; the physics rig has no
animation of its own until a bake assigns one (the "dual rig" of the thesis).
"""

import bpy
import numpy as np

from .bake_transaction import restore_attributes, restore_props, retire

RIG_SUFFIX = "_ragdoll"
SOURCE_KEY = "active_ragdoll_source"
ROLE_KEY = "active_ragdoll_role"
RIG_ROLE = "physics_rig"
REPLACED_ROLE = "replaced"


def rig_name(source):
    """Name of the physics rig of ``source`` (Blender adds ``.001`` when it is taken)."""
    return f"{source.name}{RIG_SUFFIX}"


def tag(block, source, role):
    """Mark the data-block ``block`` as made by a bake of ``source`` for ``role``: later bakes
    find it by this tag, never by its name alone."""
    block[SOURCE_KEY] = source.name
    block[ROLE_KEY] = role


def is_tagged(block, source, role, legacy_name=None):
    """Whether ``block`` was made for ``source`` in ``role``; a block of an older version
    (the source tag but no role) counts when it is named ``legacy_name``."""
    if block.get(SOURCE_KEY) != source.name:
        return False
    if ROLE_KEY in block:
        return block[ROLE_KEY] == role
    return legacy_name is not None and block.name == legacy_name


def find_tagged(blocks, source, role, legacy_name=None, name=None, where=None):
    """The first of ``blocks`` (a bpy.data collection) tagged for ``source`` and ``role``
    and, if given, for which ``where(block)`` holds (the one named ``name`` first: a fast
    path), or None."""
    def fits(block):
        return (block is not None and is_tagged(block, source, role, legacy_name)
                and (where is None or where(block)))

    named = blocks.get(name) if name else None
    return named if fits(named) else next(filter(fits, blocks), None)


def find_physics_rig(source):
    """The existing physics rig of ``source`` (found by its tag), or None."""
    name = rig_name(source)
    rig = find_tagged(bpy.data.objects, source, RIG_ROLE, legacy_name=name, name=name)
    return rig if rig is not None and rig.type == "ARMATURE" else None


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
        _restore_on_failure(rig)
        if ROLE_KEY not in rig:
            tag(rig, source, RIG_ROLE)
        if rig.matrix_world != source.matrix_world:
            rig.matrix_world = source.matrix_world
        return rig
    if rig is not None:
        restore_props(rig)
        rig[ROLE_KEY] = REPLACED_ROLE
        old_data = rig.data
        retire(rig)
        retire(old_data)

    rig = source.copy()
    rig.data = source.data.copy()
    rig.name = rig_name(source)
    rig.data.name = rig.name
    tag(rig, source, RIG_ROLE)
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


def _restore_on_failure(rig):
    """Within a bake's transaction, undo what a bake writes on an existing rig (custom
    properties, bone colours and properties, world matrix) if the bake fails; the action
    writer undoes its own."""
    restore_props(rig)
    restore_attributes(rig, "matrix_world")
    for pose_bone in rig.pose.bones:
        restore_props(pose_bone)
        restore_attributes(pose_bone.color, "palette")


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
