"""The physics core's capsule of a bone, in world space, for tests of the sample animations."""

import numpy as np

from active_ragdoll.physics.anthropometry import RADIUS_PER_LENGTH
from active_ragdoll.physics.model_builder import capsule_geometry
from active_ragdoll.physics.segments import bone_role


def capsule_radius(bone):
    """Radius (m) the physics core gives a Blender bone's capsule."""
    return RADIUS_PER_LENGTH[bone_role(bone.name)] * bone.length


def capsule_segment(head, tail, r):
    """(p0, p1, r): the bone's physics shape is the points within r of segment p0-p1."""
    length = np.linalg.norm(tail - head)
    axis = (tail - head) / length
    geom = capsule_geometry(length, r)
    if "fromto" in geom:  # bone frame: +Y from head to tail
        y0, y1 = geom["fromto"][1], geom["fromto"][4]
    else:
        y0 = y1 = geom["pos"][1]
    return head + y0 * axis, head + y1 * axis, geom["size"][0]


def lowest_point(p0, p1, r):
    """Lowest point (3,) of the shape around segment p0-p1 of radius r."""
    p = p0 if p0[2] <= p1[2] else p1
    return np.array([p[0], p[1], p[2] - r])


def follow_lowest_foot_points(matrices, lowest, feet, previous, slip):
    """Per side: append the lowest point of the foot or toe capsule to ``feet[side]`` and,
    after the first frame, how far (m, horizontally) the material point that was lowest at
    the previous frame has moved since, to ``slip[side]``.

    Args:
        matrices: {bone name: (4, 4) world matrix} at this frame.
        lowest: {bone name: lowest point (3,) of its capsule} at this frame.
        feet, slip: {"L" | "R": list}, appended to.
        previous: {"L" | "R": (bone name, that point in the bone's frame (4,))}, updated.
    """
    for side in "LR":
        name = min((f"foot.{side}", f"toe.{side}"), key=lambda n: lowest[n][2])
        point = lowest[name]
        feet[side].append(point)
        if side in previous:
            bone, local = previous[side]
            moved = (matrices[bone] @ local)[:3] - feet[side][-2]
            slip[side].append(float(np.hypot(moved[0], moved[1])))
        previous[side] = (name, np.linalg.inv(matrices[name]) @ np.append(point, 1.0))


def stance_runs(stance):
    """[(first, end)] runs of frames with the same stance foot (stance: (n,) per frame)."""
    n = len(stance)
    runs, start = [], 0
    for f in range(1, n - 1):
        if stance[f] != stance[start]:
            runs.append((start, f))
            start = f
    runs.append((start, n - 1))
    return runs
