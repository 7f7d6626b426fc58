"""Built-in get-up motions, as data in bone roles, and the poses they give any humanoid ragdoll.

A motion is a list of key poses. Each key gives, in the get-up's own frame (x forward: the way
the character faces once standing; y to its left; z up), the direction of the trunk (pelvis
to chest), the way the pelvis faces, and the direction of the segments that matter (thighs,
shins, upper arms, forearms, spine, chest, head), from head to tail. A segment without a key
turns with its parent; a key for a role without a side applies to both, mirrored (y -> -y on
the right). The pelvis's height is set so the lowest capsule touches the ground.

Every rig gets the same motion: a segment's pose is its neutral pose (the pose its ragdoll is
built in) swung, with the least rotation, from where its parent carried it to the keyed
direction. So the motion depends on bone roles, never on bone names, rolls or rest axes.

The two motions were written for this project from the phases of human get-ups described by
VanSant ("Age differences in movement patterns used by children to rise from a supine position
to erect stance", Physical Therapy 68, 1988): from the front, push up onto hands and knees,
bring one foot forward into a half kneel, and stand; from the back, sit up, turn onto hands and
knees, and go on as from the front.
"""

from dataclasses import dataclass, replace

import numpy as np

from ..segments import bone_side
from ..support import upper_trunk
from ..transforms import rotation_onto


@dataclass(frozen=True)
class KeyPose:
    """One key of a get-up motion.

    Attributes:
        trunk: (3,) direction from the pelvis to the chest, get-up frame.
        facing: (3,) direction the pelvis's front faces, get-up frame.
        segments: {role or "role.L"/"role.R": (3,) direction head to tail, get-up frame}.
        supports: roles (or "role.L"/"role.R") of the bodies the pose rests on: the lowest
            of them is put on the ground (empty: the lowest body).
        reach: roles that must reach the ground too (hands on the floor): the trunk is
            pitched, head up or down, until they do, whatever the rig's arms and legs
            measure.
    """

    trunk: tuple
    facing: tuple
    segments: dict
    supports: tuple = ()
    reach: tuple = ()


def _unit(*vector):
    vector = np.asarray(vector, dtype=float)
    return tuple(vector / np.linalg.norm(vector))


_DOWN, _UP, _FORWARD, _BACK = (0, 0, -1), (0, 0, 1), (1, 0, 0), (-1, 0, 0)

# Lying face down, the head forward: the get-up frame's x is where the head points.
PRONE = KeyPose(_FORWARD, _DOWN, {
    "spine": _FORWARD, "chest": _FORWARD, "neck": _FORWARD, "head": _FORWARD,
    "upper_arm": _unit(-0.2, 0.6, -0.3), "forearm": _unit(0.8, -0.1, -0.2),
    "thigh": _BACK, "shin": _BACK, "foot": _BACK})
# On hands and knees: thighs and arms straight down, shins flat behind.
HANDS_AND_KNEES = KeyPose(_FORWARD, _DOWN, {
    "spine": _FORWARD, "chest": _FORWARD, "neck": _unit(1, 0, 0.3), "head": _unit(1, 0, 0.3),
    "upper_arm": _unit(0, 0.1, -1), "forearm": _unit(0, 0, -1),
    "thigh": _unit(-0.1, 0, -1), "shin": _BACK, "foot": _BACK},
    supports=("shin",), reach=("hand",))
# Kneeling up: both knees down, thighs and trunk upright, hands off the ground.
TALL_KNEEL = KeyPose(_unit(0.15, 0, 1), _FORWARD, {
    "spine": _unit(0.1, 0, 1), "chest": _UP, "neck": _UP, "head": _UP,
    "upper_arm": _unit(0.4, 0.15, -1), "forearm": _unit(0.8, 0, -0.6),
    "thigh": _unit(0.05, 0, -1), "shin": _BACK, "foot": _BACK}, supports=("shin",))
# Half kneel: the trunk upright, the left foot forward (thigh level, shin down), the right
# knee on the ground, hands coming off it.
HALF_KNEEL = KeyPose(_unit(0.25, 0, 1), _FORWARD, {
    "spine": _unit(0.2, 0, 1), "chest": _unit(0.1, 0, 1), "neck": _UP, "head": _UP,
    "upper_arm": _unit(0.5, 0.15, -1), "forearm": _unit(0.6, 0, -1),
    "thigh.L": _unit(1, 0, -0.1), "shin.L": _unit(-0.05, 0, -1),
    "thigh.R": _unit(0.05, 0, -1), "shin.R": _BACK, "foot.L": _unit(1, 0, -0.3),
    "foot.R": _unit(-1, 0, -0.3)}, supports=("foot.L", "shin.R"))
STAND = KeyPose(_UP, _FORWARD, {
    "spine": _UP, "chest": _UP, "neck": _UP, "head": _UP,
    "upper_arm": _unit(0, 0.1, -1), "forearm": _unit(0.1, 0, -1),
    "thigh": _DOWN, "shin": _DOWN, "foot": _unit(1, 0, -0.3)}, supports=("foot", "toe"))

# Lying on the back, the feet forward: the get-up frame's x is where the feet point.
SUPINE = KeyPose(_BACK, _UP, {
    "spine": _BACK, "chest": _BACK, "neck": _BACK, "head": _BACK,
    "upper_arm": _unit(0.3, 0.5, -0.1), "forearm": _unit(1, 0, 0),
    "thigh": _FORWARD, "shin": _FORWARD})
# Sitting up, knees bent, the right hand reaching across the body to the floor.
SIT_UP = KeyPose(_unit(-0.1, 0, 1), _FORWARD, {
    "spine": _unit(0, 0, 1), "chest": _unit(0.1, 0, 1), "neck": _unit(0.2, 0, 1),
    "head": _unit(0.2, 0, 1),
    "upper_arm.L": _unit(-0.3, 0.4, -1), "forearm.L": _unit(0, 0, -1),
    "upper_arm.R": _unit(0.6, 0.3, -1), "forearm.R": _unit(0.3, 0.6, -1),
    "thigh": _unit(1, 0, 0.5), "shin": _unit(0.5, 0, -1)})
# Each motion: (time s at speed 1, key, turn in rad about z from the frame the body lies in
# to the key's frame). From the back the body sits up and turns a quarter to its left onto
# hands and knees, then goes on as from the front.
GET_UP_MOTIONS = {
    "front": ((0.0, PRONE, 0.0), (0.6, HANDS_AND_KNEES, 0.0), (1.15, TALL_KNEEL, 0.0),
              (1.7, HALF_KNEEL, 0.0), (2.75, STAND, 0.0)),
    "back": ((0.0, SUPINE, 0.0), (0.5, SIT_UP, 0.0), (1.6, HANDS_AND_KNEES, np.pi / 2),
             (2.1, TALL_KNEEL, np.pi / 2), (2.6, HALF_KNEEL, np.pi / 2),
             (3.65, STAND, np.pi / 2)),
}


# Segments that pitch with the trunk when hands must reach the ground, and how far (rad).
TRUNK_CHAIN = ("spine", "chest", "neck", "head")
MAX_PITCH_RAD = 1.0


def _pitched(key, pitch):
    """``key`` with its trunk (pelvis, spine, chest, neck, head) pitched ``pitch`` rad about the
    get-up frame's left axis, head up for a trunk pointing forward."""
    cosine, sine = np.cos(pitch), np.sin(pitch)
    turn = np.array([[cosine, 0.0, -sine], [0.0, 1.0, 0.0], [sine, 0.0, cosine]])
    segments = {name: tuple(turn @ np.asarray(direction)) if name in TRUNK_CHAIN else direction
                for name, direction in key.segments.items()}
    return replace(key, trunk=tuple(turn @ np.asarray(key.trunk)),
                   facing=tuple(turn @ np.asarray(key.facing)), segments=segments)


def level_frame(forward, up):
    """(3, 3) columns: forward, left, up, orthonormal (up kept, forward made level to it)."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    forward = np.asarray(forward, float) - np.dot(forward, up) * up
    forward /= np.linalg.norm(forward)
    return np.column_stack([forward, np.cross(up, forward), up])


class GetUpPoser:
    """Key poses of the built-in get-ups for one ragdoll, as its bodies' world frames.

    Args:
        layout: physics.layout.BodyLayout (a humanoid, with two legs and a trunk).
        radii_m: (nb,) capsule radius of each body.
    """

    def __init__(self, layout, radii_m):
        self.layout = layout
        self.radii_m = np.asarray(radii_m, float)
        neutral = layout.skeleton.rest_world[layout.bones]
        self.neutral = neutral
        roles, names = layout.roles, layout.names
        thighs = {bone_side(n): b for b, (n, r) in enumerate(zip(names, roles)) if r == "thigh"}
        feet = [b for b, r in enumerate(roles) if r == "foot"]
        up = neutral[0, :3, 3] - neutral[feet, :3, 3].mean(axis=0)
        lateral = neutral[thighs["L"], :3, 3] - neutral[thighs["R"], :3, 3]
        # Columns forward, left, up of the neutral pose (the character's own frame).
        self.character = level_frame(np.cross(lateral, up), up)
        self.trunk_body = upper_trunk(layout)
        self.keys = [self._key_name(b) for b in range(len(roles))]
        self.lengths = layout.lengths_m

    def _key_name(self, body):
        name, role = self.layout.names[body], self.layout.roles[body]
        return role, bone_side(name)

    def _direction(self, key, body):
        role, side = self.keys[body]
        if f"{role}.{side}" in key.segments:
            return np.array(key.segments[f"{role}.{side}"])
        if role in key.segments:
            direction = np.array(key.segments[role])
            return direction * (1, -1, 1) if side == "R" else direction
        return None

    def pose(self, key, frame, ground_z, root_xy):
        """(nb, 4, 4) world frames of the bodies in ``key``.

        Args:
            key: KeyPose.
            frame: (3, 3) the get-up frame in the world (columns forward, left, up).
            ground_z: height of the ground under the body, m.
            root_xy: (2,) where the pelvis is over the ground, m.
        """
        supports = self._bodies(key.supports)
        if key.reach:
            key = _pitched(key, self._reaching_pitch(key, frame, supports))
        world = self._posed(key, frame)
        lowest = self.lowest_points(world)[:, 2]
        base = lowest[supports].min() if len(supports) else lowest.min()
        world[:, :3, 3] += np.array([root_xy[0], root_xy[1], ground_z - base])
        return world

    def _bodies(self, names):
        """Body indices whose role, or role and side ("hand.L"), is one of ``names``."""
        return np.array([body for body, (role, side) in enumerate(self.keys)
                         if role in names or f"{role}.{side}" in names], dtype=int)

    def _reaching_pitch(self, key, frame, supports):
        """Pitch (rad, head up) of the trunk at which the ``key.reach`` bodies touch the ground
        as the supports do (by bisection: the higher the head, the higher the hands)."""
        reach = self._bodies(key.reach)
        if not len(reach) or not len(supports):
            return 0.0

        def gap(pitch):
            lowest = self.lowest_points(self._posed(_pitched(key, pitch), frame))[:, 2]
            return lowest[reach].min() - lowest[supports].min()

        low, high = -MAX_PITCH_RAD, MAX_PITCH_RAD
        if gap(low) >= 0.0:
            return low
        if gap(high) <= 0.0:
            return high
        for _ in range(30):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if gap(middle) < 0.0 else (low, middle)
        return 0.5 * (low + high)

    def _posed(self, key, frame):
        """(nb, 4, 4) the bodies in ``key`` with the pelvis's head at the origin."""
        layout, neutral = self.layout, self.neutral
        count = len(layout.bones)
        pelvis = frame @ level_frame(key.facing, key.trunk)
        # The pelvis's neutral frame has the character's forward as its facing, up as trunk.
        delta = np.empty((count, 3, 3))
        delta[0] = pelvis @ self.character.T
        heads = np.empty((count, 3))
        heads[0] = 0.0
        for body in range(1, count):
            parent = layout.parents[body]
            carried = delta[parent]
            wanted = self._direction(key, body)
            if wanted is not None:
                current = carried @ neutral[body, :3, 1]
                carried = rotation_onto(current, frame @ (wanted / np.linalg.norm(wanted))) \
                    @ carried
            delta[body] = carried
            heads[body] = heads[parent] + delta[parent] @ (neutral[body, :3, 3]
                                                          - neutral[parent, :3, 3])
        world = np.tile(np.eye(4), (count, 1, 1))
        world[:, :3, :3] = delta @ neutral[:, :3, :3]
        world[:, :3, 3] = heads
        return world

    def lowest_points(self, world):
        """(nb, 3) lowest point of each body's capsule (head to tail) in frames ``world``."""
        heads = world[:, :3, 3]
        tails = heads + world[:, :3, 1] * self.lengths[:, None]
        points = np.where((tails[:, 2] < heads[:, 2])[:, None], tails, heads)
        return points - np.outer(self.radii_m, [0.0, 0.0, 1.0])
