"""How physical the bake is: the external help it needed, and how its feet met the ground.

Measured from the recorded simulation (physics.tracking.TrackingLog), whose body frames are
the physics rig's bone frames, over every frame in which the animation has a foot planted:
none is left out because the simulated foot was in the air.
"""

import numpy as np

from . import config as cfg
from .support import find_legs, sole_geoms

# A foot of the animation is planted while its centre of mass moves less than this per frame
# horizontally and is within PLANTED_HEIGHT_M of the lowest it gets above the surface under it.
PLANTED_SPEED_M_PER_FRAME = 0.005
PLANTED_HEIGHT_M = 0.03
# A simulated planted foot "floats" when its lowest sole point is this far above the surface.
FLOAT_HEIGHT_M = 0.01


def planted_feet(log, targets, surface_below=None, animated_heights=None):
    """(F, legs) whether each leg's foot is planted in the animation, and the legs
    ([{role: body}], left first).

    A foot is planted while its target (as stepped: after foot placement and any rejoin)
    moves less than PLANTED_SPEED_M_PER_FRAME horizontally and the animation's own foot is
    within PLANTED_HEIGHT_M of the lowest it gets. That height is ``animated_heights``
    (F, legs): each foot's centre of mass above the animation's floor before foot placement,
    m (FootPlacementFeature.animated_foot_heights). Without it, the targets' height over
    ``surface_below`` is used. Foot placement lifts a foot whose toes are over a higher
    step by a clearance, so the placed height would miss planted frames on stairs.
    """
    legs = find_legs(log.simulation.ragdoll.layout)
    count = len(log.frames)
    if not legs:
        return np.zeros((count, 0), dtype=bool), legs
    feet = targets.com_pos[:, [leg["foot"] for leg in legs]]
    if animated_heights is None:
        height = feet[..., 2] - _surface(feet, surface_below)
    else:
        height = np.asarray(animated_heights, dtype=float)
    speed = np.zeros(feet.shape[:2])
    speed[1:] = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    speed[0] = speed[1] if count > 1 else 0.0
    low = height <= height.min(axis=0) + PLANTED_HEIGHT_M
    return (speed < PLANTED_SPEED_M_PER_FRAME) & low, legs


def _surface(points, surface_below):
    """(...) height of the surface under each point (..., 3); the floor z = 0 without one."""
    if surface_below is None:
        return np.zeros(points.shape[:-1])
    flat = points.reshape(-1, 3)
    heights = [surface_below(point)[0] for point in flat]
    return np.array([0.0 if h is None else h for h in heights]).reshape(points.shape[:-1])


def external_help(log, planted):
    """``external_help`` of the report: the root pin's force and torque against the weight,
    and the share of the weight the ground carried while the animation had a foot planted,
    over the stepped frames (the first frame is the reset pose, before any control).

    Args:
        log: the TrackingLog.
        planted: (F, legs) from planted_feet.
    """
    masses = log.simulation.model.body_mass[log.simulation.ragdoll.body_ids]
    weight = (masses.sum() + log.load_carried_kg) * cfg.GRAVITY_MS2
    stepped = slice(1, None) if len(weight) > 1 else slice(None)
    force = (np.linalg.norm(log.external_force_n, axis=-1) / weight)[stepped]
    torque = np.linalg.norm(log.external_torque_nm, axis=-1)[stepped]
    ground = (log.ground_force_n / weight)[stepped]
    frames = log.frames[stepped]
    any_planted = (planted.any(axis=1) if planted.size
                   else np.zeros(len(log.frames), dtype=bool))[stepped]
    return {
        "mean_fraction_of_weight": float(force.mean()),
        "max_fraction_of_weight": float(force.max()),
        "max_frame": int(frames[np.argmax(force)]),
        "mean_torque_nm": float(torque.mean()),
        "ground_share_planted": float(ground[any_planted].mean()) if any_planted.any()
        else None,
        "planted_frames": int(any_planted.sum()),
    }


def feet_figures(log, planted, legs, surface_below=None):
    """``feet`` of the report, from the simulated feet over the animation's planted frames.

    ``slip_cm_per_frame``: horizontal motion of a planted foot's ankle (the physics rig's
    foot bone head) per frame; ``net_slide_cm_max``: its largest displacement over one
    stance; ``floating_share``: share of planted foot-frames whose lowest sole point is more
    than FLOAT_HEIGHT_M above the surface under it; ``frames_without_contact``: frames with a
    foot planted in the animation and no sole touching anything.
    """
    if not legs:
        return None
    layout = log.simulation.ragdoll.layout
    ankles = log.body_pos[:, [leg["foot"] for leg in legs]]
    step = np.zeros(ankles.shape[:2])
    step[1:] = np.linalg.norm(np.diff(ankles[..., :2], axis=0), axis=-1)
    both = planted.copy()
    both[1:] &= planted[:-1]
    both[0] = False
    slips = step[both] * 100.0
    slides = []
    for leg in range(len(legs)):
        for start, stop in _runs(planted[:, leg]):
            slides.append(np.linalg.norm(ankles[stop - 1, leg, :2] - ankles[start, leg, :2]))
    lowest = _lowest_sole_points(log, legs, layout)
    gap = lowest[..., 2] - _surface(lowest, surface_below)
    floating = gap[planted] > FLOAT_HEIGHT_M
    sole_any = log.sole_contact.any(axis=1)
    any_planted = planted.any(axis=1)
    worst = np.argwhere(both)[np.argmax(slips)] if slips.size else None
    return {
        "planted_foot_frames": int(planted.sum()),
        "slip_cm_per_frame": None if not slips.size else {
            "mean": float(slips.mean()), "p95": float(np.percentile(slips, 95)),
            "max": float(slips.max()), "max_frame": int(log.frames[worst[0]]),
            "max_foot": layout.names[legs[worst[1]]["foot"]]},
        "net_slide_cm_max": float(max(slides) * 100.0) if slides else 0.0,
        "floating_share": float(floating.mean()) if floating.size else 0.0,
        "frames_without_contact": int((any_planted & ~sole_any).sum()),
        "feet": [layout.names[leg["foot"]] for leg in legs],
        "per_frame_gap_m": [[round(float(g), 4) for g in row] for row in gap],
        "per_frame_planted": planted.tolist(),
    }


def _runs(mask):
    """[(start, stop)] of the runs of True in a (F,) mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _lowest_sole_points(log, legs, layout):
    """(F, legs, 3) lowest point of each leg's foot and toe capsule surfaces."""
    model, feet = log.simulation.model, list(log.simulation.ragdoll.foot_geoms)
    half_length, radius = model.geom_size[:, 1], model.geom_size[:, 0]
    points = np.empty((len(log.frames), len(legs), 3))
    for leg_index, leg in enumerate(legs):
        candidates = []
        for role in ("foot", "toe"):
            for geom in (sole_geoms(log.simulation.ragdoll, leg[role]) if role in leg else ()):
                column = feet.index(geom)
                axis, centre = log.foot_axis[:, column], log.foot_pos[:, column]
                for sign in (1.0, -1.0):
                    end = centre + sign * half_length[geom] * axis
                    candidates.append(end - np.array([0.0, 0.0, radius[geom]]))
        stacked = np.stack(candidates, axis=1)
        lowest = np.argmin(stacked[..., 2], axis=1)
        points[:, leg_index] = stacked[np.arange(len(stacked)), lowest]
    return points
