"""Bake onto the source rig: the simulated pose as an NLA track on top of the armature's animation.

The physics rig's world pose is turned into the source's own bone channels (each bone's
rotation mode, the armature's own per-frame object matrix), keyed on a new action, and shown
by a "Ragdoll" track (one Replace strip, influence 1) above the animation. An active action
is pushed down to a track of its own first (the action itself is not changed), because
Blender evaluates the active action above every track. Muting the Ragdoll track shows the
animation again.
"""

import contextlib
import json

import bpy
import mathutils
import numpy as np

from ..physics.transforms import make_sign_continuous, quat_from_matrix
from .action_writer import build_action_steps
from .bake_steps import Offload, run_inline
from .bake_transaction import (RETIRED_SUFFIX, after_commit, restore_action, restore_attributes,
                               restore_props, retire, undo)
from .control_rig import (WARN_POSITION_M, WARN_ROTATION_RAD, locked_components, measure_steps,
                          plan_controls, solve_controls_steps, uses_controls)
from .physics_rig import REPLACED_ROLE, ROLE_KEY, SOURCE_KEY, is_tagged, tag
from .source_checks import evaluable
from .source_constraints import CONSTRAINTS_ROLE, hold_constraints, mute_constraints

TRACK = "Ragdoll"
SOURCE_ACTION_SUFFIX = "_physics_source"
SCALE_NOISE = 1e-5
STATIC_KEY = "active_ragdoll_static_channels"
SOURCE_ROLE = "source_action"
KEPT_ROLE = "kept_source_action"
STRIP_TIMING = ("scale", "repeat", "action_frame_start", "action_frame_end", "frame_start",
                "frame_end")


def source_writable(source):
    """None when keys can be written on ``source``, else why not (linked library data)."""
    for what, block in (("object", source), ("armature data", source.data)):
        if block.library is not None:
            return (f"The armature's {what} is linked from library '{block.library.filepath}' "
                    "and cannot be written: the bake went to the physics rig")
    return None


def source_warnings(source, bone_names, skip_locked=False):
    """Warnings about bones whose keys on the source will not show, override a lock or (with
    ``skip_locked``) leave a locked channel out."""
    warnings = []
    driven = set()
    keyed = set(bone_names)
    animation = source.animation_data
    for driver in (animation.drivers if animation else ()):
        path = driver.data_path
        if (path.startswith('pose.bones["') and ".rotation" in path
                and path.split('"')[1] in keyed):
            driven.add(path.split('"')[1])
    if driven:
        warnings.append(f"Bones with rotation drivers ({', '.join(sorted(driven))}) do not "
                        "show the physics on the source rig: drivers override the NLA")
    locked = [name for name in bone_names if _locked(source.pose.bones[name])]
    if locked:
        names = f"{', '.join(locked[:6])}{', ...' if len(locked) > 6 else ''}"
        warnings.append(f"Locked channels were not keyed on {names} (Skip Locked Channels): "
                        "the pose there is the animation's, not the physics'" if skip_locked
                        else f"Locked channels were keyed anyway on {names}: the physics "
                        "needs them (turn on Skip Locked Channels to leave them out)")
    return warnings


def _locked(pose_bone):
    return (any(pose_bone.lock_location) or any(pose_bone.lock_rotation)
            or pose_bone.lock_rotation_w or any(pose_bone.lock_scale))


@contextlib.contextmanager
def ragdoll_tracks_muted(sources):
    """Within this block every source's Ragdoll track is muted and the channels only it keys
    hold their values from before the first bake (the animation is read as it was); then
    both are put back as they were."""
    muted, channels = [], []
    for source in sources:
        track = ragdoll_track(source)
        if track is not None and not track.mute:
            track.mute = True
            muted.append(track)
        for path, values in json.loads(source.get(STATIC_KEY, "{}")).items():
            channels.append((source, path, read_channel(source, path)))
            _set_channel(source, path, values)
    try:
        yield
    finally:
        for track in muted:
            track.mute = False
        for source, path, values in channels:
            _set_channel(source, path, values)


@contextlib.contextmanager
def tweak_mode_left(sources):
    """Within this block no armature of ``sources`` is in NLA tweak mode (the bake reads
    and writes the whole NLA); afterwards each is put back in tweak mode on the strip it
    was editing. Leaving tweak mode syncs the length of strips with Sync Length: they get
    their frames back. Yields {armature name: warning} for the armatures that were in it."""
    tweaked, warnings = [], {}
    for source in sources:
        animation = source.animation_data
        if animation is not None and animation.use_tweak_mode:
            track = animation.nla_tracks.active
            timing = [(strip, [getattr(strip, name) for name in STRIP_TIMING])
                      for each in animation.nla_tracks for strip in each.strips
                      if strip.use_sync_length]
            tweaked.append((animation, track))
            animation.use_tweak_mode = False
            for strip, values in timing:
                for name, value in zip(STRIP_TIMING, values):
                    setattr(strip, name, value)
            editing = f" (editing the track '{track.name}')" if track is not None else ""
            warnings[source.name] = (
                f"'{source.name}' is in NLA tweak mode{editing}: it was baked as it plays "
                "outside tweak mode and stays in tweak mode, where the tracks above the one "
                "edited, the Ragdoll track too, do not play; leave tweak mode (Tab in the "
                "NLA editor) to see the physics")
    try:
        yield warnings
    finally:
        for animation, track in tweaked:
            if track is not None:
                animation.nla_tracks.active = track
            animation.use_tweak_mode = True


def show_animation(source):
    """Mute the source's Ragdoll track for good and give the channels only it keys their
    values from before the first bake: the armature plays its animation again."""
    track = ragdoll_track(source)
    if track is not None:
        track.mute = True
    for path, values in json.loads(source.get(STATIC_KEY, "{}")).items():
        _set_channel(source, path, values)


def read_channel(source, path):
    """Values (a list) of the channel at ``path``: a property or a custom property."""
    value = source.path_resolve(path)
    return list(value) if hasattr(value, "__len__") else [value]


def _set_channel(source, path, values):
    if path.endswith('"]'):
        owner, key = path[:-2].rsplit('["', 1)
        holder = source.path_resolve(owner)
        holder[key] = type(holder[key])(values[0])
        return
    owner, attribute = path.rsplit(".", 1)
    holder = source.path_resolve(owner)
    array = hasattr(getattr(holder, attribute), "__len__")
    setattr(holder, attribute, values if array else values[0])


def animated_paths(source):
    """Data paths the source's own animation (active action, NLA strips but the Ragdoll
    ones, drivers) writes."""
    animation = source.animation_data
    if animation is None:
        return set()
    pairs = [(animation.action, animation.action_slot)]
    pairs += [(strip.action, strip.action_slot) for track in animation.nla_tracks
              if not is_ragdoll_track(track) for strip in track.strips]
    paths = {driver.data_path for driver in animation.drivers}
    for action, slot in pairs:
        if action is None or slot is None:
            continue
        for layer in action.layers:
            for strip in layer.strips:
                bag = strip.channelbag(slot)
                paths.update(curve.data_path for curve in (bag.fcurves if bag else ()))
    return paths


def remember_static_channels(source, channels):
    """Store on ``source`` the values of the channels that only the Ragdoll strip will key,
    as they are before the first bake: a muted Ragdoll track leaves those channels at their
    last evaluated value, and re-bakes read them from here."""
    animated = animated_paths(source)
    stored = json.loads(source.get(STATIC_KEY, "{}"))
    static = {path: stored.get(path, read_channel(source, path))
              for group in channels.values() for path, _ in group if path not in animated}
    source[STATIC_KEY] = json.dumps(static)


def ragdoll_track(source):
    """The source's Ragdoll NLA track (the latest bake's: the topmost), or None."""
    animation = source.animation_data
    tracks = [track for track in (animation.nla_tracks if animation else ())
              if is_ragdoll_track(track, (SOURCE_ROLE,))]
    return tracks[-1] if tracks else None


def is_ragdoll_track(track, roles=(SOURCE_ROLE, KEPT_ROLE, CONSTRAINTS_ROLE)):
    """Whether ``track`` is one a bake made (of this armature, or of the one it was
    duplicated from): all its strips show actions the bake tagged with one of ``roles``."""
    actions = [strip.action for strip in track.strips]
    return bool(actions) and None not in actions and all(
        _role(action, track) in roles for action in actions)


def _role(action, track):
    """The role a bake gave ``action`` (None: not a bake's); an untagged action of an older
    version by its name and its track's."""
    if ROLE_KEY in action:
        return action[ROLE_KEY]
    if track.name.startswith(TRACK) and SOURCE_ACTION_SUFFIX in action.name:
        return SOURCE_ROLE if track.name == TRACK else KEPT_ROLE
    return None


def _own(action, source):
    """Whether ``action`` is this armature's to rename or remove: tagged for it, or untagged
    (an older version's)."""
    return ROLE_KEY not in action or action.get(SOURCE_KEY) == source.name


def source_basis(bridge, rig_basis, rig_matrix, object_matrices):
    """matrix_basis (F, n, 4, 4) of the source's bones that gives the physics rig's world pose.

    Args:
        bridge: the source's ArmatureBridge (bone order).
        rig_basis: (F, n, 4, 4) the physics rig's matrix_basis.
        rig_matrix: (4, 4) the physics rig's world matrix.
        object_matrices: (F, 4, 4) the source's evaluated world matrix at each frame.
    """
    pose = bridge.pose_from_basis(rig_basis)
    pose = np.linalg.solve(object_matrices[:, None], np.asarray(rig_matrix) @ pose)
    return bridge.basis_from_pose(pose)


def rotation_channels(rotation, mode):
    """(path, (F, k) values) of rotation matrices (F, 3, 3) in a bone's rotation mode."""
    quaternion = make_sign_continuous(quat_from_matrix(rotation), axis=0)
    if mode == "QUATERNION":
        return "rotation_quaternion", quaternion
    if mode == "AXIS_ANGLE":
        half = np.arccos(np.clip(quaternion[:, 0], -1.0, 1.0))
        sine = np.sin(half)[:, None]
        axis = np.where(sine > 1e-9, quaternion[:, 1:] / np.where(sine > 1e-9, sine, 1.0),
                        [0.0, 1.0, 0.0])
        return "rotation_axis_angle", np.concatenate([2 * half[:, None], axis], axis=1)
    values, previous = np.empty((len(rotation), 3)), None
    for frame, matrix in enumerate(rotation):
        euler = mathutils.Matrix(matrix.tolist()).to_euler(mode, *(
            (previous,) if previous is not None else ()))
        values[frame] = euler
        previous = euler
    return "rotation_euler", values


def source_channels(source, bridge, basis):
    """{bone name: [(data path, (F, k) values)]}: location, rotation (own mode), scale.

    A scale that is 1 but for rounding is not keyed: a channel keyed only by the Ragdoll
    strip keeps its last value when the track is muted, and the bone's own scale stays.
    """
    return bone_channels(bridge.names, rotation_modes(source, bridge.names), basis)


def rotation_modes(source, names):
    """The rotation mode of each pose bone of ``names``."""
    return [source.pose.bones[name].rotation_mode for name in names]


def bone_channels(names, modes, basis):
    """``source_channels`` from the bones' rotation ``modes``; touches no bpy data."""
    channels, scale = _pose_channels(names, modes, basis)
    for bone, name in enumerate(names):
        if np.abs(scale[:, bone] - 1.0).max() > SCALE_NOISE:
            prefix = f'pose.bones["{bpy.utils.escape_identifier(name)}"].'
            channels[name].append((f"{prefix}scale", scale[:, bone]))
    return channels


def _pose_channels(names, modes, basis):
    """({bone: [(location path, (F, 3)), (rotation path in the bone's own mode, (F, k))]},
    (F, n) scale) of the matrix_basis ``basis`` (F, n, 4, 4) of bones ``names`` with
    rotation ``modes``."""
    location = basis[..., :3, 3]
    scale = np.linalg.norm(basis[..., :3, :3], axis=-2)
    rotation = basis[..., :3, :3] / scale[..., None, :]
    channels = {}
    for index, (name, mode) in enumerate(zip(names, modes, strict=True)):
        prefix = f'pose.bones["{bpy.utils.escape_identifier(name)}"].'
        path, values = rotation_channels(rotation[:, index], mode)
        channels[name] = [(f"{prefix}location", location[:, index]), (f"{prefix}{path}", values)]
    return channels, scale


def control_channels(source, plan, basis):
    """{bone: [(data path, (F, k) values)]} of the controls' location and rotation (own
    mode), and the switches (held at FK). Scale is not keyed: the solve keeps the animation's.

    Args:
        basis: (F, c, 4, 4) matrix_basis of ``plan.controls``.
    """
    channels, _ = _pose_channels(plan.controls, rotation_modes(source, plan.controls), basis)
    frames = len(basis)
    for (bone, key), value in sorted(plan.switches.items()):
        path = f'pose.bones["{bpy.utils.escape_identifier(bone)}"]["{key}"]'
        channels.setdefault(bone, []).append((path, np.full((frames, 1), value)))
    return channels


def write_source_track(source, frames, channels, keep_previous=False, skip_locked=False):
    """Key ``channels`` on a new action and show it as the top "Ragdoll" track of ``source``.

    The action is written whole before anything of the source changes. A previous Ragdoll
    strip is replaced, or kept muted in a numbered track ("Ragdoll 1", ...) with
    ``keep_previous``; ``skip_locked`` leaves the bones' locked channels unkeyed. Tracks and
    actions are found by the tags the bake wrote on its actions, never by name alone: a
    name another track or action holds gets ``.001``. A solo track, which would hide the
    Ragdoll track, is made a plain one and the tracks it hid are muted instead. Every change
    is undone if the bake fails (bake_transaction). Returns (the new action, warnings).
    """
    return run_inline(write_source_track_steps(source, frames, channels, keep_previous,
                                               skip_locked))


def write_source_track_steps(source, frames, channels, keep_previous=False, skip_locked=False):
    """``write_source_track`` as a step generator (addon/bake_steps.py): the action is built a
    curve per step, then the track is made in one."""
    name = f"{source.name}{SOURCE_ACTION_SUFFIX}"
    action, slot = yield from build_action_steps(source.name, frames, channels,
                                                 f"{name}.baking")
    tag(action, source, SOURCE_ROLE)
    if skip_locked:
        _drop_locked(source, action.layers[0].strips[0].channelbag(slot))
    restore_props(source)
    remember_static_channels(source, channels)
    if source.animation_data is None:
        source.animation_data_create()
        undo(source.animation_data_clear)
    animation = source.animation_data
    restore_attributes(animation.nla_tracks, "active")
    if animation.action is not None:
        _push_down(animation)
    old_track = ragdoll_track(source)
    if old_track is not None:
        if keep_previous:
            _keep_muted(source, animation, old_track, name)
        else:
            _replace_later(source, animation, old_track)
    named = bpy.data.actions.get(name)
    if named is not None and named.users == 0 and is_tagged(named, source, SOURCE_ROLE):
        retire(named)
    action.name = name
    track = animation.nla_tracks.new(prev=animation.nla_tracks[-1]
                                     if len(animation.nla_tracks) else None)
    undo(lambda: animation.nla_tracks.remove(track))
    track.name = _free_track_name(animation)
    strip = track.strips.new(TRACK, int(frames[0]), action)
    strip.action_slot = slot
    strip.blend_type = "REPLACE"
    strip.extrapolation = "HOLD"
    _animatable_influence(strip)
    return action, _unsolo(source, animation)


def _keep_muted(source, animation, track, name):
    """Rename the previous Ragdoll track "Ragdoll <n>", mute it, and rename its action
    ``<name>.<n>``."""
    number = 1
    while animation.nla_tracks.get(f"{TRACK} {number}") is not None:
        number += 1
    restore_attributes(track, "name", "mute")
    track.name, track.mute = f"{TRACK} {number}", True
    for strip in track.strips:
        if _role(strip.action, track) == SOURCE_ROLE and _own(strip.action, source):
            restore_attributes(strip.action, "name")
            restore_props(strip.action)
            strip.action.name = f"{name}.{number}"
            strip.action[ROLE_KEY] = KEPT_ROLE


def _replace_later(source, animation, track):
    """Mute ``track`` now, free its name and its own actions', untag them, and remove it
    (and its actions nothing else uses) once the bake succeeds."""
    actions = [strip.action for strip in track.strips if _own(strip.action, source)]
    restore_attributes(track, "name", "mute")
    track.name, track.mute = f"{TRACK}{RETIRED_SUFFIX}", True
    after_commit(lambda: animation.nla_tracks.remove(track))
    for action in actions:
        restore_props(action)
        action[ROLE_KEY] = REPLACED_ROLE
        retire(action)


def _free_track_name(animation):
    """"Ragdoll", or "Ragdoll.001"... when a track that is not the bake's has the name."""
    taken = {track.name for track in animation.nla_tracks if not is_ragdoll_track(track)}
    name, number = TRACK, 0
    while name in taken:
        number += 1
        name = f"{TRACK}.{number:03d}"
    return name


def _unsolo(source, animation):
    """Warnings (a list) after turning a solo track that hides the Ragdoll track into a
    plain one, and muting the tracks its solo hid, so that what played plays under the
    physics."""
    solo = next((track for track in animation.nla_tracks
                 if track.is_solo and not is_ragdoll_track(track)), None)
    if solo is None:
        return []
    hidden = [track for track in animation.nla_tracks if track != solo and not track.mute
              and not is_ragdoll_track(track)]
    restore_attributes(solo, "is_solo")
    for track in hidden:
        restore_attributes(track, "mute")
        track.mute = True
    solo.is_solo = False
    muted = f"; the tracks it hid are muted instead ({', '.join(t.name for t in hidden)})" \
        if hidden else ""
    return [f"The NLA track '{solo.name}' of '{source.name}' was solo, which hides the Ragdoll "
            f"track: it is no longer solo{muted}, so the physics plays over it"]


def _animatable_influence(strip):
    """Let the artist key the strip's influence (blend the physics in and out): an influence
    F-curve with one key of 1 at the strip's start. Blender's own key, made as the F-curve
    appears, holds 0."""
    strip.use_animated_influence = True
    curve = strip.fcurves.find("influence")
    for key in curve.keyframe_points:
        key.co = (strip.frame_start, 1.0)
        key.handle_left = key.handle_right = key.co
    curve.update()
    strip.influence = 1.0


def _drop_locked(source, channelbag):
    """Remove the F-curves of locked channels of ``source``'s pose bones."""
    locks = {}
    for curve in list(channelbag.fcurves):
        path = curve.data_path
        if not path.startswith('pose.bones["') or path.endswith('"]'):
            continue
        bone, channel = path[len('pose.bones["'):].split('"].', 1)
        bone = bone.replace('\\"', '"').replace("\\\\", "\\")
        if bone not in locks:
            locks[bone] = locked_components(source.pose.bones[bone])
        if curve.array_index in locks[bone].get(channel, ()):
            channelbag.fcurves.remove(curve)


def bake_onto_source(source, scene, bridge, basis, frames, simulated, object_matrices,
                     progress=None):
    """Key the physics on ``source`` as its Ragdoll track; see bake_onto_source_steps."""
    return run_inline(bake_onto_source_steps(source, scene, bridge, basis, frames, simulated,
                                             object_matrices, progress))


def bake_onto_source_steps(source, scene, bridge, basis, frames, simulated, object_matrices,
                           progress=None):
    """Key the physics on ``source`` as its Ragdoll track: on its own bones, or on a control
    rig's controls (addon/control_rig.py). A step generator (addon/bake_steps.py): the
    keys are written a curve per step, a control rig solved a frame per step.

    Args:
        bridge: the source's ArmatureBridge.
        basis: (F, n, 4, 4) matrix_basis of the source's bones that gives the physics pose.
        frames: (F,) frame numbers.
        simulated: names of the simulated bones.
        object_matrices: (F, 4, 4) the source's world matrix at each frame.
        progress: optional callable(fraction 0..1, text), told 0.95 to 1 while a control
            rig is solved.

    Returns:
        (the new action's name, warnings, control report or None). The control report
        names the controls and switches keyed and the worst distance of the deform bones,
        evaluated through the rig's constraints, from the physics pose (m, rad).
    """
    settings = source.active_ragdoll
    skip, keep = settings.skip_locked_channels, settings.keep_previous_bakes
    if not uses_controls(source):
        warnings = source_warnings(source, bridge.names, skip)
        channels = yield Offload(bone_channels, bridge.names,
                                 rotation_modes(source, bridge.names), basis)
        muted, driven = mute_constraints(source, channels, len(frames),
                                         json.loads(source.get(STATIC_KEY, "{}")))
        animated = animated_paths(source)
        action, shown = yield from write_source_track_steps(source, frames, channels, keep,
                                                            skip)
        held = hold_constraints(source, frames[0], muted, animated)
        return action.name, warnings + shown + driven + held, None
    pose = bridge.pose_from_basis(basis)
    position = {name: index for index, name in enumerate(bridge.names)}
    original_frame = scene.frame_current
    try:
        with evaluable([source], scene, {source.name: []}), ragdoll_tracks_muted([source]):
            plan = plan_controls(source, simulated, scene)
            if not plan.controls:
                return None, [_unmatched_warning(plan) + ": nothing was keyed on the source"], None
            targets = pose[:, [position[name] for name in plan.anchors]]
            solved, passes = yield from solve_controls_steps(source, scene, plan, frames,
                                                             targets, skip, progress)
        warnings = source_warnings(source, plan.controls, skip)
        if plan.unmatched:
            warnings.append(_unmatched_warning(plan))
        if plan.stuck_switches:
            warnings.append("No value of the IK/FK switches " + ", ".join(
                f"{bone}['{key}']" for bone, key in plan.stuck_switches) + " turns their IK "
                "constraints off: those limbs may not show the physics")
        action, shown = yield from write_source_track_steps(
            source, frames, control_channels(source, plan, solved), keep, skip)
        warnings += shown
        measured = plan.measured
        with evaluable([source], scene, {source.name: []}):
            error = yield from measure_steps(
                source, scene, measured, frames,
                pose[:, [position[name] for name in measured]], object_matrices)
        if (error["max_position_error_m"] > WARN_POSITION_M
                or error["max_rotation_error_rad"] > WARN_ROTATION_RAD):
            warnings.append(
                f"The deform bones are up to {error['max_position_error_m'] * 100:.2g} cm and "
                f"{error['max_rotation_error_rad']:.2g} rad from the physics pose (worst: "
                f"{error['worst_bone']} at frame {error['worst_frame']}): its controls cannot "
                "show all of it; Bake To: Physics Rig has the exact pose")
    finally:
        scene.frame_set(original_frame)
    report = {"controls": list(plan.controls), "anchors": list(plan.anchors),
              "followers": dict(plan.followers),
              "switches": {f"{bone}[{key}]": value for (bone, key), value
                           in sorted(plan.switches.items())},
              "unmatched": sorted(plan.unmatched), "solver_passes_max": max(passes),
              **error}
    return action.name, warnings, report


def _unmatched_warning(plan):
    return ("Bones with no control to bake to were not keyed: " + "; ".join(
        f"{bone} ({why})" for bone, why in sorted(plan.unmatched.items()))
        + ". Name their controls in the Bone Roles' Bake To column")


def _push_down(animation):
    """Move the active action to a new bottom-up track, as Blender's Push Down does."""
    action, slot = animation.action, animation.action_slot
    below = animation.nla_tracks[-1] if len(animation.nla_tracks) else None
    track = animation.nla_tracks.new(prev=below)
    undo(lambda: animation.nla_tracks.remove(track))
    track.name = action.name
    start = int(np.floor(action.frame_range[0]))
    strip = track.strips.new(action.name, start, action)
    strip.action_slot = slot
    strip.blend_type = animation.action_blend_type
    strip.influence = animation.action_influence
    strip.extrapolation = animation.action_extrapolation
    restore_action(animation)
    animation.action = None
