"""The neutral pose of an armature (physics.neutral_pose) from its rest pose and animation.

A frame's pose is the one Blender shows (constraints, drivers, NLA blending). Where the
action's F-curves alone give it (keys_are_the_pose) they are evaluated directly; otherwise
the frame is evaluated on a temporary copy of the armature (sharing its armature data,
animation data and actions) in a temporary scene, as addon/balance/get_up_io.py samples a
get-up action: the armature, its animation and the artist's scene (its current frame
included) are only read, no frame change handler runs, and both temporaries are removed
whatever happens. Blender refuses to create them while a panel draws (bpy.data is read-only
there): pose_at_frames then raises EvaluationRefused and the panel evaluates later
(addon/bone_roles.py).
"""

import hashlib

import bpy
import mathutils
import numpy as np

from ..physics.neutral_pose import choose_neutral
from .armature_io import ArmatureBridge, orthonormal_frames
from .source_checks import _curves_in_play

# At most this many frames of the animation are tried as the neutral pose.
CANDIDATE_FRAMES = 48
_CHANNELS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle",
             "scale")


class EvaluationRefused(Exception):
    """Blender does not allow the temporary scene now (a panel is drawing)."""


def _bone_curves(source, names):
    """{bone name: {(channel, index): F-curve}} of the curves in play (first wins)."""
    curves = {name: {} for name in names}
    for _action, found in _curves_in_play(source):
        for curve in found:
            path = curve.data_path
            if not path.startswith('pose.bones["'):
                continue
            bone, _, channel = path[len('pose.bones["'):].partition('"].')
            if bone in curves and channel in _CHANNELS:
                curves[bone].setdefault((channel, curve.array_index), curve)
    return curves


def keys_are_the_pose(source):
    """Whether the F-curves of the armature's action alone give its bones' pose: no NLA strip
    in play, the action at full influence replacing, no bone constraint in play and no
    driver on a bone. Then frames are read from the F-curves (cheap, and possible while a
    panel draws) instead of evaluated on a copy."""
    animation = source.animation_data
    if animation is not None:
        if any(not track.mute and any(not strip.mute for strip in track.strips)
               for track in animation.nla_tracks):
            return False
        if animation.action_influence < 1.0 or animation.action_blend_type != "REPLACE":
            return False
        if any(driver.data_path.startswith("pose.bones[") for driver in animation.drivers):
            return False
    return not any(not constraint.mute and constraint.influence > 0.0
                   for pose_bone in source.pose.bones for constraint in pose_bone.constraints)


def animation_signature(source, values=True):
    """Bytes that change when what a neutral frame is read from changes: the keys of every
    action in play (with ``values``, their values and handles; else only how many there are
    on which curves: 0.2 ms instead of 6 on the walk), the NLA strips' placing, influence
    and muting, the bone constraints' targets and influence, and the drivers' expressions.
    A neutral pose from a frame is worked out again when it changes (a rest-pose neutral
    never depends on it)."""
    digest = hashlib.sha256()
    animation = source.animation_data
    if animation is not None:
        digest.update(repr((animation.action_influence, animation.action_blend_type,
                            [(track.mute, [(strip.name, strip.mute, strip.frame_start,
                                            strip.frame_end, strip.influence, strip.blend_type)
                                           for strip in track.strips])
                             for track in animation.nla_tracks],
                            [(driver.data_path, driver.array_index, driver.driver.expression)
                             for driver in animation.drivers])).encode())
        for action, curves in _curves_in_play(source):
            digest.update(action.name.encode())
            if not values:
                digest.update(repr([len(curve.keyframe_points) for curve in curves]).encode())
                continue
            for curve in curves:
                digest.update(f"{curve.data_path}[{curve.array_index}]".encode())
                keys = np.empty(len(curve.keyframe_points) * 2, dtype=np.float32)
                for name in ("co", "handle_left", "handle_right"):
                    curve.keyframe_points.foreach_get(name, keys)
                    digest.update(keys.tobytes())
    digest.update(repr([(bone.name, constraint.type, constraint.mute, constraint.influence,
                         getattr(getattr(constraint, "target", None), "name", None),
                         getattr(constraint, "subtarget", None))
                        for bone in source.pose.bones
                        for constraint in bone.constraints]).encode())
    return digest.digest()


def keyed_frames(source, limit=CANDIDATE_FRAMES):
    """Up to ``limit`` frame numbers spread over the scene frames the armature's animation
    keys: its action's keyed range and the frame range of each NLA strip in play."""
    animation = source.animation_data
    if animation is None:
        return []
    ranges = []
    if animation.action is not None and animation.action_slot is not None:
        ranges = [curve.range() for action, found in _curves_in_play(source)[:1]
                  if action == animation.action for curve in found
                  if len(curve.keyframe_points)]
    ranges += [(strip.frame_start, strip.frame_end) for track in animation.nla_tracks
               if not track.mute for strip in track.strips if not strip.mute]
    if not ranges:
        return []
    first = int(np.floor(min(r[0] for r in ranges)))
    last = int(np.ceil(max(r[1] for r in ranges)))
    return sorted({int(f) for f in np.linspace(first, last, min(limit, last - first + 1))})


def pose_at_frames(source, bridge, frames):
    """(F, n, 4, 4) pose matrices (armature space, bone order) at ``frames``, as Blender
    evaluates them (constraints, drivers, NLA blending count); a channel nothing animates
    keeps the pose bone's current value.

    Read from the F-curves where keys_are_the_pose, else evaluated on a temporary copy of
    ``source`` in a temporary scene (see the module).

    Raises:
        EvaluationRefused: a copy is needed and Blender does not allow creating it now.
    """
    if keys_are_the_pose(source):
        return _keyed_pose_at_frames(source, bridge, frames)
    try:
        scene = bpy.data.scenes.new(f"{source.name} neutral sampling")
    except AttributeError as error:  # "Writing to ID classes in this context is not allowed"
        raise EvaluationRefused(str(error)) from error
    copy = None
    try:
        try:
            copy = source.copy()
            scene.collection.objects.link(copy)
        except AttributeError as error:
            raise EvaluationRefused(str(error)) from error
        poses = np.empty((len(frames), len(bridge.names), 4, 4))
        view_layer = scene.view_layers[0]
        view_layer.update()
        depsgraph = view_layer.depsgraph
        for index, frame in enumerate(frames):
            scene.frame_current = int(frame)
            depsgraph.update()
            poses[index] = bridge.pose_matrices(copy.evaluated_get(depsgraph))
    finally:
        if copy is not None:
            bpy.data.objects.remove(copy)
        bpy.data.scenes.remove(scene)
    return poses


def _keyed_pose_at_frames(source, bridge, frames):
    """(F, n, 4, 4) pose matrices (armature space, bone order) from the F-curves of the
    armature's action at ``frames`` (keys_are_the_pose holds); unkeyed channels keep the
    pose bone's current value."""
    curves = _bone_curves(source, bridge.names)
    basis = np.empty((len(frames), len(bridge.names), 4, 4))
    for index, frame in enumerate(frames):
        for bone, name in enumerate(bridge.names):
            pose_bone = source.pose.bones[name]
            keyed = curves[name]
            values = {}
            for channel in _CHANNELS:
                value = list(getattr(pose_bone, channel))
                for axis in range(len(value)):
                    curve = keyed.get((channel, axis))
                    if curve is not None:
                        value[axis] = curve.evaluate(frame)
                values[channel] = value
            basis[index, bone] = _basis(pose_bone.rotation_mode, values)
    return bridge.pose_from_basis(basis)


def _basis(mode, values):
    """matrix_basis (4, 4) of a pose bone from its channel values."""
    if mode == "QUATERNION":
        rotation = mathutils.Quaternion(values["rotation_quaternion"]).normalized().to_matrix()
    elif mode == "AXIS_ANGLE":
        angle, *axis = values["rotation_axis_angle"]
        rotation = mathutils.Matrix.Rotation(angle, 3, mathutils.Vector(axis))
    else:
        rotation = mathutils.Euler(values["rotation_euler"], mode).to_matrix()
    basis = np.eye(4)
    basis[:3, :3] = np.array(rotation) * np.array(values["scale"])
    basis[:3, 3] = values["location"]
    return basis


def neutral_pose(source, bridge=None, role_overrides=None):
    """physics.neutral_pose.NeutralPose of armature ``source``: the frame the artist picked
    (``active_ragdoll.use_neutral_frame``), else its rest pose if it stands, else its most
    upright keyed frame."""
    bridge = ArmatureBridge(source) if bridge is None else bridge
    matrix = np.array(source.matrix_world)

    def frame_poses(frames):
        frames = keyed_frames(source) if frames is None else frames
        poses = pose_at_frames(source, bridge, frames)
        return list(zip(frames, orthonormal_frames(matrix @ poses)))

    settings = source.active_ragdoll
    frame = int(settings.neutral_frame) if settings.use_neutral_frame else None
    return choose_neutral(bridge.skeleton(source), frame_poses, role_overrides, frame)


def neutral_warning(source, neutral):
    """The report's warning for a neutral pose that is not a standing humanoid, else ''."""
    if neutral.stands:
        return ""
    where = "its rest pose" if neutral.label == "rest" else f"frame {neutral.label}"
    if source.active_ragdoll.use_neutral_frame:
        return (f"Armature '{source.name}': frame {neutral.label}, picked as the neutral pose, "
                "is not a standing humanoid: pick a frame where it stands upright")
    return (f"Armature '{source.name}' could not be stood up: neither its rest pose nor a keyed "
            f"frame is a standing humanoid, so it is built in {where} as "
            f"{'a humanoid' if np.isfinite(neutral.score) else 'a generic ragdoll'}; pick a "
            "standing frame as the neutral pose in the Bone Roles panel, or set bone roles")
