"""Get up after a fall through the limbs, then carry on with the animation from where it stands.

Once a fallen humanoid has lain still (physics.balance.fallen's rest criteria) for the get-up delay,
the weak balance hands its targets to a get-up motion (physics.balance.get_up_motions) chosen by how
it lies: on its front, or on its back (a side counts as the nearer of the two). The motion
starts from the pose the body lies in, is turned to the way it lies and placed where it lies,
and its strengths rise from limp to full over its first key, so the limbs push the body up.
The root pin's share stays at the assist the whole time, whatever the contacts: the
lost-contact share (physics.support) that would carry a body whose feet left the ground does
not apply, so the pin cannot hoist the body; the limbs must. The poses are kept over the
pelvis, so the pin never pulls the body along the ground either. (The pelvis's orientation
servo keeps its turn assist, as while walking.) When the pelvis is back at standing height the
animation is moved to where the feet stand and the way the hips face (physics.balance.rejoin) and the
targets blend back into it. A get-up that does not bring the pelvis up within GIVE_UP_S of
its end (an obstacle over the body) leaves the character down, limp, with a warning.
"""

from dataclasses import dataclass

import numpy as np

from .fallen import LYING_FACING_SINE, REST_SPEED_MS, REST_TIME_S, REST_TURN_RAD_S
from .get_up_motions import GET_UP_MOTIONS, GetUpPoser, level_frame
from ..settings import Setting, by_name, switch
from ..support import find_legs
from ..targets import TargetPose, target_from_bodies
from ..transforms import matrix_from_quat, quat_from_matrix, quat_nlerp, rigid

GET_UP_SETTINGS = (
    Setting("get_up_delay_s", 0.25, 0.0, 30.0, "s", "Get-Up Delay",
            "How long the fallen character lies still before it starts to get up",
            source="project default: a beat of stillness, as PuppetMaster's get-up delay",
            soft_maximum=5.0),
    Setting("get_up_speed", 1.0, 0.25, 4.0, "factor", "Get-Up Speed",
            "Speed of the get-up motion (1 = as written: about 3 s from the front, 3.7 s from the back)",
            source="the built-in motions' timing (physics/balance/get_up_motions.py)"),
    Setting("blend_back_s", 0.5, 0.0, 10.0, "s", "Blend Back",
            "Time over which the targets blend from the get-up back into the animation",
            source="project default", soft_maximum=3.0),
)
GET_UP_SETTINGS_BY_NAME = by_name(GET_UP_SETTINGS)
GET_UP_ENABLED = True
GET_UP_SETTING = switch("get_up", GET_UP_ENABLED, "Get Up",
                        "After a fall a humanoid gets up through a get-up motion done by its "
                        "limbs (off: it recovers where it lies, lifted by the root pin)",
                        source="on: the ball-hit sample's get-up (docs/get_up_sheet.png)")
BUILT_IN = "built-in"
# Standing again: the pelvis at least this share of its standing height above the ground.
STANDING_HEIGHT_FRACTION = 0.9
# A get-up not standing this long after its motion ended has failed, and so has one knocked
# down this many times in a row (something in the way hits it each time it rises).
GIVE_UP_S = 1.5
MAX_ATTEMPTS = 2
# A built-in segment takes at least as long as its pelvis target needs to rise at no more
# than TARGET_RISE_MS at its fastest (a smoothstep's peak speed is 1.5 times its mean), so a
# rig with long legs or arms gets up no faster than the test humanoid.
TARGET_RISE_MS = 1.0
SMOOTHSTEP_PEAK = 1.5
# An artist's get-up starts with a blend from the pose the body lies in to the action's first
# frame, over this long (s, at speed 1); the strengths rise over at least STRENGTH_RISE_S.
CLIP_BLEND_IN_S = 0.3
STRENGTH_RISE_S = 0.5
# The animation walks on while the body stands up and blends back, so it starts a step behind
# its moved animation: this long after the blend the animation is shifted onto the pelvis again.
CATCH_UP_S = 1.0
# Longest the body may lie before it gets up even if it never lies quite still (s after the
# limp time): a body that rocks on a slope must still try.
MAX_WAIT_S = 3.0


@dataclass(frozen=True, eq=False)
class GetUpClip:
    """An artist's get-up action, sampled.

    Attributes:
        name: the action's name (the report's ``source``).
        bone_world: (F, n, 4, 4) world frames of every skeleton bone's body at each frame of
            the action, at the animation's frame rate (as the animation's frames are read):
            where the action puts the character does not matter, only its first frame's
            heading and height over its lowest point.
    """

    name: str
    bone_world: np.ndarray


@dataclass(frozen=True)
class GetUpSettings:
    """Get-up settings: on/off, delay (s), speed factor, blend-back time (s), and
    the artist's get-up from the back and from the front (GetUpClip), built-in where None."""

    enabled: bool = GET_UP_ENABLED
    get_up_delay_s: float = GET_UP_SETTINGS_BY_NAME["get_up_delay_s"].default
    get_up_speed: float = GET_UP_SETTINGS_BY_NAME["get_up_speed"].default
    blend_back_s: float = GET_UP_SETTINGS_BY_NAME["blend_back_s"].default
    back_clip: GetUpClip = None
    front_clip: GetUpClip = None

    def __post_init__(self):
        for setting in GET_UP_SETTINGS:
            setting.check(getattr(self, setting.name))


def _nlerp_frames(a, b, fraction):
    """Blend of body world frames (nb, 4, 4): rotations by normalised quaternion blend."""
    quat = quat_nlerp(quat_from_matrix(a[:, :3, :3]), quat_from_matrix(b[:, :3, :3]), fraction)
    return rigid(matrix_from_quat(quat), a[:, :3, 3] + fraction * (b[:, :3, 3] - a[:, :3, 3]))


def _smooth(fraction):
    fraction = min(max(fraction, 0.0), 1.0)
    return fraction * fraction * (3.0 - 2.0 * fraction)


class GetUp:
    """The get-ups of one character (see the module docstring).

    Args:
        simulation: physics.simulation.Simulation of a humanoid.
        balance: its physics.balance.weak_balance.WeakBalance (whose limp phase this takes
            over).
        settings: GetUpSettings.

    Attributes:
        events: the report's ``get_up`` list, one entry per get-up started.
        warnings: what went wrong, for the report.
    """

    def __init__(self, simulation, balance, settings):
        self.simulation, self.balance, self.settings = simulation, balance, settings
        layout = simulation.ragdoll.layout
        self.poser = GetUpPoser(layout, layout.radii_m)
        self.legs = find_legs(layout)
        self.trunk = self.poser.trunk_body
        neutral = layout.skeleton.rest_world[layout.bones]
        feet = [leg["foot"] for leg in self.legs]
        self.standing_height_m = float(neutral[0, 2, 3] - (
            neutral[feet, 2, 3].mean() - layout.radii_m[feet].mean()))
        self.events, self.warnings = [], []
        self.state = "up"
        self._attempts = 0
        self._still_s = 0.0
        self._last = None
        self._plan = None
        self._catch_up_at = None
        self._started_s = self._fall_frame = self._rest_frame = None
        self._help = []

    # --- the balance's schedule ----------------------------------------------------------

    def fell(self, frame):
        """The balance broke at ``frame``: lie limp and wait for rest (a get-up knocked down
        MAX_ATTEMPTS times in a row has failed: the character stays down)."""
        if self.state == "failed":
            return
        if self.state in ("up", "blending"):
            self._fall_frame = int(frame)
            self._attempts = 0
        self._rest_frame = None
        self._still_s = 0.0
        self._catch_up_at = None
        self.simulation.set_help_limit(None)
        was_rising = self.state == "rising"
        self.state = "down"
        if was_rising:
            self._close_event(failed=True)
            self._attempts += 1
            if self._attempts >= MAX_ATTEMPTS:
                self._fail(frame)

    def strengths(self, now, limp_until):
        """(strength, pin, support) fractions while the balance is limp, or None once the
        get-up is done (the balance then returns to full strength)."""
        limp = self.balance.settings.limp_fraction
        if self.state in ("down", "failed"):
            return limp, 0.0, 0.0
        if self.state == "rising":
            ramp = _smooth((now - self._started_s) / self._plan["rise_s"])
            return limp + (1.0 - limp) * ramp, 1.0, 1.0
        return None

    # --- frame by frame ------------------------------------------------------------------

    def after_frame(self, now, frame, frame_dt):
        """Watch the body: rest while down, standing while rising, help while rising."""
        simulation = self.simulation
        data, ids = simulation.data, simulation.ragdoll.body_ids
        points = data.xpos[ids[[0, self.trunk]]].copy()
        speed = (np.inf if self._last is None else
                 float(np.linalg.norm(points - self._last, axis=1).max()) / frame_dt)
        self._last = points
        root = simulation.ragdoll.root_dof_adr
        turn = float(np.linalg.norm(data.qvel[root + 3:root + 6]))
        if self.state == "down" and now >= self.balance.limp_until_s:
            still = speed < REST_SPEED_MS and turn < REST_TURN_RAD_S
            self._still_s = self._still_s + frame_dt if still else 0.0
            if self._rest_frame is None and self._still_s >= REST_TIME_S:
                self._rest_frame = int(frame) - int(round(REST_TIME_S / frame_dt)) + 1
            waited = now - self.balance.limp_until_s
            if (self._still_s >= REST_TIME_S + self.settings.get_up_delay_s
                    or waited >= MAX_WAIT_S + self.settings.get_up_delay_s):
                self._start(now, frame)
        elif self.state == "rising":
            self._help.append(self._help_fraction())
            ground = self._plan["ground_z"]
            standing = data.xpos[ids[0], 2] - ground >= (STANDING_HEIGHT_FRACTION
                                                         * self.standing_height_m)
            end = self._started_s + self._plan["times"][-1]
            if standing and now >= end - 0.5 * (self._plan["times"][-1] - self._plan["times"][-2]):
                self._stand(now, frame)
            elif now > end + GIVE_UP_S:
                self._fail(frame)

    def _help_fraction(self):
        data, root = self.simulation.data, self.simulation.ragdoll.root_dof_adr
        force = data.qfrc_actuator[root:root + 3] + data.qfrc_damper[root:root + 3]
        weight = self.simulation.ragdoll.layout.subtree_mass_kg[0] * 9.81
        return float(np.linalg.norm(force)) / weight

    def _lying(self):
        """'back', 'front' or 'side' from the trunk's facing (as physics.balance.fallen measures it)."""
        bodies = self.simulation.body_world()
        left, right = (bodies[leg["thigh"], :3, 3] for leg in self.legs)
        up = bodies[self.trunk, :3, 3] - bodies[0, :3, 3]
        facing = np.cross(left - right, up)
        facing /= max(np.linalg.norm(facing), 1e-9)
        lying = ("back" if facing[2] > LYING_FACING_SINE else
                 "front" if facing[2] < -LYING_FACING_SINE else "side")
        return lying, facing, up

    def _start(self, now, frame):
        simulation = self.simulation
        lying, facing, up = self._lying()
        motion = "back" if facing[2] >= 0.0 else "front"
        # The get-up frame's forward: where the head points (front), the feet point (back).
        forward = up if motion == "front" else -up
        forward = np.array([forward[0], forward[1], 0.0])
        if np.linalg.norm(forward) < 1e-6:
            forward = np.append(simulation.facing_xy(), 0.0)
        frame_world = level_frame(forward, [0.0, 0.0, 1.0])
        bodies = simulation.body_world()
        radii = simulation.ragdoll.layout.radii_m
        ground_z = float(np.min(simulation.data.xipos[simulation.ragdoll.body_ids, 2] - radii))
        ground_z = max(ground_z - 0.02, float(np.min(bodies[:, 2, 3] - radii)))
        root_xy = bodies[0, :2, 3]
        clip = self.settings.back_clip if motion == "back" else self.settings.front_clip
        speed = self.settings.get_up_speed
        if clip is None:
            poses, times = [bodies], [0.0]
            keys = GET_UP_MOTIONS[motion]
            for (before_s, _, _), (time_s, key, turn) in zip(keys, keys[1:]):
                cosine, sine = np.cos(turn), np.sin(turn)
                turned = np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])
                poses.append(self.poser.pose(key, turned @ frame_world, ground_z, root_xy))
                rise = max(poses[-1][0, 2, 3] - poses[-2][0, 2, 3], 0.0)
                times.append(times[-1] + max((time_s - before_s) / speed,
                                             SMOOTHSTEP_PEAK * rise / TARGET_RISE_MS))
        else:
            placed = self._place_clip(clip, motion, frame_world, ground_z, root_xy)
            frame_dt = simulation.ragdoll.frame_dt_s
            poses = [bodies] + list(placed)
            times = [0.0] + [(CLIP_BLEND_IN_S + index * frame_dt) / speed
                             for index in range(len(placed))]
        times = np.array(times)
        self._plan = {"poses": poses, "times": times, "ground_z": ground_z,
                      "rise_s": max(times[1], STRENGTH_RISE_S / speed)}
        self._started_s = now
        self._help = []
        self.state = "rising"
        self.simulation.set_help_limit(simulation.base_config.assist)
        self.events.append({
            "fall_frame": self._fall_frame, "rest_frame": self._rest_frame, "lying": lying,
            "start_frame": int(frame) + 1, "standing_frame": None, "offset_m": None,
            "heading_offset_rad": None, "source": BUILT_IN if clip is None else clip.name,
            "motion": motion,
            "help_fraction_of_weight": None, "failed": False})

    def _close_event(self, failed):
        """Finish the last get-up's report entry: its pin help (fractions of the weight)."""
        event = self.events[-1]
        event["failed"] = failed
        help_ = self._help or [0.0]
        event["help_fraction_of_weight"] = {"mean": round(float(np.mean(help_)), 4),
                                            "max": round(float(np.max(help_)), 4)}

    def _place_clip(self, clip, motion, frame_world, ground_z, root_xy):
        """(F, nb, 4, 4) the artist's clip turned and moved so its first frame lies as the
        body lies: its heading onto ``frame_world``, its pelvis over ``root_xy``, its lowest
        point on the ground."""
        bodies = clip.bone_world[:, self.simulation.ragdoll.layout.bones]
        first = bodies[0]
        up = first[self.trunk, :3, 3] - first[0, :3, 3]
        forward = up if motion == "front" else -up
        forward = np.array([forward[0], forward[1], 0.0])
        if np.linalg.norm(forward) < 1e-6:
            forward = np.array([1.0, 0.0, 0.0])
        turn = frame_world @ level_frame(forward, [0.0, 0.0, 1.0]).T
        lowest = float(self.poser.lowest_points(first)[:, 2].min())
        placed = bodies.copy()
        placed[..., :3, :3] = turn @ bodies[..., :3, :3]
        origin = np.array([first[0, 0, 3], first[0, 1, 3], lowest])
        placed[..., :3, 3] = (bodies[..., :3, 3] - origin) @ turn.T + np.array(
            [root_xy[0], root_xy[1], ground_z])
        return placed

    def _stand(self, now, frame):
        self.events[-1]["standing_frame"] = int(frame)
        self._close_event(failed=False)
        self.state = "standing"

    def _fail(self, frame):
        if self.state == "rising":
            self._close_event(failed=True)
        event = self.events[-1]
        self.state = "failed"
        self.simulation.set_help_limit(None)
        self.warnings.append(
            f"The get-up that started at frame {event['start_frame']} did not bring the "
            f"character up by frame {int(frame)} (something over or against the body?): it "
            "stays down from there")

    # --- targets -------------------------------------------------------------------------

    @property
    def steering(self):
        """Whether this frame's targets come (partly) from a get-up (or it is time for the
        animation to catch up with where the body walks)."""
        return self.state in ("rising", "standing", "blending") or (
            self._catch_up_at is not None and self.balance.time_s >= self._catch_up_at)

    def targets(self, rejoin, moved, target, next_target, now, frame_dt):
        """This frame's (target, next_target) during a get-up and its blend back into the
        animation (one-frame TargetPoses, before any offset); ``moved(target, next_target)``
        gives the animation where ``rejoin`` moved it."""
        ragdoll = self.simulation.ragdoll
        if self.state == "up":
            self._catch_up_at = None
            rejoin.catch_up(target)
            self._note_offset(rejoin)
            return moved(target, next_target)
        if self.state == "standing":
            rejoin.set_offset(target)
            self._note_offset(rejoin)
            self.state = "blending"
            self._blend_from_s = now
            self._blend_pose = self._pose_at(now)
        if self.state == "rising":
            return self._over_the_pelvis(self._pose_at(now), self._pose_at(now + frame_dt))
        animated, animated_next = moved(target, next_target)
        blend = max(self.settings.blend_back_s, 1e-6)
        start = target_from_bodies(ragdoll, self._blend_pose)
        blended = [_blend_targets(start, pose, _smooth((when - self._blend_from_s) / blend))
                   for pose, when in ((animated, now), (animated_next, now + frame_dt))]
        if now + frame_dt - self._blend_from_s >= blend:
            self.state = "up"
            self.simulation.set_help_limit(None)
            self._catch_up_at = now + CATCH_UP_S
        return blended[0], blended[1]

    def _over_the_pelvis(self, pose, next_pose):
        """(target, next target) of the get-up's poses moved in the ground plane so the pelvis's
        target is over where the pelvis is: the pin helps the body up, never along the ground
        (where the limbs put the body over its feet is theirs to find)."""
        ragdoll = self.simulation.ragdoll
        target = target_from_bodies(ragdoll, pose)
        shift = self.simulation.data.xipos[ragdoll.body_ids[0], :2] - target.com_pos[0, :2]
        moved = []
        for frames in (pose, next_pose):
            frames = frames.copy()
            frames[:, :2, 3] += shift
            moved.append(target_from_bodies(ragdoll, frames))
        return moved[0], moved[1]

    def _note_offset(self, rejoin):
        event, last = self.events[-1], rejoin.events[-1]
        event["offset_m"], event["heading_offset_rad"] = last["offset_m"], last["heading_rad"]

    def _pose_at(self, time_s):
        """(nb, 4, 4) the get-up's body frames at ``time_s`` (balance clock)."""
        plan = self._plan
        elapsed = time_s - self._started_s
        times, poses = plan["times"], plan["poses"]
        index = int(np.searchsorted(times, elapsed, side="right")) - 1
        if index >= len(times) - 1:
            return poses[-1]
        index = max(index, 0)
        fraction = _smooth((elapsed - times[index]) / (times[index + 1] - times[index]))
        pose = _nlerp_frames(poses[index], poses[index + 1], fraction)
        # Between two keys that both rest on the ground the blend may dip a limb through it
        # (the knees swinging under the body), and the ground would throw the body up.
        lowest = float(self.poser.lowest_points(pose)[:, 2].min())
        pose[:, 2, 3] += max(plan["ground_z"] - lowest, 0.0)
        return pose

    def report(self):
        """The report's ``get_up`` list."""
        return list(self.events)


def _blend_targets(start, end, fraction):
    """TargetPose blended from ``start`` to ``end`` by ``fraction`` (0..1)."""
    return TargetPose(quat_nlerp(start.joint_quat, end.joint_quat, fraction),
                      start.root_pos + fraction * (end.root_pos - start.root_pos),
                      quat_nlerp(start.root_quat, end.root_quat, fraction),
                      start.com_pos + fraction * (end.com_pos - start.com_pos))
