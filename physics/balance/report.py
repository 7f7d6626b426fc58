"""The balance's part of every character's report: the hits, the recovery, the rejoins and
how the fallen body lies (with or without the weak balance: then no hits)."""

import numpy as np

from .fallen import fallen_state
from .feature import BalanceFeature

# A character counts as recovered once its mean joint error is below this (rad).
RECOVERED_ERROR_RAD = 0.1


def balance_report(simulation, log, targets, report):
    """``impacts``, ``recovered_frame`` (the first frame the joints are within
    RECOVERED_ERROR_RAD of the animation after the last fall's recovery or get-up),
    ``rejoin`` and ``fallen`` (physics.balance.fallen) of the report.

    Args:
        simulation: the physics.simulation.Simulation that was run.
        log: its physics.tracking.TrackingLog.
        targets: the many-frame TargetPose it tracked (moved by its rejoins).
        report: the report so far (its ``fall_frame``).
    """
    feature = simulation.feature(BalanceFeature)
    balance = feature.balance if feature is not None else None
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
            "fallen": fallen_state(log, targets, report["fall_frame"])}
