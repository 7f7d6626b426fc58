"""Constraints that would pull the bones a bake keys on the source rig off the physics pose.

Blender applies a bone's constraints after its keyed channels, so an IK chain (or any other
constraint) on a baked bone moves it away from the keyed physics pose: the IK chain stays at
its target. The Ragdoll strip therefore also keys the influence of each such constraint to 0,
so the constraints are off exactly while (and as much as) the Ragdoll track plays; the
constraints themselves are not edited. A property the NLA stops writing keeps its last value,
so a second track just below the Ragdoll one, BASE_TRACK, holds each muted influence as it
was before the bake: muting or deleting the Ragdoll track by any means gives the constraints
back, and deleting both leaves them as they were.
"""

import bpy
import numpy as np

from .action_writer import build_action
from .bake_transaction import RETIRED_SUFFIX, after_commit, restore_attributes, restore_props
from .bake_transaction import retire, undo
from .physics_rig import REPLACED_ROLE, ROLE_KEY, is_tagged, tag

BASE_TRACK = "Ragdoll Constraints"
BASE_ACTION_SUFFIX = "_constraints_as_before"
# The role (physics_rig.tag) of the base track's action.
CONSTRAINTS_ROLE = "constraints_as_before"


def _influence_path(bone, constraint):
    return (f'pose.bones["{bpy.utils.escape_identifier(bone)}"].constraints'
            f'["{bpy.utils.escape_identifier(constraint)}"].influence')


def mute_constraints(source, channels, frame_count, remembered):
    """Add to ``channels`` an influence of 0 for every constraint that is on on a keyed bone
    of ``source``.

    Args:
        channels: {bone name: [(data path, (F, k) values)]} the Ragdoll strip keys; the
            influence channels join their bone's list.
        frame_count: F, the number of baked frames.
        remembered: {data path: [value]} the channels' values from before the first bake
            (a Ragdoll track that played has left its own values in them).

    Returns:
        ({influence path: (bone, the influence before the bake, what to call it)} of the
        muted constraints, warnings naming the driven ones, which a key cannot turn off).
    """
    animation = source.animation_data
    driven = {driver.data_path for driver in (animation.drivers if animation else ())}
    muted, kept = {}, []
    for bone in channels:
        for constraint in source.pose.bones[bone].constraints:
            path = _influence_path(bone, constraint.name)
            influence = remembered.get(path, [constraint.influence])[0]
            if constraint.mute or influence <= 0:
                continue
            if path in driven:
                kept.append(f"{bone} '{constraint.name}'")
                continue
            channels[bone].append((path, np.zeros((frame_count, 1))))
            muted[path] = (bone, influence,
                           f"{bone} '{constraint.name}' ({constraint.type.lower()}, "
                           f"influence {influence:.3g})")
    warnings = [] if not kept else [
        f"Constraints with a driven influence on baked bones of '{source.name}' stay on and "
        f"pull them off the physics: {', '.join(kept)} (drivers override the NLA)"]
    return muted, warnings


def hold_constraints(source, frame, muted, animated):
    """Give the constraints ``muted`` their influence from before the bake in the track
    BASE_TRACK, just below the Ragdoll track (the top one, just written): wherever the
    Ragdoll track does not play (muted, deleted, its influence keyed down) they are as
    before. An earlier bake's track is replaced; its constraints stay held. Found by the
    tag on its action (physics_rig.tag), never by name; undone if the bake fails.

    Args:
        frame: the first baked frame (the one key of each held channel).
        muted: {influence path: (bone, influence, name)} (mute_constraints).
        animated: data paths the armature's own animation writes (left to it).

    Returns:
        the warnings that name the muted constraints and say how they come back.
    """
    held = _take_held(source)
    held.update((path, (bone, value)) for path, (bone, value, _) in muted.items())
    held = {path: value for path, value in held.items()
            if path not in animated and _resolves(source, path)}
    tracks = source.animation_data.nla_tracks
    below = len(tracks) >= 2
    if held and below:
        curves = {}
        for path, (bone, influence) in sorted(held.items()):
            curves.setdefault(bone, []).append((path, np.array([[influence]])))
        action, slot = build_action(source.name, [frame], curves,
                                    f"{source.name}{BASE_ACTION_SUFFIX}")
        tag(action, source, CONSTRAINTS_ROLE)
        track = tracks.new(prev=tracks[len(tracks) - 2])
        undo(lambda: tracks.remove(track))
        track.name = BASE_TRACK
        strip = track.strips.new(BASE_TRACK, int(frame), action)
        strip.action_slot = slot
        strip.blend_type = "REPLACE"
        strip.extrapolation = "HOLD"
    if not muted:
        return []
    named = [name for _, _, name in muted.values()]
    return [f"Constraints on baked bones of '{source.name}' would pull them off the physics; "
            f"the Ragdoll strip keys their influence to 0 while it plays: "
            f"{', '.join(named[:8])}{', ...' if len(named) > 8 else ''}. " + (
                f"The track '{BASE_TRACK}' below it holds their influence as before (muting "
                "or deleting the Ragdoll track gives them back); delete it too to edit them"
                if below else "Muting or deleting the track by hand leaves that influence at "
                "0 (the add-on's own muting puts it back): set it back as listed")]


def _take_held(source):
    """{influence path: (bone, influence)} the tracks of earlier bakes' held constraints
    hold; each is muted now and removed, with its actions, once the bake succeeds."""
    animation = source.animation_data
    held = {}
    for track in list(animation.nla_tracks):
        actions = [strip.action for strip in track.strips]
        if not actions or not all(action is not None
                                  and is_tagged(action, source, CONSTRAINTS_ROLE)
                                  for action in actions):
            continue
        for strip in track.strips:
            bag = strip.action.layers[0].strips[0].channelbag(strip.action_slot)
            for curve in (bag.fcurves if bag is not None else ()):
                held[curve.data_path] = (curve.group.name, curve.keyframe_points[0].co[1])
        restore_attributes(track, "name", "mute")
        track.name, track.mute = f"{BASE_TRACK}{RETIRED_SUFFIX}", True
        after_commit(lambda track=track: animation.nla_tracks.remove(track))
        for action in actions:
            restore_props(action)
            action[ROLE_KEY] = REPLACED_ROLE
            retire(action)
    return held


def _resolves(source, path):
    try:
        source.path_resolve(path)
    except ValueError:
        return False
    return True
