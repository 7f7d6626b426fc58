"""How physical the bake is: the external help it needed, how its feet met the ground and
how far its pelvis strayed from the animation's path.

Measured from the recorded simulation (physics.tracking.TrackingLog), whose body frames are
the physics rig's bone frames, over every frame in which the animation has a foot planted
(physics.feet.planted_feet): none is left out because the simulated foot was in the air.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from .. import config as cfg
from ..support import find_legs, sole_geoms
from ..targets import body_frames
from ..transforms import matrix_from_quat
from .feature import FootPlacementFeature
from .planted_feet import capsule_sole_points, horizontal_steps, planted_slips
from .planted_feet import planted_feet as detect_planted

# A simulated planted foot "floats" when its lowest sole point is this far above the surface.
FLOAT_HEIGHT_M = 0.01
# The bake warns when the animation stands this far above or below its floor: each cm of it
# costs the pin about 0.025 of the weight (the sample walk raised 5 cm: 0.10 -> 0.20).
FLOOR_GAP_WARNING_M = 0.02
# A foot is in stance when its lowest point is this close to the surface below it (m); a
# point far below the surface straight under it is a toe against a riser, not a stance.
STANCE_HEIGHT_M = 0.03


def feet_report(simulation, log, targets, report):
    """The feet's part of every character's report: ``foot_surface_error_m``,
    ``external_help``, ``feet`` and ``pelvis``, against the surfaces foot placement cast its
    rays on (the flat floor at z = 0 without it).

    Args:
        simulation: the physics.simulation.Simulation that was run.
        log: its physics.tracking.TrackingLog.
        targets: the many-frame TargetPose it tracked.
        report: the report so far (unused).
    """
    placement = simulation.feature(FootPlacementFeature)
    feet = placement.placer if placement is not None else None
    surface_below = feet.surface_below if feet is not None else None
    animated_world = (placement.unplaced_bodies(simulation, log.frames)
                      if placement is not None else None)
    planted = planted_feet(log, targets, surface_below, animated_world)
    return {"foot_surface_error_m": _foot_surface_error(simulation, log, feet),
            "external_help": external_help(log, planted.mask),
            "feet": feet_figures(log, planted, surface_below),
            "pelvis": pelvis_path(log, targets)}


@dataclass(frozen=True, eq=False)
class PlantedFeet:
    """The animation's planted feet (physics.feet.planted_feet on its sole points).

    Attributes:
        mask: (F, legs) whether each leg's foot is planted.
        legs: [{role: body index}] (support.find_legs, left first).
        animated_ankles: (F, legs, 3) the animation's foot bodies' origins (ankles), m.
        sole_geoms: per leg, the geom ids of its sole points (two points per geom).
        point_masks: per leg, (F, P) which sole point is planted.
        animated_points: per leg, (F, P, 3) the animation's sole points, m.
        animated_lowest: (F,) the animated body's lowest point (every capsule and heel)
            above the animation's floor, m.
    """

    mask: np.ndarray
    legs: list
    animated_ankles: np.ndarray
    sole_geoms: list = ()
    point_masks: list = ()
    animated_points: list = ()
    animated_lowest: np.ndarray = None


def planted_feet(log, targets, surface_below=None, animated_world=None):
    """The frames in which the animation has each foot planted (planted_feet.planted_feet).

    The sole points (the ends of a foot's and toe's capsules and its heel sphere) are taken
    from the animation before foot placement, ``animated_world`` (F, nb, 4, 4): the bodies'
    world frames, standing on the animation's floor z = 0
    (FootPlacementFeature.unplaced_bodies). Without it, from ``targets`` as stepped, above
    ``surface_below``.
    """
    ragdoll = log.simulation.ragdoll
    layout, model = ragdoll.layout, log.simulation.model
    legs = find_legs(layout)
    count = len(log.frames)
    if not legs:
        return PlantedFeet(np.zeros((count, 0), dtype=bool), legs, np.zeros((count, 0, 3)))
    if animated_world is None:
        rest_local = layout.rest_local()
        world = np.stack([body_frames(layout, rest_local, targets[index])
                          for index in range(count)])
    else:
        world = np.asarray(animated_world, float)
    body_of = {int(body_id): body for body, body_id in enumerate(ragdoll.body_ids)}
    points, heights, leg_geoms = [], [], []
    for leg in legs:
        geoms = [geom for role in ("foot", "toe") if role in leg
                 for geom in sole_geoms(ragdoll, leg[role])]
        sole = _posed_sole_points(model, world, body_of, geoms)
        points.append(sole)
        heights.append(_above_floor(sole, animated_world, surface_below))
        leg_geoms.append(geoms)
    mask, point_masks = detect_planted(points, heights, ragdoll.frame_dt_s)
    ankles = world[:, [leg["foot"] for leg in legs]][..., :3, 3]
    return PlantedFeet(mask, legs, ankles, leg_geoms, point_masks, points,
                       _lowest_body_points(ragdoll, model, world, body_of, animated_world,
                                           surface_below))


def _above_floor(points, animated_world, surface_below):
    """(...) heights of the animation's ``points`` (..., 3) above its floor: z = 0 for the
    animation before foot placement (``animated_world`` given), else ``surface_below``."""
    floor = 0.0 if animated_world is not None else _surface(points, surface_below)
    return points[..., 2] - floor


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
        planted: (F, legs), planted_feet(...).mask.
    """
    masses = log.simulation.model.body_mass[log.simulation.ragdoll.body_ids]
    weight = (masses.sum() + log.held_mass_kg) * cfg.GRAVITY_MS2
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


def feet_figures(log, planted, surface_below=None):
    """``feet`` of the report, from the simulated feet over the animation's planted frames.

    ``slip_cm_per_frame``: horizontal motion per frame of a planted foot's planted sole point
    (planted_feet.planted_slips: the ball a foot pivots or rolls on, its heel before that),
    over the foot-frames planted at that frame and the one before;
    ``animation_slip_cm_per_frame``: the animation's same points over the same foot-frames;
    ``ankle_slip_cm_per_frame``: the physics rig's foot bone heads over the foot-frames
    planted at that frame and the one before; ``net_slide_cm_max``: the largest displacement of a
    simulated sole point over one run of frames it is planted, beyond the animation's own
    displacement of that point (``animation_net_slide_cm_max``: the largest of those);
    ``animation_height_above_floor_cm``: how high the animation stands above its floor,
    measured with the ragdoll's own capsules: the animated body's lowest point at each frame
    with a foot planted (median, 10th and 90th percentiles; 0 where the animation stands on
    its floor, the height of the hover where it stands above it: the baked body stands on
    the floor, and the pin holds it up toward the animation);
    ``floating_share``: share of planted foot-frames whose lowest sole point is more than
    FLOAT_HEIGHT_M above the surface under it; ``frames_without_contact``: frames with a
    foot planted in the animation and no sole touching anything.

    Args:
        planted: PlantedFeet (planted_feet).
    """
    legs, mask = planted.legs, planted.mask
    if not legs:
        return None
    layout = log.simulation.ragdoll.layout
    ankles = log.body_pos[:, [leg["foot"] for leg in legs]]
    both = mask.copy()
    both[1:] &= mask[:-1]
    both[0] = False
    ankle_slips = horizontal_steps(ankles)[both] * 100.0
    slips, own, where = _point_slips(log, planted)
    slides, own_slides = _net_slides(log, planted)
    lowest = _lowest_sole_points(log, legs, layout)
    gap = lowest[..., 2] - _surface(lowest, surface_below)
    floating = gap[mask] > FLOAT_HEIGHT_M
    sole_any = log.sole_contact.any(axis=1)
    any_planted = mask.any(axis=1)
    worst = where[np.argmax(slips)] if slips.size else None
    return {
        "planted_foot_frames": int(mask.sum()),
        "slip_cm_per_frame": None if not slips.size else {
            "mean": float(slips.mean()), "p95": float(np.percentile(slips, 95)),
            "max": float(slips.max()), "max_frame": int(log.frames[worst[0]]),
            "max_foot": layout.names[legs[worst[1]]["foot"]]},
        "animation_slip_cm_per_frame": None if not own.size else {
            "mean": float(own.mean()), "p95": float(np.percentile(own, 95)),
            "max": float(own.max())},
        "ankle_slip_cm_per_frame": None if not ankle_slips.size else {
            "mean": float(ankle_slips.mean()), "max": float(ankle_slips.max())},
        "net_slide_cm_max": float(max(slides) * 100.0) if slides else 0.0,
        "animation_net_slide_cm_max": float(max(own_slides) * 100.0) if own_slides else 0.0,
        "animation_height_above_floor_cm": _height_above_floor(planted),
        "floating_share": float(floating.mean()) if floating.size else 0.0,
        "frames_without_contact": int((any_planted & ~sole_any).sum()),
        "feet": [layout.names[leg["foot"]] for leg in legs],
        "per_frame_gap_m": [[round(float(g), 4) for g in row] for row in gap],
        "per_frame_planted": mask.tolist(),
    }


def _height_above_floor(planted):
    """{median, p10, p90} cm of the animated body's lowest point above its floor over the
    frames with a foot planted (None without one)."""
    standing = planted.mask.any(axis=1)
    if planted.animated_lowest is None or not standing.any():
        return None
    p10, median, p90 = np.percentile(planted.animated_lowest[standing] * 100.0, [10, 50, 90])
    return {"median": float(median), "p10": float(p10), "p90": float(p90)}


def _lowest_body_points(ragdoll, model, world, body_of, animated_world, surface_below):
    """(F,) the lowest point of the ragdoll's capsules and heels posed at the bodies' world
    frames ``world`` (F, nb, 4, 4), above the animation's floor (``_above_floor``), m."""
    geoms = np.concatenate([np.asarray(ragdoll.geoms, dtype=int),
                            np.asarray(list(ragdoll.heel_geoms.values()), dtype=int)])
    points = _posed_sole_points(model, world, body_of, geoms)
    return _above_floor(points, animated_world, surface_below).min(axis=1)


def _posed_sole_points(model, world, body_of, geoms):
    """(F, 2G, 3) the lowest surface points under both ends of each of ``geoms`` (G,)
    (capsule_sole_points), their bodies posed at the world frames ``world`` (F, nb, 4, 4);
    ``body_of`` maps a MuJoCo body id to its index in ``world``."""
    frames = world[:, [body_of[int(model.geom_bodyid[geom])] for geom in geoms]]
    local_axes = np.stack([matrix_from_quat(model.geom_quat[geom])[:, 2] for geom in geoms])
    centres = (np.einsum("fgij,gj->fgi", frames[..., :3, :3], model.geom_pos[geoms])
               + frames[..., :3, 3])
    axes = np.einsum("fgij,gj->fgi", frames[..., :3, :3], local_axes)
    half = np.where(model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE,
                    model.geom_size[geoms, 1], 0.0)
    return capsule_sole_points(centres, axes, half, model.geom_size[geoms, 0])


def height_warnings(report):
    """A warning when the animation stands more than FLOOR_GAP_WARNING_M above or below its
    floor (``animation_height_above_floor_cm`` of the report's feet)."""
    height = ((report.get("feet") or {}).get("animation_height_above_floor_cm") or {})
    median = height.get("median")
    if median is None or abs(median) <= FLOOR_GAP_WARNING_M * 100.0:
        return []
    above = median > 0
    return [f"The animation stands {abs(median):.1f} cm {'above' if above else 'below'} its "
            "floor where it has a foot planted (its lowest point, median): the baked body "
            "stands on the floor, "
            f"{'held up toward the animation' if above else 'pulled down toward it'} by the "
            f"pin; move the armature {'down' if above else 'up'} by {abs(median):.1f} cm, or "
            "the floor to where its feet are"]


def _simulated_sole_points(log, geoms):
    """(F, P, 3) the simulated sole points of ``geoms`` (as PlantedFeet.animated_points)."""
    model, columns = log.simulation.model, list(log.simulation.ragdoll.foot_geoms)
    picked = [columns.index(geom) for geom in geoms]
    half = np.where(model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_CAPSULE,
                    model.geom_size[geoms, 1], 0.0)
    return capsule_sole_points(log.foot_pos[:, picked], log.foot_axis[:, picked], half,
                               model.geom_size[geoms, 0])


def _net_slides(log, planted):
    """([m], [m]) over each run of frames a sole point is planted, how far the simulated
    point moved beyond where the animation moved the same point, and how far the animation
    moved it."""
    slides, own = [], []
    for geoms, point_mask, animated in zip(planted.sole_geoms, planted.point_masks,
                                           planted.animated_points):
        points = _simulated_sole_points(log, geoms)
        for point in range(point_mask.shape[1]):
            for start, stop in _runs(point_mask[:, point]):
                moved = animated[stop - 1, point, :2] - animated[start, point, :2]
                slid = points[stop - 1, point, :2] - points[start, point, :2]
                slides.append(np.linalg.norm(slid - moved))
                own.append(np.linalg.norm(moved))
    return slides, own


def _point_slips(log, planted):
    """Slips (cm) of the planted sole points: (simulated (K,), animated (K,), (K, 2) frame
    index and leg of each), every leg's foot-frames (planted_feet.planted_slips)."""
    simulated, animated, where = [], [], []
    for leg, geoms in enumerate(planted.sole_geoms):
        points = _simulated_sole_points(log, geoms)
        frames, own, sim = planted_slips(planted.point_masks[leg], planted.animated_points[leg],
                                         points)
        simulated.append(sim)
        animated.append(own)
        where.append(np.stack([frames, np.full(len(frames), leg)], axis=1))
    if not simulated:
        return np.zeros(0), np.zeros(0), np.zeros((0, 2), dtype=int)
    return (np.concatenate(simulated) * 100.0, np.concatenate(animated) * 100.0,
            np.concatenate(where))


def pelvis_path(log, targets):
    """``pelvis`` of the report: the horizontal distance between the simulated and the
    animated pelvis (root body origin; the animation as stepped, as the features moved it), cm.

    ``drift_cm`` is the mean error over the last second minus that over the first (over the
    whole range's halves when it is shorter than two seconds).
    """
    error = np.linalg.norm(log.body_pos[:, 0, :2] - targets.root_pos[:, :2], axis=-1)
    return path_error_figures(error * 100.0, log.simulation.ragdoll.frame_dt_s)


def path_error_figures(error_cm, frame_dt_s):
    """{mean_error_cm, max_error_cm, max_frame_index, drift_cm, per_frame_error_cm} of a
    (F,) error, cm; the drift is the mean over the last second minus that over the first
    (the last and first halves when the range is shorter than two seconds)."""
    error = np.asarray(error_cm, float)
    window = max(1, min(int(round(1.0 / frame_dt_s)), len(error) // 2))
    return {
        "mean_error_cm": float(error.mean()),
        "max_error_cm": float(error.max()),
        "max_frame_index": int(np.argmax(error)),
        "drift_cm": float(error[-window:].mean() - error[:window].mean()),
        "per_frame_error_cm": [round(float(e), 3) for e in error],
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


def _foot_surface_error(simulation, log, feet):
    """{mean, max} distance (m) of stance feet from the surface under them."""
    geoms = simulation.ragdoll.foot_geoms
    if not len(geoms):
        return None
    model = simulation.model
    half_length, radius = model.geom_size[geoms, 1], model.geom_size[geoms, 0]
    errors = []
    for frame in range(len(log.frames)):
        axis = log.foot_axis[frame]
        ends = np.stack([log.foot_pos[frame] + axis * half_length[:, None],
                         log.foot_pos[frame] - axis * half_length[:, None]])
        lowest_end = ends[np.argmin(ends[..., 2], axis=0), np.arange(len(geoms))]
        surface = np.zeros(len(geoms))
        if feet is not None:
            for index, point in enumerate(lowest_end):
                height, _ = feet.surface_below(point)
                surface[index] = 0.0 if height is None else height
        gap = lowest_end[:, 2] - radius - surface
        stance = np.abs(gap) < STANCE_HEIGHT_M
        if stance.any():
            errors.append(float(np.abs(gap[stance]).min()))
    if not errors:
        return None
    return {"mean": float(np.mean(errors)), "max": float(np.max(errors))}
