"""The neutral pose of an armature (physics.neutral_pose) from its rest pose and animation.

Frames are evaluated from the animation's F-curves (the active action's slot, then the unmuted
NLA strips' slots, in action time), without ``frame_set``: the panel can draw it and a live
frame can build it. Constraints and drivers are not evaluated here.
"""

import mathutils
import numpy as np

from ..physics.neutral_pose import choose_neutral
from .armature_io import ArmatureBridge, orthonormal_frames
from .source_checks import _curves_in_play

# At most this many frames of the animation are tried as the neutral pose.
CANDIDATE_FRAMES = 48
_CHANNELS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle",
             "scale")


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


def keyed_frames(source, limit=CANDIDATE_FRAMES):
    """Up to ``limit`` frame numbers spread over the keyed range of the armature's bones."""
    ranges = [curve.range() for _action, found in _curves_in_play(source) for curve in found
              if len(curve.keyframe_points)]
    if not ranges:
        return []
    first = int(np.floor(min(r[0] for r in ranges)))
    last = int(np.ceil(max(r[1] for r in ranges)))
    return sorted({int(f) for f in np.linspace(first, last, min(limit, last - first + 1))})


def pose_at_frames(source, bridge, frames):
    """(F, n, 4, 4) pose matrices (armature space, bone order) of the animation at ``frames``.

    Unkeyed channels keep the pose bone's current value.
    """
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
