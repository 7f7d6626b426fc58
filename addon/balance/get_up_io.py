"""The artist's own get-up actions (Balance panel: Get Up From Back, Get Up From Front), checked
against the armature and sampled into physics.balance.get_up.GetUpClip.

An action is sampled on a temporary copy of the armature (sharing its armature data, so its
bones, bone constraints and drivers evaluate as on the armature) in a temporary scene: the
armature, its animation data, the action and the artist's scene (its current frame included)
are only read, and both temporaries are removed whatever happens. The copy's bone channels
start from the rest pose, so a channel the action does not key is at rest; the object stays
where the armature is, unless the action keys the object's transform too.
"""

import re

import bpy
import numpy as np

from ...physics import RagdollError
from ...physics.balance.get_up import GetUpClip
from ..source_checks import require_finite

# (property on the balance settings, GetUpSettings field, label) of each get-up action.
GET_UP_ACTIONS = (("get_up_back_action", "back_clip", "Get Up From Back"),
                  ("get_up_front_action", "front_clip", "Get Up From Front"))
GET_UP_ACTION_LABELS = {prop: label for prop, _, label in GET_UP_ACTIONS}
SHOWN_MISSING_BONES = 5
_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]')


def action_slot(action, source):
    """The slot of layered ``action`` that animates armature ``source``: the one it already
    uses, else the one named like it, else the first object slot with F-curves (None if none:
    a slot of another ID type, or one not yet given a type, is never picked, as assigning it
    would change the action)."""
    slots = [slot for slot in action.slots if slot.target_id_type == "OBJECT"]
    animation = source.animation_data
    if animation is not None and animation.action == action and animation.action_slot in slots:
        return animation.action_slot
    named = [slot for slot in slots if slot.name_display == source.name]
    keyed = [slot for slot in slots if _fcurves(action, slot)]
    return (named or keyed or [None])[0]


def _fcurves(action, slot):
    """The F-curves of ``action`` for ``slot``, over all its layers and strips."""
    curves = []
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                curves.extend(bag.fcurves)
    return curves


def animated_bones(action, slot):
    """Sorted names of the pose bones the F-curves of ``action``'s ``slot`` animate."""
    names = set()
    for curve in _fcurves(action, slot):
        match = _BONE_PATH.match(curve.data_path)
        if match:
            names.add(bpy.utils.unescape_identifier(match.group(1)))
    return sorted(names)


def check_get_up_action(action, source, label):
    """The slot to sample ``action`` through on armature ``source``.

    Raises:
        RagdollError: the action animates no bone of the armature, or bones it does not have
            (made for another rig); the message names them and the setting ``label``.
    """
    where = f"{label} action '{action.name}' of armature '{source.name}'"
    slot = action_slot(action, source)
    bones = animated_bones(action, slot) if slot is not None else []
    missing = [name for name in bones if name not in source.data.bones]
    if missing:
        shown = ", ".join(missing[:SHOWN_MISSING_BONES])
        more = (f" and {len(missing) - SHOWN_MISSING_BONES} more" if len(missing) >
                SHOWN_MISSING_BONES else "")
        raise RagdollError(
            f"The {where} animates {len(missing)} bone{'s' if len(missing) > 1 else ''} the "
            f"armature does not have ({shown}{more}): it was made for another rig; assign an "
            f"action keyed on this armature's bones, or clear {label}")
    if not bones:
        raise RagdollError(
            f"The {where} animates none of the armature's bones: assign an action keyed on "
            f"this armature's bones, or clear {label}")
    return slot


def sample_get_up_action(action, source, bridge, fps):
    """The GetUpClip of ``action`` on armature ``source``: every frame of the action's frame
    range (integer steps from its start), read as the bake reads the animation.

    Args:
        action: a layered action checked by check_get_up_action.
        source: the armature object.
        bridge: its addon.armature_io.ArmatureBridge (body offsets set).
        fps: the scene's frames per second.

    Returns:
        GetUpClip named after the action, bone_world (F, n, 4, 4) in the bridge's bone order.
    """
    slot = action_slot(action, source)
    start, end = (float(value) for value in action.frame_range)
    frames = start + np.arange(int(np.floor(end - start + 1e-6)) + 1)
    scene = bpy.data.scenes.new(f"{source.name} get-up sampling")
    copy = None
    try:
        scene.render.fps = max(int(round(fps)), 1)
        scene.render.fps_base = scene.render.fps / fps
        copy = source.copy()
        scene.collection.objects.link(copy)
        _clear_copy(copy, source.matrix_world)
        animation = copy.animation_data_create()
        animation.action = action
        animation.action_slot = slot
        poses = np.empty((len(frames), len(bridge.names), 4, 4))
        objects = np.empty((len(frames), 4, 4))
        view_layer = scene.view_layers[0]
        view_layer.update()
        depsgraph = view_layer.depsgraph
        for index, frame in enumerate(frames):
            whole = int(np.floor(frame))
            scene.frame_current = whole
            scene.frame_subframe = float(frame - whole)
            depsgraph.update()
            evaluated = copy.evaluated_get(depsgraph)
            poses[index] = bridge.pose_matrices(evaluated)
            objects[index] = np.array(evaluated.matrix_world)
    finally:
        if copy is not None:
            bpy.data.objects.remove(copy)
        bpy.data.scenes.remove(scene)
    world = bridge.world_frames(objects[:, None], poses)
    require_finite(source.name, bridge.names, frames, world)
    return GetUpClip(action.name, world)


def _clear_copy(copy, matrix):
    """The sampling copy with nothing of the armature's own motion: no NLA, no action, no
    parent or object constraints (it stands where the armature is), bones at rest."""
    animation = copy.animation_data
    if animation is not None:
        for track in list(animation.nla_tracks):
            animation.nla_tracks.remove(track)
        animation.action = None
    copy.parent = None
    copy.constraints.clear()
    copy.matrix_basis = matrix
    for pose_bone in copy.pose.bones:
        pose_bone.location = (0.0, 0.0, 0.0)
        pose_bone.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pose_bone.rotation_euler = (0.0, 0.0, 0.0)
        pose_bone.rotation_axis_angle = (0.0, 0.0, 1.0, 0.0)
        pose_bone.scale = (1.0, 1.0, 1.0)


def get_up_clips(source, bridge, fps):
    """{"back_clip": GetUpClip or None, "front_clip": ...} of the armature's get-up actions
    (checked, then sampled; None where none is assigned)."""
    balance = source.active_ragdoll.balance
    clips = {}
    for prop, field, label in GET_UP_ACTIONS:
        action = getattr(balance, prop)
        if action is None:
            clips[field] = None
            continue
        check_get_up_action(action, source, label)
        clips[field] = sample_get_up_action(action, source, bridge, fps)
    return clips


def get_up_signature(source):
    """The names of the armature's get-up actions (a live session rebuilds when they change)."""
    balance = source.active_ragdoll.balance
    return tuple(getattr(balance, prop).name if getattr(balance, prop) else None
                 for prop, _, _ in GET_UP_ACTIONS)
