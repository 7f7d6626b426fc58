"""Choose the neutral (standing) pose a ragdoll is built in: the rest pose or a frame.

Recognition, capsules, masses, joint frames and joint ranges all come from the skeleton in
its neutral pose. The rest pose is used when it is a standing humanoid in any orientation
(lying on its back stands as well as upright: only the bones' directions relative to each
other count). Otherwise the most upright frame of the animation is used, so a motion-capture
rig whose rest pose is a tangle (every bone along its parent's X axis, legs forward) gets the
roles and joint ranges of the same skeleton standing. That frame is then stood up
(stand_up): a mid-stride frame's bent knee and pitched feet would otherwise centre the joint
frames and cones on a stride, put the heel spheres off the sole and make the get-up stand
into the stride.
"""

from dataclasses import dataclass, replace

import numpy as np

from .recognition import recognise
from .skeleton import parents_first
from .transforms import rotation_onto

# A pose stands when the legs' and trunk's bones point along the body's axis this well on
# average (cosine; 0.8 is about 37 degrees).
STANDING_MIN_SCORE = 0.8
# A bone keeps its own frame when its axis points at a child's head within
# CHAIN_MAX_ANGLE_DEG; otherwise its body follows the chain from its head to a child's head.
# Anything looser makes the body's axis depend on the bone's local axes: with 15 degrees (and
# a tail within 10% of a child's head) a hip turned at random kept an axis 11.5 degrees off
# its chain, and the walk's toe baked 0.04 rad away from the standing rig's. A body's length
# is its bone's while the chain's span is within CHAIN_TOLERANCE of it (a clavicle whose tail
# stops 1 cm short of the shoulder joint), else the span. Only children at least
# CHAIN_MIN_SPAN of the bone's length from its head end a chain (a Rigify hand's palm bones
# start at the wrist).
CHAIN_TOLERANCE = 0.1
CHAIN_MAX_ANGLE_DEG = 1.0
CHAIN_MIN_SPAN = 0.75
LEG_ROLES = ("thigh", "shin")
TRUNK_ROLES = ("spine", "chest", "neck")
# stand_up points these bones along the body's axis (trunk and head up, legs down), these
# along their parent (straight elbows and wrists, as in a T- or A-pose), and these forward at
# the slope the lower foot has in the frame.
STAND_UP_ROLES = TRUNK_ROLES + ("head",)
STAND_DOWN_ROLES = LEG_ROLES
IN_LINE_ROLES = ("forearm", "hand")
FOOT_ROLES = ("foot", "toe")
# A frame whose every such bone is within this angle of its standing direction is used as it
# is. The sample humanoid rests with its knees bent 5.1 degrees, elbows 5.4 and wrists 5.8:
# a frame that stands as well as such a rest pose keeps its exact pose (a walk whose first
# frame is its rest pose bakes within 2 mm and 0.01 rad of the rig resting standing, as
# before), while a mid-stride frame (knee bent 51 degrees) is stood up. Turning each bone
# only onto this cone instead was tried and is worse: the turns add up along a leg (knee
# 20 degrees, ankle 113) and put the heel spheres 13-17 mm off the sole.
STAND_TOLERANCE_DEG = 10.0


@dataclass(frozen=True, eq=False)
class NeutralPose:
    """The pose a ragdoll is built in.

    Attributes:
        skeleton: physics.Skeleton with ``rest_world`` set to the neutral pose, in the
            bodies' frames (chain_frames).
        offsets: (n, 3, 3) rotation of each body's frame in its bone's frame, or None where
            every body keeps its bone's frame.
        label: 'rest', or the frame number (int) whose pose is used.
        stands: whether that pose is a standing humanoid (False: the generic ragdoll or a
            humanoid that could not be stood up; the report warns).
        score: standing_score of the pose (-inf when not a humanoid).
        fitted: whether the frame's pose was stood up (stand_up) before use.
    """

    skeleton: object
    offsets: object
    label: object
    stands: bool
    score: float
    fitted: bool = False


def standing_score(skeleton, bone_roles):
    """How upright a recognised humanoid stands, from -1 to 1 (-inf when not a humanoid).

    The body's axis is the trunk bones' mean direction minus the leg bones' (unit vectors
    head to tail); the score is the mean cosine of each thigh and shin with minus that axis
    and of each spine, chest and neck bone with it. Independent of the pose's orientation.

    Args:
        skeleton: physics.Skeleton (its ``rest_world`` is the pose scored).
        bone_roles: recognition.BoneRoles of that pose.
    """
    if not bone_roles.humanoid:
        return -np.inf
    roles = np.array(bone_roles.roles)
    direction = skeleton.rest_world[:, :3, 1]
    legs, trunk = np.isin(roles, LEG_ROLES), np.isin(roles, TRUNK_ROLES)
    axis = _trunk_axis(direction, legs, trunk)
    if axis is None:
        return -np.inf
    return float(np.mean(np.concatenate([-(direction[legs] @ axis), direction[trunk] @ axis])))


def _trunk_axis(direction, legs, trunk):
    """Unit body axis (3,): the mean of the trunk bones' directions (n, 3) minus the legs'
    (``legs``, ``trunk``: (n,) masks); None without both or when they cancel out."""
    if not legs.any() or not trunk.any():
        return None
    axis = direction[trunk].mean(axis=0) - direction[legs].mean(axis=0)
    norm = np.linalg.norm(axis)
    return None if norm < 1e-9 else axis / norm


def body_axes(skeleton, bone_roles):
    """(up (3,), forward (3,)) unit axes of a humanoid pose, or None when degenerate.

    Up is standing_score's axis; forward is left (left thigh's head minus the right's, made
    perpendicular to up) crossed with up, so a character with its left along +X and up along
    +Z faces -Y, as Blender's front view shows it."""
    roles, sides = np.array(bone_roles.roles), np.array(bone_roles.sides)
    heads = skeleton.rest_world[:, :3, 3]
    thighs = {side: np.flatnonzero((roles == "thigh") & (sides == side)) for side in "LR"}
    up = _trunk_axis(skeleton.rest_world[:, :3, 1], np.isin(roles, LEG_ROLES),
                     np.isin(roles, TRUNK_ROLES))
    if up is None or not all(len(t) for t in thighs.values()):
        return None
    left = heads[thighs["L"]].mean(axis=0) - heads[thighs["R"]].mean(axis=0)
    left -= (left @ up) * up
    if np.linalg.norm(left) < 1e-9:
        return None
    forward = np.cross(left / np.linalg.norm(left), up)
    return up, forward


def stand_up(skeleton, bone_roles):
    """The pose of a recognised humanoid stood up by its chains, bone lengths kept.

    Unless every bone named here is within STAND_TOLERANCE_DEG of its standing direction
    already, each is turned about its head, by the smallest rotation, onto it: spine, chest,
    neck and head along the body's axis, thighs and shins against it (straight legs,
    upright trunk); forearms and hands along their parents (straight elbows and wrists);
    feet and toes forward at the slope to the axis that the lower foot and its toe have in
    the pose (the foot on the ground), so a foot bone that runs down to the ball keeps that
    slope. The pelvis turns so that its spine starts straight above it. Every other bone
    (clavicles, upper arms, fingers) keeps its pose relative to its parent and moves with
    it. The axes come from the pose itself (body_axes), so the result does not depend on
    the pose's orientation.

    Args:
        skeleton: physics.Skeleton in body frames (chain_frames: +Y along each chain).
        bone_roles: recognition.BoneRoles of that pose.

    Returns:
        (n, 4, 4) rigid world frames of the stood-up pose, or None when no bone needed
        turning or the pose has no body axis (not a humanoid, legs and trunk that cancel
        out, no left and right thigh).
    """
    axes = body_axes(skeleton, bone_roles) if bone_roles.humanoid else None
    if axes is None:
        return None
    up, forward = axes
    world, parents = skeleton.rest_world, skeleton.parents
    roles, sides, pelvis = bone_roles.roles, bone_roles.sides, bone_roles.pelvis
    directions = {bone: up for bone, role in enumerate(roles) if role in STAND_UP_ROLES}
    directions.update({bone: -up for bone, role in enumerate(roles)
                       if role in STAND_DOWN_ROLES})
    feet = [bone for bone, role in enumerate(roles) if role == "foot"]
    if feet:
        planted = sides[min(feet, key=lambda bone: float(world[bone, :3, 3] @ up))]
        for role in FOOT_ROLES:
            bones = [bone for bone, name in enumerate(roles) if name == role]
            lower = [bone for bone in bones if sides[bone] == planted] or bones
            if bones:
                rise = float(np.clip(np.mean(world[lower, :3, 1] @ up), -1.0, 1.0))
                directions.update({bone: np.sqrt(1.0 - rise * rise) * forward + rise * up
                                   for bone in bones})
    in_line = {bone for bone, role in enumerate(roles)
               if role in IN_LINE_ROLES and parents[bone] >= 0}
    cosines = [float(world[bone, :3, 1] @ direction) for bone, direction in directions.items()]
    cosines += [float(world[bone, :3, 1] @ world[parents[bone], :3, 1]) for bone in in_line]
    spine = [bone for bone, parent in enumerate(bone_roles.body_parents)
             if parent == pelvis and roles[bone] in STAND_UP_ROLES]
    pelvis_turn = None
    if spine:
        rise = world[spine[0], :3, 3] - world[pelvis, :3, 3]
        if np.linalg.norm(rise) > 1e-6:
            rise /= np.linalg.norm(rise)
            cosines.append(float(rise @ up))
            pelvis_turn = rotation_onto(rise, up)
    if min(cosines) >= np.cos(np.radians(STAND_TOLERANCE_DEG)):
        return None
    stood = world.copy()
    for bone in parents_first(parents, range(len(parents))):
        parent = parents[bone]
        if parent >= 0:
            stood[bone] = stood[parent] @ np.linalg.solve(world[parent], world[bone])
        if bone == pelvis and pelvis_turn is not None:
            turn = pelvis_turn
        elif bone in in_line:
            turn = rotation_onto(stood[bone, :3, 1], stood[parent, :3, 1])
        elif bone in directions:
            turn = rotation_onto(stood[bone, :3, 1], directions[bone])
        else:
            continue
        stood[bone, :3, :3] = turn @ stood[bone, :3, :3]
    return stood


def pose_skeleton(skeleton, world):
    """``skeleton`` with ``rest_world`` replaced by the rigid frames ``world`` (n, 4, 4)."""
    return replace(skeleton, rest_world=np.asarray(world, dtype=float))


def chain_frames(skeleton):
    """The skeleton in its bodies' frames: each bone's +Y follows its chain.

    A bone keeps its frame when its axis points within CHAIN_MAX_ANGLE_DEG of a child's
    head, or when no child's head is CHAIN_MIN_SPAN of its length away. Any other bone (its
    local axes point off the chain, as after a re-rolled or re-oriented rest) gets the frame
    turned, by the smallest rotation, so +Y points from its head to one child's head (the
    child that goes on most nearly in line with the parent's chain; for a root, the
    farthest). A bone with a chain keeps its length while the span to that child's head is
    within CHAIN_TOLERANCE of it, else takes the span; a root always takes the span (where
    its tail goes is the importer's choice). Frames and lengths then depend only on
    the heads and the bones' lengths, so capsules, recognition and joint frames do not depend
    on the bones' local axes (up to CHAIN_MAX_ANGLE_DEG).

    Returns:
        (physics.Skeleton, offsets (n, 3, 3) rotation of each body frame in its bone frame,
        or None when no frame turned).
    """
    rest = skeleton.rest_world
    heads = rest[:, :3, 3]
    children = [[] for _ in range(len(heads))]
    for bone, parent in enumerate(skeleton.parents):
        if parent >= 0:
            children[parent].append(bone)
    frames, lengths = rest.copy(), skeleton.lengths_m.copy()
    offsets = np.tile(np.eye(3), (len(heads), 1, 1))
    turned = False
    min_cos = np.cos(np.radians(CHAIN_MAX_ANGLE_DEG))
    for bone, below in enumerate(children):
        length = skeleton.lengths_m[bone]
        spans = np.linalg.norm(heads[below] - heads[bone], axis=-1) if below else np.zeros(0)
        below = [child for child, span in zip(below, spans)
                 if span > max(CHAIN_MIN_SPAN * length, 1e-6)]
        if not below:
            continue
        directions = heads[below] - heads[bone]
        directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
        along = directions @ rest[bone, :3, 1]
        if along.max() >= min_cos:
            child = below[int(np.argmax(along))]
        else:
            parent = skeleton.parents[bone]
            incoming = heads[bone] - heads[parent] if parent >= 0 else np.zeros(3)
            if np.linalg.norm(incoming) > 1e-6:
                child = below[int(np.argmax(directions @ incoming))]
            else:
                child = below[int(np.argmax(np.linalg.norm(heads[below] - heads[bone],
                                                           axis=-1)))]
            span = heads[child] - heads[bone]
            turn = rotation_onto(rest[bone, :3, 1], span / np.linalg.norm(span))
            frames[bone, :3, :3] = turn @ rest[bone, :3, :3]
            offsets[bone] = rest[bone, :3, :3].T @ frames[bone, :3, :3]
            turned = True
        span = float(np.linalg.norm(heads[child] - heads[bone]))
        if abs(span - length) > CHAIN_TOLERANCE * length or skeleton.parents[bone] < 0:
            lengths[bone] = span
    if not turned:
        if np.array_equal(lengths, skeleton.lengths_m):
            return skeleton, None
        return replace(skeleton, lengths_m=lengths), None
    return replace(skeleton, rest_world=frames, lengths_m=lengths), offsets


def choose_neutral(rest, frame_poses, role_overrides=None, frame=None):
    """The neutral pose of a skeleton: its rest pose if it stands, else its most upright frame,
    stood up (stand_up).

    Args:
        rest: physics.Skeleton in its rest pose.
        frame_poses: callable(frames or None) returning [(frame number, (n, 4, 4) rigid
            world frames)]: the poses of those frames, or of the animation's candidate frames
            for None; called only when the rest pose does not stand or ``frame`` is given.
        role_overrides: the artist's {bone name: role} (see recognition.recognise).
        frame: a frame number the artist picked as the neutral pose, or None for automatic.

    Returns:
        NeutralPose. The artist's ``frame`` is used as it is; an automatically chosen frame
        is stood up (``fitted``) when it is a humanoid. Without any standing humanoid pose it
        is the best humanoid pose found, else the rest pose, with ``stands`` False.
    """
    def scored(label, skeleton, offsets=None, fitted=False):
        if offsets is None:
            skeleton, offsets = chain_frames(skeleton)
        score = standing_score(skeleton, recognise(skeleton, role_overrides))
        return NeutralPose(skeleton, offsets, label, score >= STANDING_MIN_SCORE, score,
                           fitted)

    def fitted(neutral):
        stood = stand_up(neutral.skeleton, recognise(neutral.skeleton, role_overrides))
        if stood is None:
            return neutral
        candidate = scored(neutral.label, pose_skeleton(neutral.skeleton, stood),
                           neutral.offsets, fitted=True)
        return candidate if candidate.score >= neutral.score else neutral

    if frame is not None:
        (number, world), = frame_poses([int(frame)])
        return scored(int(number), pose_skeleton(rest, world))
    best = scored("rest", rest)
    if best.stands:
        return best
    for number, world in frame_poses(None):
        candidate = scored(int(number), pose_skeleton(rest, world))
        if candidate.score > best.score:
            best = candidate
    return best if best.label == "rest" else fitted(best)
