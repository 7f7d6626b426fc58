"""Which frames of an animation have a foot planted, sturdy enough for motion capture.

A captured foot is never perfectly still: it pivots, rolls from heel to toe and jitters by
millimetres. So each of a foot's sole points (heel, ball, toe tip: the ends of its foot and
toe capsules and its heel sphere) is judged on its own, and the foot is planted while any of
them is. A point becomes planted when it is within PLANTED_HEIGHT_M of the lowest it gets
within WINDOW_S around the frame (so a foot on a step or one that sinks into a slope is
judged against its own ground) and moves less than PLANTED_SPEED_M_PER_FRAME horizontally;
it stays planted until it rises above RELEASE_HEIGHT_M of that lowest or moves faster than
RELEASE_SPEED_M_PER_FRAME (hysteresis, so jitter near a threshold does not flicker). A
point whose lowest in the window is more than AIRBORNE_HEIGHT_M above the lowest it gets in
the whole clip is in the air (a leg held up for longer than the window).
"""

import numpy as np

PLANTED_HEIGHT_M = 0.03
PLANTED_SPEED_M_PER_FRAME = 0.01
RELEASE_HEIGHT_M = 0.04
RELEASE_SPEED_M_PER_FRAME = 0.015
WINDOW_S = 1.0
AIRBORNE_HEIGHT_M = 0.10


def horizontal_steps(xy):
    """(F, ...) horizontal distance moved since the frame before (the first frame: the
    step after it) of points ``xy`` (F, ..., 2 or 3), m."""
    xy = np.asarray(xy, float)[..., :2]
    steps = np.zeros(xy.shape[:-1])
    if len(xy) > 1:
        steps[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=-1)
        steps[0] = steps[1]
    return steps


def window_minimum(values, window_frames):
    """(F, ...) lowest of ``values`` (F, ...) within ``window_frames`` centred on each frame."""
    values = np.asarray(values, float)
    half = max(int(window_frames) // 2, 0)
    padded = np.concatenate([np.full((half,) + values.shape[1:], np.inf), values,
                             np.full((half,) + values.shape[1:], np.inf)])
    views = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1, axis=0)
    return views.min(axis=-1)


def planted_points(heights_m, xy_m, frame_dt_s):
    """(F, P) whether each sole point is planted at each frame.

    Args:
        heights_m: (F, P) each point's height above the ground under it, m.
        xy_m: (F, P, 2) horizontal positions of the points, m.
        frame_dt_s: the animation's frame duration, s (sets the window's length in frames).
    """
    heights = np.asarray(heights_m, float)
    count = len(heights)
    planted = np.zeros(heights.shape, dtype=bool)
    if not count:
        return planted
    window = max(int(round(WINDOW_S / frame_dt_s)), 1)
    lowest = window_minimum(heights, window)
    above = heights - lowest
    grounded = lowest <= heights.min(axis=0) + AIRBORNE_HEIGHT_M
    speed = horizontal_steps(xy_m)
    enter = grounded & (above <= PLANTED_HEIGHT_M) & (speed < PLANTED_SPEED_M_PER_FRAME)
    stay = grounded & (above <= RELEASE_HEIGHT_M) & (speed < RELEASE_SPEED_M_PER_FRAME)
    state = np.zeros(heights.shape[1:], dtype=bool)
    for frame in range(count):
        state = np.where(state, stay[frame], enter[frame])
        planted[frame] = state
    return planted


def capsule_sole_points(centres, axes, half_lengths, radii):
    """(F, P, 3) the lowest surface point under each end of each geom, m.

    Args:
        centres, axes: (F, G, 3) world centre and unit axis of each geom (a capsule's axis;
            anything for a sphere).
        half_lengths: (G,) capsule half-lengths, 0 for spheres. radii: (G,).

    Returns:
        Points ordered geom by geom, its + end then its - end (a sphere's twice).
    """
    centres, axes = np.asarray(centres, float), np.asarray(axes, float)
    half = np.asarray(half_lengths, float)[None, :, None]
    ends = np.stack([centres + half * axes, centres - half * axes], axis=2)
    ends[..., 2] -= np.asarray(radii, float)[None, :, None]
    return ends.reshape(len(centres), -1, 3)


def planted_feet(points_by_foot, heights_by_foot, frame_dt_s):
    """Planted frames of every foot, and which of its points is planted.

    Args:
        points_by_foot: list per foot of (F, P, 3) sole points (capsule_sole_points), m.
        heights_by_foot: list per foot of (F, P) heights of those points above the ground, m.
        frame_dt_s: frame duration, s.

    Returns:
        (planted (F, feet) bool, point_masks: list per foot of (F, P) bool).
    """
    masks = [planted_points(heights, points[..., :2], frame_dt_s)
             for points, heights in zip(points_by_foot, heights_by_foot)]
    count = len(masks[0]) if masks else 0
    planted = np.stack([mask.any(axis=1) for mask in masks], axis=1) if masks \
        else np.zeros((count, 0), dtype=bool)
    return planted, masks



def planted_slips(point_mask, animated_points, simulated_points):
    """Per planted foot-frame, how far the planted point moved since the frame before, in the
    animation and in the simulation, m.

    A foot-frame counts when one of its points is planted at it and at the frame before; the
    point taken is the one of those the animation moved least (the heel of a foot rolling
    onto its toes is left out once it lifts; the ball a foot pivots on is taken).

    Args:
        point_mask: (F, P) planted points of one foot (planted_feet's point_masks entry).
        animated_points, simulated_points: (F, P, 3) the same body-fixed points, m.

    Returns:
        (frames (K,) int, animated (K,), simulated (K,)).
    """
    both = np.zeros_like(point_mask)
    both[1:] = point_mask[1:] & point_mask[:-1]
    frames = np.flatnonzero(both.any(axis=1))
    if not len(frames):
        return frames, np.zeros(0), np.zeros(0)
    animated_step = horizontal_steps(animated_points)[frames]
    simulated_step = horizontal_steps(simulated_points)[frames]
    chosen = np.argmin(np.where(both[frames], animated_step, np.inf), axis=1)
    rows = np.arange(len(frames))
    return frames, animated_step[rows, chosen], simulated_step[rows, chosen]
