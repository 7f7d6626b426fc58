"""Report fields about the world: hits, recovery, and how well feet met the surfaces."""

import numpy as np

# A foot is in stance when its lowest point is this close to the surface below it (m); a
# point far below the surface straight under it is a toe against a riser, not a stance.
STANCE_HEIGHT_M = 0.03
RECOVERED_ERROR_RAD = 0.1


def world_summary(simulation, log, targets, feet=None):
    """``impacts``, ``recovered_frame`` (the first frame the joints are within
    RECOVERED_ERROR_RAD of the animation after the last fall's recovery or get-up) and
    ``foot_surface_error_m`` for the report.

    Args:
        simulation: the physics.simulation.Simulation that was run.
        log: its physics.tracking.TrackingLog.
        targets: the many-frame TargetPose it tracked.
        feet: physics.foot_placement.FootPlacer (surfaces come from its ray casts), or None
            for the flat floor at z = 0.
    """
    balance = simulation.balance
    impacts = list(balance.impacts) if balance is not None else []
    joint_errors = log.joint_error_rad(targets)
    errors = (joint_errors.mean(axis=1) if joint_errors.shape[-1]
              else np.zeros(len(log.frames)))
    recovered = None
    breaks = [impact["frame"] for impact in impacts if impact["broke_balance"]]
    if breaks and not balance.settings.stay_down:
        settle = breaks[-1] + (balance.settings.limp_time_s + balance.settings.recovery_s) / (
            simulation.ragdoll.frame_dt_s)
        if balance.get_up is not None:
            # Recovered once standing again: lying still can match a lying pose's joints.
            stood = [event["standing_frame"] for event in balance.get_up.events
                     if event["standing_frame"] is not None]
            settle = stood[-1] if stood else np.inf
        later = np.flatnonzero((log.frames >= settle) & (errors < RECOVERED_ERROR_RAD))
        recovered = int(log.frames[later[0]]) if len(later) else None
    rejoin = balance.rejoin if balance is not None else None
    return {"impacts": impacts, "recovered_frame": recovered,
            "rejoin": list(rejoin.events) if rejoin is not None else [],
            "foot_surface_error_m": _foot_surface_error(simulation, log, feet),
            "deepest_penetration_m": float(log.deepest_contact_m.max())}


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
