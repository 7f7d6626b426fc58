"""Load-dependent posture: lean the trunk so body plus load stays balanced over the feet.

Two methods, so they can be compared:

- ``whole_body`` (ours): the centre of mass of every segment plus the held load is computed
  from the simulation, and the shift the load causes is undone, mostly by moving the pelvis
  back (the root pin's point moves toward the load) and the rest by leaning the trunk (spine
  and chest targets) away from it.
- ``hip_offset`` (the thesis, section 5.4): the hip's centre of mass is taken as shifted
  toward the load by ``m_load * d / (m_hip + m_load)`` (the spine by half of that) and pulled
  onto its animated position, which moves the pelvis back and leans the spine.
"""

import numpy as np

from .transforms import quat_from_matrix, quat_multiply

POSTURE_METHODS = ("whole_body", "hip_offset", "none")
DEFAULT_POSTURE = "whole_body"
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
# Feet count as supporting while their lowest point is this close to the ground (m).
SUPPORT_HEIGHT_M = 0.08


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
        hold: physics.load.Hold of that load.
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
        self._root_site = model.site(simulation.ragdoll.named(f"{layout.names[0]}_com")).id
        self._root_site_rest = model.site_pos[self._root_site].copy()
        self.lean_rad = 0.0
        self.direction = None
        self._extra_shift = 0.0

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
        self.lean_rad = 0.0
        self.direction = None
        model = self.simulation.model
        model.site_pos[self._root_site] = self._root_site_rest
        held = self.hold is not None and self.hold.held and self.available
        if not held or self.method == "none":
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
        if self.method == "whole_body":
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
        if self.method == "whole_body":
            hip_shift += self._balance_feedback()
        root_rotation = data.xmat[ids[0]].reshape(3, 3)
        model.site_pos[self._root_site] = (self._root_site_rest
                                           + root_rotation.T @ (self.direction * hip_shift))
        self.hip_shift_m = float(hip_shift)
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
        """``target`` with this frame's lean: spine and chest turned away from the load."""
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
