"""The load as a feature: its hooks into the model and the Simulation, and its recorder."""

from dataclasses import replace

import numpy as np

from ..features import Feature, Recorder
from ..support import find_legs
from ..transforms import rigid
from .grip import LevelGrip
from .hold import GRAB_INPUT, HELD_HAND_DAMPING, HELD_HAND_GAIN, LOAD_BODY, Hold, add_load
from .posture import DEFAULT_POSTURE, Posture


class LoadFeature(Feature):
    """A load the hands grab and carry, and the posture that keeps body and load balanced.

    Args:
        load: physics.load.hold.LoadSpec.
        posture_method: one of physics.load.posture.POSTURE_METHODS.
    """

    interactive = True

    def __init__(self, load, posture_method=DEFAULT_POSTURE):
        self.load, self.posture_method = load, posture_method
        self.hold = self.posture = self.grip = None
        self._grip_watcher = None

    def add_to_spec(self, spec, layout, prefix, context):
        hands = [name for name, role in zip(layout.names, layout.roles) if role == "hand"]
        add_load(spec, self.load, hands, prefix)
        for name, role in zip(layout.names, layout.roles):
            if role in ("hand", "forearm"):
                spec.add_exclude(bodyname1=prefix + name, bodyname2=prefix + LOAD_BODY)

    def attach(self, simulation):
        self.hold = Hold(simulation, self.load)
        self.posture = Posture(simulation, self.hold, self.posture_method)
        self.grip = LevelGrip(simulation, self.hold)

    def scale_gains(self, simulation, gain, damping):
        """The held hands' joints give (HELD_HAND_GAIN, HELD_HAND_DAMPING of their gains)."""
        if self.hold is not None and self.hold.held:
            hands = np.asarray(self.hold.hand_indices, dtype=int) - 1
            gain[hands] *= HELD_HAND_GAIN
            damping[hands] *= HELD_HAND_DAMPING

    def set_mass(self, simulation, mass_kg):
        """Change the load's mass (and inertia in proportion) without rebuilding the model."""
        model, body = simulation.model, self.hold.body
        scale = mass_kg / model.body_mass[body]
        model.body_mass[body] = mass_kg
        model.body_inertia[body] *= scale
        self.hold.load = replace(self.hold.load, mass_kg=mass_kg)

    def pose(self, simulation):
        """(4, 4) rigid world pose of the load body (after attach)."""
        data, body = simulation.data, self.hold.body
        return rigid(data.xmat[body].reshape(3, 3), data.xpos[body])

    def before_frame(self, simulation, target, next_target, inputs):
        was_held = self.hold.held
        self.hold.update(simulation.frame, bool(inputs.get(GRAB_INPUT, False)))
        if self.hold.held != was_held:
            simulation.apply_gains(simulation.config, keep_base=True)
        self.posture.update()
        self._grip_watcher = self.grip.watcher(target)
        return self.posture.apply(target), self.posture.apply(next_target)

    def substep_watcher(self, simulation):
        return self._grip_watcher

    def recorder(self, simulation, frames):
        return LoadRecorder(self, simulation, frames)

    def warnings(self, simulation, frames, report):
        carry = report.get("load")
        if carry is not None and carry["grab_frames"] and not carry["held_frames"]:
            return [f"The hands never reached the load '{carry['object']}' while grab was "
                    "on: it was not lifted"]
        return []


class LoadRecorder(Recorder):
    """The load's pose, whether it is held, and the posture's measures, frame by frame."""

    name = "load"

    def __init__(self, feature, simulation, frames):
        self.feature, self.simulation, self.frames = feature, simulation, frames
        count = len(frames)
        self.load_pose = np.empty((count, 4, 4))
        self.held = np.zeros(count, dtype=bool)
        self.lean = np.zeros(count)
        self.support = np.zeros(count)
        self.carried = np.zeros(count, dtype=bool)
        self.knee_flexion = np.zeros((count, 2))
        self.pelvis_shift = np.zeros(count)
        self.tilt = np.zeros(count)
        self.hand_gap = np.zeros(count)
        self._grab_up = None
        posture = feature.posture
        self.trunk_body = posture.chest if posture.chest is not None else posture.spine
        layout = simulation.ragdoll.layout
        self.trunk_bone = layout.bones[self.trunk_body] if self.trunk_body is not None else None
        self.legs = find_legs(layout)

    def record(self, index, world):
        simulation, hold, posture = self.simulation, self.feature.hold, self.feature.posture
        self.load_pose[index] = self.feature.pose(simulation)
        self.held[index] = hold.held
        self._record_carry(index, world)
        if index and hold.held and self.trunk_bone is not None:
            self.support[index] = posture.support_distance_m()
            if posture.direction is not None:
                simulated_up = simulation.body_world()[self.trunk_body, :3, 1]
                animated_up = world[index, self.trunk_bone, :3, 1]
                self.lean[index] = float(np.dot(animated_up - simulated_up, posture.direction))

    def _record_carry(self, index, world):
        """While the hands carry the whole load: each knee's extra flexion over the
        animation's (rad), the pelvis's shift from the animation's along the facing
        direction (m, negative is back), the load's tilt since the grab (rad) and the
        largest gap between a hand and the load (m)."""
        simulation, hold = self.simulation, self.feature.hold
        if not hold.held:
            self._grab_up = None
            return
        rotation = self.load_pose[index, :3, :3]
        if self._grab_up is None:
            self._grab_up = rotation.T @ np.array([0.0, 0.0, 1.0])
        self.tilt[index] = np.arccos(np.clip((rotation @ self._grab_up)[2], -1.0, 1.0))
        self.carried[index] = hold.carried_share >= 1.0
        layout, bodies = simulation.ragdoll.layout, simulation.body_world()
        for leg_index, leg in enumerate(self.legs):
            chain = [leg[role] for role in ("thigh", "shin", "foot")]
            simulated = _flexion(*(bodies[body, :3, 3] for body in chain))
            animated = _flexion(*(world[index, layout.bones[body], :3, 3] for body in chain))
            self.knee_flexion[index, leg_index] = simulated - animated
        facing = simulation.facing_xy()
        facing = facing / max(np.linalg.norm(facing), 1e-9)
        shift = bodies[0, :2, 3] - world[index, layout.bones[0], :2, 3]
        self.pelvis_shift[index] = float(shift @ facing)
        reach = 4.0 * hold.load.grab_distance_m  # hand_distance_m's farthest measure
        self.hand_gap[index] = min(max(hold.hand_distance_m(), 0.0), reach)

    def report(self, inputs):
        grabs = np.asarray(inputs.get(GRAB_INPUT, np.zeros(len(self.frames), dtype=bool)),
                           dtype=bool)
        hold, posture, held = self.feature.hold, self.feature.posture, self.held
        drops = [event for event in hold.events if event[0] == "dropped"]
        grab_frames = self.frames[grabs]
        lean, support = self.lean[held], self.support[held]
        return {
            "object": hold.load.name,
            "mass_kg": float(hold.load.mass_kg),
            "posture": posture.method,
            "grab_frames": ([int(grab_frames[0]), int(grab_frames[-1])]
                            if len(grab_frames) else None),
            "held_frames": int(held.sum()),
            "dropped": bool(drops),
            "drop_frame": int(drops[0][1]) if drops else None,
            "events": [{"event": kind, "frame": int(frame), "force_n": round(float(force), 1)}
                       for kind, frame, force in hold.events],
            "mean_trunk_lean_rad": float(lean.mean()) if held.any() else 0.0,
            "com_support_distance_m": {
                "mean": float(support.mean()) if held.any() else 0.0,
                "max": float(support.max()) if held.any() else 0.0},
            "com_in_support_fraction": float(np.mean(support == 0.0)) if held.any() else 0.0,
            "carry": self._carry_report(),
            "load_pose": self.load_pose,
        }

    def _carry_report(self):
        """The carry's measures (see _record_carry) over the frames the whole load is carried."""
        carried = self.carried
        if not carried.any():
            return None
        return {
            "frames": int(carried.sum()),
            "mean_extra_knee_flexion_rad": float(self.knee_flexion[carried].mean()),
            "mean_pelvis_shift_m": float(self.pelvis_shift[carried].mean()),
            "max_tilt_rad": float(self.tilt[carried].max()),
            "max_hand_gap_m": float(self.hand_gap[carried].max()),
        }


def _flexion(hip, knee, ankle):
    """Angle (rad) between the thigh (hip to knee) and the shin (knee to ankle): 0 straight."""
    thigh, shin = knee - hip, ankle - knee
    cosine = thigh @ shin / max(np.linalg.norm(thigh) * np.linalg.norm(shin), 1e-12)
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))
