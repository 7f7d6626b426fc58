"""Load-dependent posture: lean the trunk so body plus load stays balanced over the feet.

Methods, so they can be compared:

- ``whole_body``: the centre of mass of every segment plus the held load is computed
  from the simulation, and the shift the load causes is undone, mostly by moving the pelvis
  back (the root pin's point moves toward the load) and the rest by leaning the trunk (spine
  and chest targets) away from it.
- ``whole_body_legs`` (ours, the default): the same shift, made on the targets instead of
  the pin's point: the pelvis target goes back (and down, so the knees bend) and the legs
  are solved (two-bone IK) so the feet stay where the animation has them; the joint servos
  then carry it.
- ``hip_offset`` (the thesis, section 5.4): the hip's centre of mass is taken as shifted
  toward the load by ``m_load * d / (m_hip + m_load)`` (the spine by half of that) and pulled
  onto its animated position, which moves the pelvis back and leans the spine.
"""

import numpy as np

from ..settings import choice
from ..support import find_legs
from ..targets import body_frames, target_from_bodies
from ..tracking import SUPPORT_HEIGHT_M
from ..transforms import quat_from_matrix, quat_multiply, rotation_onto

# (name, label, description) of each posture method, as the panel and --set offer them.
POSTURE_CHOICES = (
    ("whole_body", "Whole-Body COM",
     "Lean the trunk so body plus load stay balanced over the feet"),
    ("whole_body_legs", "Whole-Body COM, Legs",
     "As Whole-Body COM, with the hips' shift made by the legs: the pelvis target goes back "
     "and down, the knees bend, the feet stay planted"),
    ("hip_offset", "Hip/Spine COM Offset",
     "The thesis' method: shift the hip's centre of mass toward the load"),
    ("none", "None", "No posture change for the load"),
)
POSTURE_METHODS = tuple(name for name, _, _ in POSTURE_CHOICES)
DEFAULT_POSTURE = "whole_body_legs"
POSTURE_SETTING = choice("posture", DEFAULT_POSTURE, POSTURE_CHOICES, "Posture",
                         "How the body balances the held load",
                         source="the lift sample: the combined centre of mass stays over "
                                "the feet in every held frame, the feet planted (docs/DESIGN.md, "
                                "Load and posture)")
MAX_LEAN_RAD = 0.7
# Whole-body method: share of the load's centre-of-mass shift undone by moving the pelvis
# back (the rest by leaning the trunk). Moving the hips is what people mostly do; leaning
# the trunk alone bends the back too far (the thesis' known flaw, section 6).
WHOLE_BODY_HIP_SHARE = 0.9
# Balance feedback of the whole-body method: per frame, the pelvis moves back by this
# fraction of how far the combined centre of mass is outside the support (up to MAX_FEEDBACK_M)
# and the extra shift decays by FEEDBACK_DECAY per frame once it is back inside.
FEEDBACK_GAIN = 8.0
FEEDBACK_DECAY = 0.98
MAX_FEEDBACK_M = 0.2
# Whole-body-legs method: how fast (m/s) the pelvis's shift for the load may change: the
# joints' targets follow it, and a shift as fast as the load's weight comes onto the hands
# (0.25 s, physics.load.hold.CARRY_RATE_PER_S) pushes the feet: on the lift sample the 30 kg
# carrier's planted feet slipped 0.33 cm per frame on average without the limit, 0.26 with
# it, and lost contact in 2 frames instead of 1.
SHIFT_SPEED_MS = 0.2
# Whole-body-legs method: the pelvis goes down by what keeps the knees where the animation
# has them as it goes back (the thighs turn about the knees, the shins stay: the knees bend
# by about asin(shift / thigh length), 10 degrees for 8 cm), at most this many times the
# shift: with a thigh near horizontal (the lift's squat) keeping the knee would drop the
# pelvis by the thigh's length.
MAX_DROP_PER_SHIFT = 1.0
# A leg counts as straight when its knee is less than this off the hip-to-ankle line (m); its
# knee then bends toward where the character faces. (Bending a leg in the plane its knee is
# off that line once the hip has moved back flipped a straight leg's knee backwards: the
# 30 kg carrier's knee targets jumped 15 cm as it stood up, and it hopped off the ground.)
STRAIGHT_LEG_M = 0.01


def _axis_angle_matrix(axis, angle):
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _cross_2d(a, b):
    """z of the cross product of 2-D vectors (..., 2) (numpy 2 dropped np.cross for 2-D)."""
    a, b = np.asarray(a), np.asarray(b)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def convex_hull(points):
    """Counter-clockwise convex hull (h, 2) of 2-D points (n, 2) (Andrew's monotone chain)."""
    points = sorted(set(map(tuple, np.round(points, 9))))
    if len(points) <= 2:
        return np.array(points)

    def half(sequence):
        chain = []
        for point in sequence:
            while len(chain) >= 2 and _cross_2d(np.subtract(chain[-1], chain[-2]),
                                                np.subtract(point, chain[-2])) <= 0:
                chain.pop()
            chain.append(point)
        return chain[:-1]

    return np.array(half(points) + half(points[::-1]))


def distance_outside(hull, point):
    """Distance (m) of a 2-D point outside a convex polygon, point or segment (0 inside)."""
    if len(hull) == 0:
        return np.inf
    if len(hull) >= 3:
        edges = np.roll(hull, -1, axis=0) - hull
        if np.all(_cross_2d(edges, point - hull) >= 0):
            return 0.0
    ends = np.roll(hull, -1, axis=0) if len(hull) > 1 else hull
    best = np.inf
    for start, end in zip(hull, ends):
        edge = end - start
        t = np.clip(np.dot(point - start, edge) / max(np.dot(edge, edge), 1e-12), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(point - (start + t * edge))))
    return best


class Posture:
    """Computes, once per frame, the posture correction for a held load.

    Args:
        simulation: physics.simulation.Simulation (with a load in its model).
        hold: physics.load.hold.Hold of that load.
        method: one of POSTURE_METHODS.
    """

    def __init__(self, simulation, hold, method=DEFAULT_POSTURE):
        if method not in POSTURE_METHODS:
            raise ValueError(f"posture method must be one of {POSTURE_METHODS}")
        self.simulation, self.hold, self.method = simulation, hold, method
        layout, model = simulation.ragdoll.layout, simulation.model
        roles = layout.roles
        self.spine = next((b for b in range(1, len(roles)) if roles[b] == "spine"), None)
        self.chest = next((b for b in range(1, len(roles)) if roles[b] == "chest"), None)
        self.available = layout.humanoid and self.spine is not None
        ids = simulation.ragdoll.body_ids
        self.masses = model.body_mass[ids]
        self.legs = np.array([role in ("thigh", "shin", "foot", "toe") for role in roles])
        self.upper = np.zeros(len(ids), dtype=bool)
        if self.spine is not None:
            for body in range(len(ids)):
                ancestor = body
                while ancestor > 0 and ancestor != self.spine:
                    ancestor = layout.parents[ancestor]
                self.upper[body] = ancestor == self.spine
        self._rest_local = layout.rest_local()
        self._root_site = model.site(simulation.ragdoll.named(f"{layout.names[0]}_com")).id
        self._root_site_rest = model.site_pos[self._root_site].copy()
        self.leg_chains = [[leg[role] for role in ("thigh", "shin", "foot")]
                           for leg in find_legs(layout)]
        self.lean_rad = self.hip_shift_m = self.pelvis_drop_m = 0.0
        self.direction = None
        self._extra_shift = self._last_shift = 0.0

    def centre_of_mass(self, with_load=True):
        """World centre of mass (3,) of the ragdoll, plus the load when held."""
        data, ids = self.simulation.data, self.simulation.ragdoll.body_ids
        mass, moment = self.masses.sum(), self.masses @ data.xipos[ids]
        if with_load and self.hold is not None and self.hold.held:
            mass += self.hold.carried_mass_kg
            moment = moment + self.hold.carried_mass_kg * data.xipos[self.hold.body]
        return moment / mass

    def support_distance_m(self):
        """Horizontal distance (m) of the combined centre of mass outside the feet's support."""
        return self._support()[0]

    def _support(self, point=None):
        """(distance outside (m), support centre (2,) or None) of the combined centre of mass
        (or of ``point``)."""
        data, model = self.simulation.data, self.simulation.model
        geoms = self.simulation.ragdoll.foot_geoms
        points, radius = [], 0.0
        for geom in geoms:
            centre, axis = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)[:, 2]
            half_length, r = model.geom_size[geom, 1], model.geom_size[geom, 0]
            ends = [centre + axis * half_length, centre - axis * half_length]
            if min(end[2] for end in ends) - r < SUPPORT_HEIGHT_M:
                points += [end[:2] for end in ends]
                radius = max(radius, r)
        if not points:
            return np.inf, None
        hull = convex_hull(np.array(points))
        point = self.centre_of_mass() if point is None else point
        outside = max(0.0, distance_outside(hull, point[:2]) - radius)
        return outside, np.mean(points, axis=0)

    def update(self):
        """Measure the held load and work out this frame's lean; call before ``apply``."""
        self.lean_rad = self.hip_shift_m = 0.0
        self.direction = None
        model = self.simulation.model
        model.site_pos[self._root_site] = self._root_site_rest
        held = self.hold is not None and self.hold.held and self.available
        if not held or self.method == "none":
            self._last_shift = 0.0
            return
        data, ids = self.simulation.data, self.simulation.ragdoll.body_ids
        load_mass, load_pos = self.hold.carried_mass_kg, data.xipos[self.hold.body]
        if load_mass <= 0.0:
            return
        offset = (load_pos - self.centre_of_mass(with_load=False))[:2]
        distance = np.linalg.norm(offset)
        if distance < 1e-6:
            return
        self.direction = np.append(offset / distance, 0.0)
        pivot = data.xpos[ids[self.spine]]
        whole_body = self.method in ("whole_body", "whole_body_legs")
        if whole_body:
            body_mass = self.masses.sum()
            com_shift = load_mass * distance / (body_mass + load_mass)
            moved_mass = body_mass - 0.5 * self.masses[self.legs].sum() + load_mass
            hip_shift = com_shift * (body_mass + load_mass) / moved_mass * WHOLE_BODY_HIP_SHARE
            upper_mass = self.masses[self.upper].sum()
            upper_com = self.masses[self.upper] @ data.xipos[ids[self.upper]] / upper_mass
            leverage = (upper_mass * max(upper_com[2] - pivot[2], 0.05)
                        + load_mass * max(load_pos[2] - pivot[2], 0.05))
            lean = (1.0 - WHOLE_BODY_HIP_SHARE) * com_shift * (body_mass + load_mass) / leverage
        else:
            hip_shift = load_mass * distance / (self.masses[0] + load_mass)
            spine_height = max(data.xipos[ids[self.spine]][2] - pivot[2], 0.05)
            lean = 0.5 * hip_shift / spine_height
        if whole_body:
            hip_shift += self._balance_feedback()
        if self.method == "whole_body_legs":
            most = SHIFT_SPEED_MS * self.simulation.ragdoll.frame_dt_s
            hip_shift = np.clip(hip_shift, self._last_shift - most, self._last_shift + most)
        else:
            root_rotation = data.xmat[ids[0]].reshape(3, 3)
            model.site_pos[self._root_site] = (self._root_site_rest
                                               + root_rotation.T @ (self.direction * hip_shift))
        self.hip_shift_m = self._last_shift = float(hip_shift)
        self.lean_rad = float(min(lean, MAX_LEAN_RAD))

    def _balance_feedback(self):
        """Extra pelvis shift (m) that grows while the combined centre of mass is outside the
        support on the load's side, and fades once it is back inside."""
        outside, centre = self._support()
        ahead = (centre is not None and np.isfinite(outside) and outside > 0.0 and np.dot(
            self.centre_of_mass()[:2] - centre, self.direction[:2]) > 0.0)
        if ahead:
            self._extra_shift = min(self._extra_shift + FEEDBACK_GAIN * outside
                                    * self.hold.carried_share, MAX_FEEDBACK_M)
        else:
            self._extra_shift *= FEEDBACK_DECAY
        return self._extra_shift

    def apply(self, target):
        """``target`` with this frame's posture: with ``whole_body_legs`` the pelvis moved back
        by the hip shift (and down so the knees bend, the legs solved so the feet stay where
        the animation has them), then spine and chest turned away from the load."""
        if self.method == "whole_body_legs" and self.hip_shift_m > 0.0 and self.leg_chains:
            target = self._shift_pelvis(target)
        if not self.lean_rad:
            return target
        data, ids = self.simulation.data, self.simulation.ragdoll.body_ids
        layout = self.simulation.ragdoll.layout
        rest_local = layout.rest_local()
        axis_world = np.cross(self.direction, [0.0, 0.0, 1.0])
        joint_quat = target.joint_quat.copy()
        joints = [b for b in (self.spine, self.chest) if b is not None]
        for body in joints:
            frame = data.xmat[ids[layout.parents[body]]].reshape(3, 3) @ rest_local[body, :3, :3]
            turn = quat_from_matrix(_axis_angle_matrix(frame.T @ axis_world,
                                                       self.lean_rad / len(joints)))
            joint_quat[..., body - 1, :] = quat_multiply(turn, joint_quat[..., body - 1, :])
        return type(target)(joint_quat, target.root_pos, target.root_quat, target.com_pos)

    def _shift_pelvis(self, target):
        """``target`` (one frame) with the pelvis moved back along the load's direction by
        the hip shift and down by the drop that keeps each knee where the animation has it
        (the thigh turns about the knee; at most MAX_DROP_PER_SHIFT times the shift) or that
        lets every leg reach its ankle, if more, and each leg's thigh and shin turned
        (two-bone IK in the animated knee's plane) so the ankle and foot keep their animated
        world frames."""
        ragdoll = self.simulation.ragdoll
        world = body_frames(ragdoll.layout, self._rest_local, target)
        back = -self.direction * self.hip_shift_m
        keep, reach = [], 0.0
        for thigh, shin, foot in self.leg_chains:
            hip, knee, ankle = world[thigh, :3, 3] + back, world[shin, :3, 3], world[foot, :3, 3]
            upper = np.linalg.norm(knee - world[thigh, :3, 3])
            longest = (upper + np.linalg.norm(ankle - knee)) * (1.0 - 1e-3)
            keep.append(_drop_to_within(hip - knee, upper))
            reach = max(reach, _drop_to_within(hip - ankle, longest))
        drop = float(max(min(max(keep), MAX_DROP_PER_SHIFT * self.hip_shift_m), reach, 0.0))
        self.pelvis_drop_m = drop
        moved = world.copy()
        moved[:, :3, 3] += back - np.array([0.0, 0.0, drop])
        facing = np.append(self.simulation.facing_xy(), 0.0)
        for thigh, shin, foot in self.leg_chains:
            hip, knee, ankle = (world[body, :3, 3] for body in (thigh, shin, foot))
            axis = (ankle - hip) / max(np.linalg.norm(ankle - hip), 1e-9)
            bend = knee - hip - np.dot(knee - hip, axis) * axis
            if np.linalg.norm(bend) < STRAIGHT_LEG_M:
                bend = facing
            _two_bone(moved, thigh, shin, foot, world[foot, :3, 3], bend)
            for body in self._below(foot):
                moved[body] = world[body]
        return target_from_bodies(ragdoll, moved)

    def _below(self, body):
        """``body`` and every body under it (parents first)."""
        found = [body]
        for child, parent in enumerate(self.simulation.ragdoll.layout.parents):
            if parent in found:
                found.append(child)
        return found


def _drop_to_within(offset, length):
    """How far (m) a point at ``offset`` (3,) above another must go down to be ``length`` from
    it (negative: it may rise); as far as its height when it is that far off sideways."""
    across = min(float(np.linalg.norm(offset[:2])), length)
    return float(offset[2] - np.sqrt(length**2 - across**2))


def _two_bone(frames, thigh, shin, foot, goal, bend):
    """Turn the ``thigh`` and ``shin`` frames of ``frames`` ((nb, 4, 4), world, changed in
    place) so the ankle (the ``foot`` body's start) reaches ``goal`` (3,), as near as the leg
    reaches, the knee going toward ``bend`` (3,) off the hip-to-ankle line; the shin starts at
    the new knee."""
    hip, knee, ankle = (frames[body, :3, 3].copy() for body in (thigh, shin, foot))
    upper, lower = np.linalg.norm(knee - hip), np.linalg.norm(ankle - knee)
    reach = np.clip(np.linalg.norm(goal - hip), abs(upper - lower) + 1e-6, upper + lower - 1e-6)
    axis = (goal - hip) / max(np.linalg.norm(goal - hip), 1e-9)
    bend = bend - np.dot(bend, axis) * axis
    bend = bend / max(np.linalg.norm(bend), 1e-9)
    along = (upper**2 - lower**2 + reach**2) / (2.0 * reach)
    new_knee = hip + axis * along + bend * np.sqrt(max(upper**2 - along**2, 0.0))
    new_ankle = hip + axis * reach
    for body, start, end, old_start, old_end in ((thigh, hip, new_knee, hip, knee),
                                                 (shin, new_knee, new_ankle, knee, ankle)):
        turn = rotation_onto((old_end - old_start) / np.linalg.norm(old_end - old_start),
                             (end - start) / np.linalg.norm(end - start))
        frames[body, :3, :3] = turn @ frames[body, :3, :3]
        frames[body, :3, 3] = start
