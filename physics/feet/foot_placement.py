"""Feet on stairs and terrain (thesis section 5.2): ray casts down and two-bone leg IK.

The animation is authored on a flat floor at z = 0. For every frame, rays cast down at each
foot's ankle, ball and toe find the surface below; the foot target is raised to it (and its
sole turned to the surface normal), the whole body target is raised toward the lower foot's
surface height, and each leg is re-solved by two-bone IK so its foot reaches its surface.

Foot placement adds no jump of its own. The body follows the lower foot's
surface height through a critically damped filter (BODY_SHIFT_HZ): raised a whole riser in
the frame the rear foot left its stair, the legs' springs threw the body 20 cm above its
target on every step, the feet left the treads, and the root pin pulled it back down with
the body's full weight. A foot looks ahead for a step's edge only while it swings in the
animation, and then its height moves at most FOOT_SHIFT_SPEED_MS; a standing foot stands
on the ground under its sole. The IK turns a knee at most KNEE_SPEED_DEG_S faster than the
animation does. State carried from frame to frame is a PlacedFeet.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from ..anthropometry import HEEL_BACK_FRACTION
from ..environment import ENVIRONMENT_GROUP
from ..segments import bone_side
from ..settings import Setting, by_name, switch
from ..transforms import rotation_onto


LOOK_AHEAD_M = 0.25
# A foot whose toes are over a higher surface than its ankle is stepping up: it is lifted this
# much more, so the toes clear the step's edge instead of stubbing the riser.
STEP_CLEARANCE_M = 0.04
FRESH_SEARCH_M = 3.0
# Natural frequency of the body shift's filter: it covers 95% of a riser in 0.30 s (4.74 /
# (2 pi BODY_SHIFT_HZ)) with its position and velocity continuous, within the 0.5 s (12
# frames at 24 fps) the stairs sample stands on its upper foot. The root pin and the legs'
# springs track at the same 2.5 Hz.
BODY_SHIFT_HZ = 2.5
# A swinging foot's height moves toward the surfaces it passes over and looks ahead to at
# most this fast: a riser and its clearance (0.2 m) in 0.11 s, a quarter of the stairs
# sample's 0.45 s swing, so it has reached the next tread before it lands. A constant speed
# is the least peak speed that covers a rise in a given time (a filter's is 2-3 times
# higher). Measured on the stairs sample: at 1.0 m/s the feet landed late and floated in 30%
# of the planted frames; at 1.3 m/s in none, with 5 frames where no foot touched; at 1.8 m/s
# in none, with no such frame.
FOOT_SHIFT_SPEED_MS = 1.8
# A knee turns at most this much faster than the animation turns it where foot placement
# bends it: the sample walk's swing knee peaks at 13 degrees a frame (310 deg/s at 24 fps),
# and lifting the foot over a riser early in its swing asked for 25 (600 deg/s), which the
# baked knee followed. The foot then reaches its height a frame later.
KNEE_SPEED_DEG_S = 400.0
# A standing foot rests along the ground from its heel to its toe tip where that is no steeper
# than this (a 20 degree slope); steeper is a step's edge, where it stands flat on the higher.
MAX_SOLE_SLOPE = np.tan(np.radians(20.0))
# A foot swings once its ankle and its lowest sole point are SWING_START_M above the other
# foot's, fully from SWING_RAMP_M higher (the sample walk's foot rises ~15 cm at mid-swing).
SWING_START_M = 0.01
SWING_RAMP_M = 0.03


FOOT_SETTINGS = (
    Setting("foot_offset_m", 0.0, -1.0, 1.0, "m", "Foot Offset",
            "Extra height of the placed feet above the surface",
            source="none: the feet stand on the surface", soft_maximum=0.1),
    Setting("max_step_m", 0.3, 0.0, 10.0, "m", "Max Step Height",
            "Surfaces higher than this above the animation's floor are not stepped on",
            source="a high stair riser (building codes allow up to ~0.2 m) with margin",
            soft_maximum=1.0),
)
FOOT_SETTINGS_BY_NAME = by_name(FOOT_SETTINGS)
FOOT_PLACEMENT_ENABLED = True
FOOT_PLACEMENT_SETTING = switch(
    "foot_placement", FOOT_PLACEMENT_ENABLED, "Foot Placement",
    "Place the feet on colliders (stairs, terrain) by ray casts and leg IK",
    source="on: the stairs and terrain samples step onto their surfaces")


@dataclass(frozen=True)
class FootPlacementSettings:
    """Foot placement on/off, extra height above the surface (m), highest step (m)."""

    enabled: bool = FOOT_PLACEMENT_ENABLED
    foot_offset_m: float = FOOT_SETTINGS_BY_NAME["foot_offset_m"].default
    max_step_m: float = FOOT_SETTINGS_BY_NAME["max_step_m"].default


@dataclass(frozen=True)
class PlacedFeet:
    """What one placed frame leaves for the next.

    Attributes:
        surfaces: (legs,) height each foot was placed at, m.
        body_shift: how far the body target was raised, m (None: not yet placed).
        body_rate: how fast that shift was changing, m/s.
        knees: (legs,) knee flexion as placed, degrees (None: not yet placed).
        animated_knees: (legs,) knee flexion in the animation, degrees.
    """

    surfaces: np.ndarray
    body_shift: object
    body_rate: float
    knees: object = None
    animated_knees: object = None

    @staticmethod
    def fresh(surfaces):
        """The state before the first frame, with the feet last at ``surfaces`` (legs,)."""
        return PlacedFeet(np.asarray(surfaces, dtype=float), None, 0.0)


def _follow(goal, value, rate, hertz, dt):
    """(value, rate) one step of ``dt`` s on, from ``value`` moving at ``rate`` toward
    ``goal``: the exact step of a critically damped second-order filter of natural frequency
    ``hertz`` (its position and velocity stay continuous). Scalars or arrays."""
    omega = 2.0 * np.pi * hertz
    error = np.asarray(value, dtype=float) - goal
    lead = rate + omega * error
    decay = np.exp(-omega * dt)
    return goal + (error + lead * dt) * decay, (rate - omega * lead * dt) * decay


def _angle_deg(a, b):
    """Angle between vectors ``a`` and ``b`` (3,), degrees."""
    cosine = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


class FootPlacer:
    """Adapts the target's legs to the colliders of a compiled model.

    Args:
        ragdoll: physics.model_builder.RagdollModel (its environment geoms are ray cast).
        settings: FootPlacementSettings.
    """

    def __init__(self, ragdoll, settings):
        self.model, self.settings = ragdoll.model, settings
        self.frame_dt_s = ragdoll.frame_dt_s
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        layout = ragdoll.layout
        skeleton = layout.skeleton
        self.lengths = skeleton.lengths_m
        self.legs = []
        for side in "LR":
            bones = {}
            for body, role in enumerate(layout.roles):
                name = layout.names[body]
                if role in ("thigh", "shin", "foot", "toe") and bone_side(name) == side:
                    bones[role] = int(layout.bones[body])
            if {"thigh", "shin", "foot"} <= set(bones):
                self.legs.append(bones)
        self.parents = skeleton.parents
        self.available = len(self.legs) == 2 and layout.humanoid
        self._groups = np.zeros(6, dtype=np.uint8)
        self._groups[ENVIRONMENT_GROUP] = 1

    def surface_below(self, point, above_m=None):
        """(height, normal (3,)) of the collider surface below ``point``, or (None, None).

        The ray starts ``above_m`` (default: the maximum step height) above the point.
        """
        above = self.settings.max_step_m if above_m is None else above_m
        start = np.array([point[0], point[1], point[2] + above + 0.1])
        geom = np.zeros(1, dtype=np.int32)
        normal = np.zeros(3)
        distance = mujoco.mj_ray(self.model, self.data, start, np.array([0.0, 0.0, -1.0]),
                                 self._groups, 1, -1, geom, normal)
        if distance < 0:
            return None, None
        return start[2] - distance, normal

    def place(self, world):
        """Adapted bone world frames (F, n, 4, 4) and each leg's surface height (F, 2)."""
        world = np.array(world, dtype=float)
        surfaces = np.zeros((len(world), len(self.legs)))
        if not (self.available and self.settings.enabled):
            return world, surfaces
        placed = PlacedFeet.fresh(np.zeros(len(self.legs)))
        for frame in range(len(world)):
            placed = self._place_frame(world[frame], placed)
            surfaces[frame] = placed.surfaces
        return world, surfaces

    def place_one(self, frames, previous=None):
        """Adapt one frame's bone world frames (n, 4, 4) in place; returns its PlacedFeet.

        ``previous`` is the PlacedFeet of the frame before; without it (after a jump in time)
        any surface up to FRESH_SEARCH_M above the floor may be stood on, and the body is
        shifted onto the lower foot's surface at once.
        """
        if not (self.available and self.settings.enabled):
            return PlacedFeet(np.zeros(len(self.legs)), 0.0, 0.0)
        if previous is None:
            previous = PlacedFeet.fresh(
                np.full(len(self.legs), FRESH_SEARCH_M - self.settings.max_step_m))
        return self._place_frame(frames, previous)

    def _sole_points(self, frames, leg):
        """Ankle, ball and toe tip of a leg's foot (3 or 2 points (3,)), and the foot's
        horizontal forward direction (3,) or None."""
        foot = frames[leg["foot"]]
        points = [foot[:3, 3], foot[:3, 3] + foot[:3, 1] * self.lengths[leg["foot"]]]
        if "toe" in leg:
            toe = frames[leg["toe"]]
            points.append(toe[:3, 3] + toe[:3, 1] * self.lengths[leg["toe"]])
        forward = points[-1] - points[0]
        forward[2] = 0.0
        norm = np.linalg.norm(forward)
        return points, (forward / norm if norm > 1e-6 else None)

    def _rest_on_ground(self, frames, leg, points, forward, limit, sole, sole_normal):
        """(height m, normal (3,)) a standing foot is placed at: its sole along the line from
        the ground under its heel to the ground under its toe tip, raised where the ground
        under its ankle or ball is higher than that line. Where that line is steeper than
        MAX_SOLE_SLOPE (a step's edge, not a slope), the highest ground under the sole
        (``sole``, ``sole_normal``) as a flat foot. (Flat at the highest point, a foot on the
        terrain sample's bumps was 3 cm above the ground under its heel; the simulated foot
        rested tilted, lower, and its leg's joint targets were short.)"""
        if forward is None:
            return sole, sole_normal
        heel = points[0] - forward * HEEL_BACK_FRACTION * self.lengths[leg["foot"]]
        along = np.array([(point - points[0])[:2] @ forward[:2] for point in (heel, *points)])
        grounds = [self.surface_below(point, above_m=limit)[0] for point in (heel, *points)]
        if any(ground is None or ground > limit for ground in grounds):
            return sole, sole_normal
        grounds = np.array(grounds)
        span = along[-1] - along[0]
        slope = (grounds[-1] - grounds[0]) / span if span > 1e-6 else 0.0
        if abs(slope) > MAX_SOLE_SLOPE:
            return sole, sole_normal
        line = grounds[0] + slope * (along - along[0])
        height = line[1] + max(0.0, float(np.max(grounds - line)))
        side = np.cross(np.array([0.0, 0.0, 1.0]), forward)
        normal = np.array([0.0, 0.0, 1.0]) - slope * forward + (sole_normal @ side) * side
        return height, normal / np.linalg.norm(normal)

    def _swing_weights(self, frames):
        """(legs,) how far each foot is into its swing in the animation: 0 (standing) to 1.

        A foot swings while both its ankle and its lowest sole point (ankle, ball or toe tip)
        are above the other foot's, by SWING_START_M (0) to SWING_START_M + SWING_RAMP_M
        (1): its toes stay down while the heel peels off, and its ankle comes down at heel
        strike while the toes are still up. A standing foot is not lifted over a step it
        only looks ahead to.
        """
        points = [self._sole_points(frames, leg)[0] for leg in self.legs]
        lowest = np.array([min(point[2] for point in leg) for leg in points])
        ankles = np.array([leg[0][2] for leg in points])

        def above_other(heights):
            return np.clip((heights - heights.min() - SWING_START_M) / SWING_RAMP_M, 0.0, 1.0)

        return np.minimum(above_other(lowest), above_other(ankles))

    def _place_frame(self, frames, previous):
        """Adapt one frame in place; returns its PlacedFeet. ``previous`` is the frame
        before's (its ``body_shift`` None: shift the body onto the lower foot's surface).

        A foot stands on the highest surface under its sole. A swinging foot also looks
        LOOK_AHEAD_M beyond its toe, and is lifted STEP_CLEARANCE_M above a higher surface
        there (so the toes clear a step's edge), in proportion to its swing weight. A foot
        may step at most the maximum step height above where it last stood, so a staircase
        is climbed one step at a time and a wall is not "stepped onto".
        """
        heights, normals = [], []
        limit = max(previous.surfaces) + self.settings.max_step_m
        swings = self._swing_weights(frames)
        for leg, last, swing in zip(self.legs, previous.surfaces, swings):
            points, forward = self._sole_points(frames, leg)
            sole, best_normal, under_ankle = -np.inf, np.array([0.0, 0.0, 1.0]), None
            for point in points:
                height, normal = self.surface_below(point, above_m=limit)
                if height is None or height > limit:
                    continue
                under_ankle = height if under_ankle is None else under_ankle
                if height > sole:
                    sole, best_normal = height, normal
            if not np.isfinite(sole):
                heights.append(last + self.settings.foot_offset_m)
                normals.append(best_normal)
                continue
            stepping = sole + STEP_CLEARANCE_M if sole > under_ankle + STEP_CLEARANCE_M else sole
            if swing > 0.0 and forward is not None:
                ahead, _normal = self.surface_below(points[-1] + forward * LOOK_AHEAD_M,
                                                    above_m=limit)
                if ahead is not None and ahead <= limit and ahead > sole:
                    stepping = max(stepping, ahead + STEP_CLEARANCE_M)
            standing, normal = self._rest_on_ground(frames, leg, points, forward, limit,
                                                    sole, best_normal)
            heights.append(standing + swing * (stepping - standing)
                           + self.settings.foot_offset_m)
            normals.append(normal)
        heights = self._swinging_feet_follow(np.array(heights), swings, previous)
        if previous.body_shift is None:
            body_shift, body_rate = min(heights), 0.0
        else:
            body_shift, body_rate = _follow(min(heights), previous.body_shift,
                                            previous.body_rate, BODY_SHIFT_HZ, self.frame_dt_s)
        animated_knees = np.array([self._knee_flexion(frames, leg) for leg in self.legs])
        frames[:, 2, 3] += body_shift
        knees = []
        for index, (leg, height, normal) in enumerate(zip(self.legs, heights, normals)):
            turn = None
            if previous.knees is not None:
                turn = (previous.knees[index],
                        max(KNEE_SPEED_DEG_S * self.frame_dt_s,
                            abs(animated_knees[index] - previous.animated_knees[index])))
            knees.append(self._solve_leg(frames, leg, height - body_shift, normal, turn))
        return PlacedFeet(heights, body_shift, body_rate, np.array(knees), animated_knees)

    def _knee_flexion(self, frames, leg):
        """Flexion of a leg's knee in ``frames`` (n, 4, 4): the angle between the thigh's
        direction (hip to knee) and the shin's (knee to ankle), degrees."""
        hip, knee, ankle = (frames[leg[role], :3, 3] for role in ("thigh", "shin", "foot"))
        return _angle_deg(knee - hip, ankle - knee)

    def _swinging_feet_follow(self, heights, swings, previous):
        """(legs,) heights of the feet: a swinging foot's height moves toward its surface at
        most FOOT_SHIFT_SPEED_MS (a step's edge seen ahead or passed under it would move it
        by a riser in one frame); a standing one is on its surface."""
        if previous.body_shift is None:
            return heights
        step = FOOT_SHIFT_SPEED_MS * self.frame_dt_s
        followed = previous.surfaces + np.clip(heights - previous.surfaces, -step, step)
        return np.where(swings > 0.0, followed, heights)

    def _solve_leg(self, frames, leg, lift, normal, turn=None):
        """Raise a leg's foot by ``lift`` (m) and tilt its sole onto ``normal`` (3,), in
        place, by two-bone IK in the leg's own bending plane; returns the knee's flexion,
        degrees. ``turn`` (knee flexion at the frame before, largest change, degrees) keeps
        the knee within that change of where it was: the foot then falls short for a frame.
        """
        if abs(lift) < 1e-6 and normal[2] > 1 - 1e-9:
            flexion = self._knee_flexion(frames, leg)
            if turn is None or abs(flexion - turn[0]) <= turn[1]:
                return flexion
        thigh, shin, foot = leg["thigh"], leg["shin"], leg["foot"]
        hip, knee, ankle = (frames[b, :3, 3].copy() for b in (thigh, shin, foot))
        target = ankle + np.array([0.0, 0.0, lift])
        upper, lower = np.linalg.norm(knee - hip), np.linalg.norm(ankle - knee)
        reach = np.clip(np.linalg.norm(target - hip), abs(upper - lower) + 1e-6,
                        upper + lower - 1e-6)
        flexion = np.degrees(np.arccos(np.clip(
            (reach**2 - upper**2 - lower**2) / (2 * upper * lower), -1.0, 1.0)))
        if turn is not None:
            last, largest = turn
            kept = np.clip(flexion, last - largest, last + largest)
            if kept != flexion:
                flexion = kept
                reach = np.sqrt(upper**2 + lower**2
                                + 2 * upper * lower * np.cos(np.radians(flexion)))
        axis = (target - hip) / np.linalg.norm(target - hip)
        bend = knee - hip - np.dot(knee - hip, axis) * axis
        bend = bend / np.linalg.norm(bend) if np.linalg.norm(bend) > 1e-9 else frames[thigh, :3, 2]
        along = (upper**2 - lower**2 + reach**2) / (2 * reach)
        new_knee = hip + axis * along + bend * np.sqrt(max(upper**2 - along**2, 0.0))
        new_ankle = hip + axis * reach
        for bone, start, end, old_start, old_end in ((thigh, hip, new_knee, hip, knee),
                                                     (shin, new_knee, new_ankle, knee, ankle)):
            old = (old_end - old_start) / np.linalg.norm(old_end - old_start)
            new = (end - start) / np.linalg.norm(end - start)
            frames[bone, :3, :3] = rotation_onto(old, new) @ frames[bone, :3, :3]
            frames[bone, :3, 3] = start
        tilt = rotation_onto(np.array([0.0, 0.0, 1.0]), normal / np.linalg.norm(normal))
        for bone in self._descendants_of(foot):
            offset = frames[bone, :3, 3] - ankle
            frames[bone, :3, 3] = new_ankle + tilt @ offset
            frames[bone, :3, :3] = tilt @ frames[bone, :3, :3]
        return float(flexion)

    def _descendants_of(self, bone):
        found = [bone]
        for child, parent in enumerate(self.parents):
            if parent in found and child not in found:
                found.append(child)
        return found

