"""After a fall: when the body comes to rest, and how it lies (on its back, front or side).

Measured from the recorded simulation (physics.tracking.TrackingLog). The trunk's facing
direction is the cross product of the hips' line (right to left) and the trunk's up (pelvis to
chest): horizontal while standing, up when lying on the back, down when lying on the front.
"""

import numpy as np

from ..support import find_legs, upper_trunk
from ..tracking import FALL_HEIGHT_FRACTION

# The body is at rest once its pelvis and chest move slower than this, and turn slower than
# REST_TURN_RAD_S, for REST_TIME_S: a body that slides or rolls on is still falling.
REST_SPEED_MS = 0.15
REST_TURN_RAD_S = 0.5
REST_TIME_S = 0.5
# Facing more than this far above (below) the horizontal (sine of the angle): on the back
# (front); in between, on a side.
LYING_FACING_SINE = 0.5


def fallen_state(log, targets, fall_frame):
    """The report's ``fallen``: where the fallen body came to rest and how it lies, or None
    without a fall (or for a ragdoll without two legs and a spine).

    Args:
        log: the physics.tracking.TrackingLog of the run.
        targets: the many-frame TargetPose it tracked.
        fall_frame: the frame the report's fall was detected at, or None.

    Returns:
        {"rest_frame": frame the body came to rest while down (None if it got up or the run
        ended first), "down_frames": how many frames it stayed down, "lying": "back", "front"
        or "side" at rest (else where the pelvis was lowest), "facing_up": sine of the
        facing's angle above the horizontal, "pelvis_height_m": the pelvis's height then}.
    """
    layout = log.simulation.ragdoll.layout
    legs = find_legs(layout)
    trunk = upper_trunk(layout)
    if fall_frame is None or not legs or trunk == 0:
        return None
    root = log.simulation.ragdoll.root_qpos_adr
    down = log.qpos[:, root + 2] < FALL_HEIGHT_FRACTION * targets.root_pos[:, 2]
    start = int(np.flatnonzero(log.frames >= fall_frame)[0])
    stop = start
    while stop < len(down) and down[stop]:
        stop += 1
    window = np.arange(start, max(stop, start + 1))
    rest = _rest_index(log, window, trunk)
    index = rest if rest is not None else int(window[np.argmin(log.body_pos[window, 0, 2])])
    facing = trunk_facing(log, index, legs, trunk)
    lying = ("back" if facing[2] > LYING_FACING_SINE else
             "front" if facing[2] < -LYING_FACING_SINE else "side")
    return {"rest_frame": int(log.frames[rest]) if rest is not None else None,
            "down_frames": int(len(window)), "lying": lying, "facing_up": round(float(facing[2]), 4),
            "pelvis_height_m": round(float(log.body_pos[index, 0, 2]), 4)}


def trunk_facing(log, index, legs, trunk):
    """(3,) unit direction the trunk faces at frame ``index`` (of the log's frames)."""
    positions = log.body_pos[index]
    left, right = (positions[leg["thigh"]] for leg in legs)
    lateral = left - right
    up = positions[trunk] - positions[0]
    facing = np.cross(lateral, up)
    return facing / max(np.linalg.norm(facing), 1e-9)


def _rest_index(log, indices, trunk):
    """First of ``indices`` from which pelvis and chest stay still for REST_TIME_S, or None."""
    frame_dt = log.simulation.ragdoll.frame_dt_s
    needed = max(1, int(round(REST_TIME_S / frame_dt)))
    speed = np.linalg.norm(np.diff(log.body_pos[:, [0, trunk]], axis=0), axis=-1) / frame_dt
    root = log.simulation.ragdoll.root_dof_adr
    turn = np.linalg.norm(log.qvel[:, root + 3:root + 6], axis=-1)
    still = np.zeros(len(log.frames), dtype=bool)
    still[1:] = (speed.max(axis=1) < REST_SPEED_MS) & (turn[1:] < REST_TURN_RAD_S)
    run = 0
    for index in indices:
        run = run + 1 if still[index] else 0
        if run >= needed:
            return int(index - needed + 1)
    return None
