"""Feet on stairs and terrain (thesis section 5.2): ray casts down and two-bone leg IK.

The animation is authored on a flat floor at z = 0. For every frame, rays cast down at each
foot's ankle, ball and toe find the surface below; the foot target is raised to it (and its
sole turned to the surface normal), the whole body target is raised by the lower foot's
surface height, and each leg is re-solved by two-bone IK so its foot reaches its surface.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from .environment import ENVIRONMENT_GROUP
from .segments import bone_side
from .settings import Setting, by_name


LOOK_AHEAD_M = 0.25
# A foot whose toes are over a higher surface than its ankle is stepping up: it is lifted this
# much more, so the toes clear the step's edge instead of stubbing the riser.
STEP_CLEARANCE_M = 0.04
FRESH_SEARCH_M = 3.0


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


@dataclass(frozen=True)
class FootPlacementSettings:
    """Foot placement on/off, extra height above the surface (m), highest step (m)."""

    enabled: bool = FOOT_PLACEMENT_ENABLED
    foot_offset_m: float = FOOT_SETTINGS_BY_NAME["foot_offset_m"].default
    max_step_m: float = FOOT_SETTINGS_BY_NAME["max_step_m"].default


def _rotation_between(a, b):
    """Rotation matrix (3, 3) turning unit vector a onto unit vector b (shortest arc)."""
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(np.dot(a, b))
    if sine < 1e-9:
        return np.eye(3)
    axis /= sine
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + sine * k + (1 - cosine) * k @ k


class FootPlacer:
    """Adapts the target's legs to the colliders of a compiled model.

    Args:
        ragdoll: physics.model_builder.RagdollModel (its environment geoms are ray cast).
        settings: FootPlacementSettings.
    """

    def __init__(self, ragdoll, settings):
        self.model, self.settings = ragdoll.model, settings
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
        previous = np.zeros(len(self.legs))
        for frame in range(len(world)):
            surfaces[frame] = previous = self._place_frame(world[frame], previous)
        return world, surfaces

    def place_one(self, frames, previous=None):
        """Adapt one frame's bone world frames (n, 4, 4) in place; returns each leg's surface.

        ``previous`` is the legs' surface heights at the frame before; without it (after a
        jump in time) any surface up to FRESH_SEARCH_M above the floor may be stood on.
        """
        if not (self.available and self.settings.enabled):
            return np.zeros(len(self.legs))
        if previous is None:
            previous = np.full(len(self.legs), FRESH_SEARCH_M - self.settings.max_step_m)
        return np.array(self._place_frame(frames, previous))

    def _foot_points(self, frames, leg):
        """Ankle, ball, toe tip and a point LOOK_AHEAD_M beyond the toe (lifts the foot over
        a step's edge before the toes reach its riser)."""
        foot = frames[leg["foot"]]
        points = [foot[:3, 3], foot[:3, 3] + foot[:3, 1] * self.lengths[leg["foot"]]]
        if "toe" in leg:
            toe = frames[leg["toe"]]
            points.append(toe[:3, 3] + toe[:3, 1] * self.lengths[leg["toe"]])
        forward = points[-1] - points[0]
        forward[2] = 0.0
        if np.linalg.norm(forward) > 1e-6:
            points.append(points[-1] + forward / np.linalg.norm(forward) * LOOK_AHEAD_M)
        return points

    def _place_frame(self, frames, previous):
        """Adapt one frame in place; ``previous`` is each leg's surface height last frame.

        A foot may step at most the maximum step height above where it last stood, so a
        staircase is climbed one step at a time and a wall is not "stepped onto".
        """
        heights, normals = [], []
        for leg, last in zip(self.legs, previous):
            limit = max(previous) + self.settings.max_step_m
            best, best_normal, under_ankle = -np.inf, np.array([0.0, 0.0, 1.0]), None
            for point in self._foot_points(frames, leg):
                height, normal = self.surface_below(point, above_m=limit)
                if height is None or height > limit:
                    continue
                under_ankle = height if under_ankle is None else under_ankle
                if height > best:
                    best, best_normal = height, normal
            if not np.isfinite(best):
                best = last
            elif best > under_ankle + STEP_CLEARANCE_M:
                best += STEP_CLEARANCE_M
            heights.append(best + self.settings.foot_offset_m)
            normals.append(best_normal)
        body_shift = min(heights)
        frames[:, 2, 3] += body_shift
        for leg, height, normal in zip(self.legs, heights, normals):
            self._solve_leg(frames, leg, height - body_shift, normal)
        return heights

    def _solve_leg(self, frames, leg, lift, normal):
        if abs(lift) < 1e-6 and normal[2] > 1 - 1e-9:
            return
        thigh, shin, foot = leg["thigh"], leg["shin"], leg["foot"]
        hip, knee, ankle = (frames[b, :3, 3].copy() for b in (thigh, shin, foot))
        target = ankle + np.array([0.0, 0.0, lift])
        upper, lower = np.linalg.norm(knee - hip), np.linalg.norm(ankle - knee)
        reach = np.clip(np.linalg.norm(target - hip), abs(upper - lower) + 1e-6,
                        upper + lower - 1e-6)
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
            frames[bone, :3, :3] = _rotation_between(old, new) @ frames[bone, :3, :3]
            frames[bone, :3, 3] = start
        tilt = _rotation_between(np.array([0.0, 0.0, 1.0]), normal / np.linalg.norm(normal))
        for bone in self._descendants_of(foot):
            offset = frames[bone, :3, 3] - ankle
            frames[bone, :3, 3] = new_ankle + tilt @ offset
            frames[bone, :3, :3] = tilt @ frames[bone, :3, :3]

    def _descendants_of(self, bone):
        found = [bone]
        for child, parent in enumerate(self.parents):
            if parent in found and child not in found:
                found.append(child)
        return found

