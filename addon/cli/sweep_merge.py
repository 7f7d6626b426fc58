"""One .blend of every variant of a sweep: each variant's baked actions as NLA strips."""

import bpy

from ..action_writer import BAKED_ROLE
from ..bake import ACTION_SUFFIX
from ..physics_rig import ROLE_KEY

# Custom property on a sweep's variant actions: the variant's label.
VARIANT_KEY = "active_ragdoll_variant"


def merge_variants(variant_files, labels):
    """Put every variant's baked actions on their objects as NLA tracks, in the open file.

    The open file must be the first variant's bake; an object another variant keyed (a load
    copy) is brought in from that variant's file. Each action is renamed ``<action> <label>``
    and gets a track of that name: the first variant's tracks play, the others are muted.
    Returns {action name: {variant index: renamed action}}.
    """
    _forget_earlier_variants()
    per_owner = {}
    renamed = {}
    for index, path in enumerate(variant_files):
        for name, action in _baked_actions(path if index else None):
            owner = _owner(action, path)
            per_owner.setdefault(owner.name, []).append((index, action))
            action.name = f"{name} {labels[index]}"
            action[VARIANT_KEY] = labels[index]
            renamed.setdefault(name, {})[index] = action.name
    for owner_name, actions in per_owner.items():
        animation = bpy.data.objects[owner_name].animation_data_create()
        animation.action = None
        for index, action in actions:
            track = animation.nla_tracks.new()
            track.name = labels[index]
            strip = track.strips.new(action.name, int(action.frame_range[0]), action)
            strip.action_slot = action.slots[0]
            track.mute = index != 0
    return renamed


def _baked_actions(path):
    """[(name, action)] of the baked actions (tagged by the action writer, whatever their
    name) of the open file (``path`` None) or loaded from the variant file ``path``: another
    action with a baked action's name is left out."""
    if path is None:
        return [(action.name, action) for action in bpy.data.actions if _is_baked(action)]
    with bpy.data.libraries.load(path, link=False) as (found, loaded):
        names = [name for name in found.actions if ACTION_SUFFIX in name]  # ``.001`` too
        loaded.actions = list(names)
    baked = [(name, action) for name, action in zip(names, loaded.actions) if _is_baked(action)]
    for action in loaded.actions:
        if not _is_baked(action):
            bpy.data.actions.remove(action)
    return baked


def _is_baked(action):
    """Whether ``action`` is a bake's own keys, not a variant of an earlier sweep (which is
    tagged baked too, and sits in the variant files when the scene already had a sweep)."""
    return action.get(ROLE_KEY) == BAKED_ROLE and VARIANT_KEY not in action


def _forget_earlier_variants():
    """Remove an earlier sweep's variants from the open file: their tracks and actions are
    replaced by this sweep's (and their names would otherwise be taken)."""
    for obj in bpy.data.objects:
        for track in list(obj.animation_data.nla_tracks if obj.animation_data else ()):
            if any(strip.action is not None and VARIANT_KEY in strip.action
                   for strip in track.strips):
                obj.animation_data.nla_tracks.remove(track)
    for action in [action for action in bpy.data.actions if VARIANT_KEY in action]:
        bpy.data.actions.remove(action)


def _owner(action, path):
    """The object ``action`` was baked for (its slot's name), brought in from ``path`` (a
    variant file) without its own copy of the action when the open file lacks it."""
    name = action.slots[0].name_display
    owner = bpy.data.objects.get(name)
    if owner is not None:
        return owner
    with bpy.data.libraries.load(path, link=False) as (_, loaded):
        loaded.objects = [name]
    owner = loaded.objects[0]
    duplicate = owner.animation_data.action if owner.animation_data else None
    if duplicate is not None and duplicate is not action:
        owner.animation_data.action = None
        bpy.data.actions.remove(duplicate)
    bpy.context.scene.collection.objects.link(owner)
    return owner
