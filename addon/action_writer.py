"""Write baked bone channels as a new layered action, all at once or not at all."""

import bpy
import numpy as np

from ..physics import RagdollError
from .bake_steps import PAUSE, run_inline
from .bake_transaction import restore_action, retire, undo
from .compat import new_fcurve
from .physics_rig import ROLE_KEY, SOURCE_KEY

BAKED_ROLE = "baked_action"

CHANNELS = (("location", 3), ("rotation_quaternion", 4), ("scale", 3))


def write_bone_action(rig, bone_names, frames, channels, action_name):
    """Create ``action_name`` on ``rig`` with one key per frame for every bone channel.

    The action is built under a temporary name and only replaces the rig's previous action
    once every key is written, so a failure leaves the file as it was. It is tagged as the
    rig's (physics_rig.tag); another data-block named ``action_name`` is left alone and
    the new action gets Blender's ``.001``.

    Args:
        rig: the armature object that receives the action.
        bone_names: (n,) bone names.
        frames: (F,) frame numbers.
        channels: {"location": (F, n, 3), "rotation_quaternion": (F, n, 4), "scale": (F, n, 3)}.
        action_name: name of the resulting action.

    Returns:
        The new bpy.types.Action, assigned to ``rig``.

    Raises:
        RagdollError: if any value is not finite (nothing is written then).
    """
    return run_inline(write_bone_action_steps(rig, bone_names, frames, channels, action_name))


def write_bone_action_steps(rig, bone_names, frames, channels, action_name):
    """``write_bone_action`` as a step generator (addon/bake_steps.py), a curve per step."""
    return _write_action_steps(rig, frames, channels, action_name, bone_names)


def _write_action_steps(owner, frames, channels, action_name, bone_names):
    """Build the action for ``owner`` (an object a bake made, tagged with its source; a step
    generator); ``bone_names`` None means object channels. The owner's previous action is
    removed when nothing else uses it."""
    curves = {}
    for bone_index, bone in enumerate(bone_names):
        prefix = "" if bone is None else f'pose.bones["{bpy.utils.escape_identifier(bone)}"].'
        curves[bone or "Object"] = [(f"{prefix}{channel}", channels[channel][:, bone_index])
                                    for channel, _ in CHANNELS]
    action, slot = yield from build_action_steps(owner.name, frames, curves,
                                                 f"{action_name}.baking")
    action[SOURCE_KEY] = owner.get(SOURCE_KEY, owner.name)
    action[ROLE_KEY] = BAKED_ROLE
    if owner.animation_data is None:
        owner.animation_data_create()
        undo(owner.animation_data_clear)
    animation = owner.animation_data
    previous = animation.action
    restore_action(animation)
    animation.action = action
    animation.action_slot = slot
    if previous is not None:
        retire(previous)
    named = bpy.data.actions.get(action_name)
    if (named is not None and named.users == 0 and named.get(ROLE_KEY) == BAKED_ROLE
            and named.get(SOURCE_KEY) == action[SOURCE_KEY]):
        retire(named)
    action.name = action_name
    return action


def build_action(slot_name, frames, curves, action_name):
    """A new layered action with one key per frame on every curve, assigned to nothing.

    Args:
        slot_name: name of its one object slot.
        frames: (F,) frame numbers.
        curves: {group name: [(data path, (F, k) values)]}: k curves per path.
        action_name: the new action's name.

    Returns:
        (action, slot).

    Raises:
        RagdollError: if any value is not finite (no action is left then).
    """
    return run_inline(build_action_steps(slot_name, frames, curves, action_name))


def build_action_steps(slot_name, frames, curves, action_name):
    """``build_action`` as a step generator (addon/bake_steps.py), a curve per step; closed
    before its end, it leaves no action."""
    for group in curves.values():
        for path, values in group:
            if not np.isfinite(values).all():
                raise RagdollError(f"The baked {path.rsplit('.', 1)[-1]} has non-finite "
                                   "values: nothing was written")
    frames = np.asarray(frames, dtype=np.float32)
    action = bpy.data.actions.new(action_name)
    try:
        slot = action.slots.new(id_type="OBJECT", name=slot_name)
        strip = action.layers.new("Physics").strips.new(type="KEYFRAME")
        channelbag = strip.channelbag(slot, ensure=True)
        coords = np.empty((len(frames), 2), dtype=np.float32)
        coords[:, 0] = frames
        for group, paths in curves.items():
            for path, values in paths:
                values = np.asarray(values).reshape(len(frames), -1)
                for axis in range(values.shape[1]):
                    curve = new_fcurve(channelbag, path, axis, group)
                    coords[:, 1] = values[:, axis]
                    curve.keyframe_points.add(len(frames))
                    curve.keyframe_points.foreach_set("co", coords.ravel())
                    curve.update()
                    yield PAUSE
    except BaseException:
        bpy.data.actions.remove(action)
        raise
    return action, slot


def write_object_action(obj, frames, matrices, action_name):
    """Key an object's location, quaternion rotation and scale from world matrices (F, 4, 4).

    Same all-or-nothing rules as write_bone_action; ``obj`` must have no parent.
    """
    from ..physics.transforms import make_sign_continuous, quat_from_matrix

    scale = np.linalg.norm(matrices[:, :3, :3], axis=1)
    channels = {
        "location": matrices[:, None, :3, 3],
        "rotation_quaternion": make_sign_continuous(
            quat_from_matrix(matrices[:, :3, :3] / scale[:, None, :]))[:, None],
        "scale": scale[:, None],
    }
    return run_inline(_write_action_steps(obj, frames, channels, action_name, [None]))
