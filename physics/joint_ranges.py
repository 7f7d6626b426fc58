"""Anatomical joint ranges per axis: flexion, abduction and twist about the limb's own axes.

A MuJoCo ball joint limits only its total rotation (a cone, ``BodyLayout.cone_rad``), the
same in every direction: a knee could bend 140 degrees sideways or backward. Each humanoid
joint also gets a range per axis of its neutral pose (``anthropometry.JOINT_RANGE_DEG``):

- twist: the bone's own axis (+Y of its body frame, head to tail);
- flexion: perpendicular to it, turning the bone toward its role's FLEXION_DIRECTION (the
  character's forward, back or down, from ``neutral_pose.body_axes``);
- abduction: the third axis, turning the bone away from the body's midline (for a bone
  along the midline or along the shoulders: to the character's left, or up).

The angle about each axis is that component of the joint's rotation vector (the log of its
quaternion, which is what MuJoCo reads as the length of a ball joint's actuator with that
gear), so the axes depend only on the neutral pose's chains, never on the bones' rolls or
local axes. The table's ranges are about a standing body; a neutral pose that is not
standing straight (the artist's mid-stride frame, a knee bent 51 degrees) has its ranges
moved by how far each joint is from ``neutral_pose.stand_up``'s pose, so that knee still
straightens and bends as far as a knee does. physics.model_builder turns each bound into a
one-sided spring.
"""

from dataclasses import dataclass

import numpy as np

from .anthropometry import FLEXION_DIRECTION, JOINT_RANGE_DEG
from .neutral_pose import STAND_TOLERANCE_DEG, body_axes, stand_up
from .transforms import quat_from_matrix, quat_log

AXIS_NAMES = ("flexion", "abduction", "twist")


@dataclass(frozen=True, eq=False)
class JointRanges:
    """Per-axis ranges of a layout's joints.

    Attributes:
        axes: (nb, 3, 3) per body, rows flexion, abduction and twist: unit axes in the body's
            frame (the joint's frame in the neutral pose). The root's rows are unused.
        lower_rad, upper_rad: (nb, 3) range per axis about the neutral pose, radians (lower
            <= 0 <= upper: the neutral pose is always inside); a bound is NaN where the
            joint's cone alone limits it (the root, generic bones, bones with the rig's own
            limit, directions as wide as the cone).
    """

    axes: np.ndarray
    lower_rad: np.ndarray
    upper_rad: np.ndarray

    def bounds(self):
        """[(body, axis index, side (-1 lower, +1 upper), bound in rad)] of the finite bounds."""
        found = []
        for sign, values in ((-1, self.lower_rad), (1, self.upper_rad)):
            for body, axis in zip(*np.nonzero(np.isfinite(values))):
                found.append((int(body), int(axis), sign, float(values[body, axis])))
        return sorted(found)


def joint_ranges(layout):
    """JointRanges of ``layout`` (physics.layout.BodyLayout) in its neutral pose."""
    count = len(layout.bones)
    axes = np.tile(np.eye(3)[[0, 2, 1]], (count, 1, 1))
    lower = np.full((count, 3), np.nan)
    upper = np.full((count, 3), np.nan)
    frame = body_axes(layout.skeleton, layout.bone_roles) if layout.humanoid else None
    if frame is None:
        return JointRanges(axes, lower, upper)
    up, forward = frame
    left = np.cross(up, forward)
    directions = {"forward": forward, "back": -forward, "down": -up}
    rest = layout.skeleton.rest_world[layout.bones]
    bent = _bend_from_standing(layout)
    limited_by_rig = np.isfinite(layout.skeleton.rotation_limit_rad[layout.bones])
    for body in range(1, count):
        role = layout.roles[body]
        if role not in JOINT_RANGE_DEG or limited_by_rig[body]:
            continue
        rotation = rest[body, :3, :3]
        twist = rotation[:, 1]
        outward = -left if layout.sides[body] == "R" else left
        flexion = _unit(np.cross(twist, directions[FLEXION_DIRECTION[role]]),
                        np.cross(twist, up))
        abduction = np.cross(twist, flexion)
        side = flexion @ outward if abs(flexion @ outward) > 0.3 else flexion @ up
        abduction *= 1.0 if side >= 0.0 else -1.0
        axes[body] = np.stack([flexion, abduction, twist]) @ rotation
        flex, extend, abduct, adduct, turn = np.deg2rad(JOINT_RANGE_DEG[role])
        cone = layout.cone_rad[body]
        offsets = axes[body] @ bent[body]
        for axis, low, high in ((0, extend, flex), (1, adduct, abduct), (2, turn, turn)):
            low, high = min(-low - offsets[axis], 0.0), max(high - offsets[axis], 0.0)
            lower[body, axis] = low if -low < cone else np.nan
            upper[body, axis] = high if high < cone else np.nan
    return JointRanges(axes, lower, upper)


def _bend_from_standing(layout):
    """(nb, 3) rotation vector (radians, body frame) of each joint's neutral pose from the
    same joint stood up (``neutral_pose.stand_up``), zero where it is within
    STAND_TOLERANCE_DEG of that. To first order a joint's angle from standing is its angle
    from the neutral plus this; exactly so for a bend about one axis (a knee).

    Joints within the tolerance keep the table's ranges about the neutral itself: the stood-
    up pose is a construction (its body axis is the trunk's direction minus the legs', which
    a bent leg tilts, and the feet stand at a slope to it), so a few degrees from it say
    nothing, and the sample rig, whose knees rest bent 5.1 degrees, would have its feet's
    ranges moved 6 degrees past what the stairs' placed feet ask."""
    bent = np.zeros((len(layout.bones), 3))
    stood = stand_up(layout.skeleton, layout.bone_roles)
    if stood is None:
        return bent
    neutral = layout.skeleton.rest_world[layout.bones, :3, :3]
    standing = stood[layout.bones, :3, :3]
    for body in range(1, len(layout.bones)):
        parent = layout.parents[body]
        local_neutral = neutral[parent].T @ neutral[body]
        local_standing = standing[parent].T @ standing[body]
        turn = quat_log(quat_from_matrix(local_standing.T @ local_neutral))
        if np.linalg.norm(turn) > np.radians(STAND_TOLERANCE_DEG):
            bent[body] = turn
    return bent


def _unit(vector, fallback):
    """``vector`` (3,) normalised, or ``fallback`` normalised where ``vector`` is shorter
    than 0.3 (a bone running along the direction that was to define its axis)."""
    chosen = vector if np.linalg.norm(vector) > 0.3 else fallback
    return chosen / np.linalg.norm(chosen)
