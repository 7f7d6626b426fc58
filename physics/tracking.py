"""Record a simulation frame by frame, then measure how well it followed its targets."""

import mujoco
import numpy as np

from .environment import ENVIRONMENT_GROUP
from .transforms import matrix_from_quat, quat_angle, rigid

# The ragdoll counts as fallen when its root is lower than this fraction of the root height
# the animation asks for at that frame (so crouching in the animation is not a fall).
FALL_HEIGHT_FRACTION = 0.5
# The root counts as having left the animation when it is farther from the animation's than
# this many times the character's reach (Simulation.reach_m, ~1 m for an adult) before any
# fall (held back by another character, or drifting); as diverged when it rises that far
# above the animation's root, or moves faster than MAX_ROOT_SPEED_MS: no fall, push or hit
# of the samples comes near either.
DIVERGED_REACH_MULTIPLE = 1.5
MAX_ROOT_SPEED_MS = 20.0
# Feet count as supporting while their lowest point is this close to the ground (m).
SUPPORT_HEIGHT_M = 0.08


class TrackingLog:
    """Raw per-frame state of one simulation; every measure is computed afterwards in bulk.

    Recording costs a few array copies per frame, so it does not slow the bake down.

    Args:
        simulation: physics.simulation.Simulation to record.
        frames: (F,) frame numbers that will be recorded, in order.
    """

    def __init__(self, simulation, frames):
        ragdoll, data = simulation.ragdoll, simulation.data
        self.simulation = simulation
        self.frames = np.asarray(frames)
        count = len(self.frames)
        self._bodies = ragdoll.body_ids
        self._feet = ragdoll.foot_geoms
        self._root = ragdoll.root_qpos_adr
        self._root_dof = ragdoll.root_dof_adr
        self._own_geom = ragdoll.own_geom_mask()
        self.qpos = np.empty((count, data.qpos.size))
        self.qvel = np.empty((count, data.qvel.size))
        self.actuator_force = np.empty((count, data.actuator_force.size))
        self.body_pos = np.empty((count, len(self._bodies), 3))
        self.body_quat = np.empty((count, len(self._bodies), 4))
        self.foot_pos = np.empty((count, len(self._feet), 3))
        self.foot_axis = np.empty((count, len(self._feet), 3))
        self.deepest_contact_m = np.zeros(count)
        self.body_com = np.empty((count, len(self._bodies), 3))
        self.held_com = np.full((count, 3), np.nan)
        self.held_mass_kg = np.zeros(count)
        self.external_force_n = np.zeros((count, 3))
        self.external_torque_nm = np.zeros((count, 3))
        self.ground_force_n = np.zeros(count)
        self.sole_contact = np.zeros((count, len(self._feet)), dtype=bool)
        self._is_sole = np.full(ragdoll.model.ngeom, -1)
        self._is_sole[self._feet] = np.arange(len(self._feet))
        self._ground = ragdoll.model.geom_group == ENVIRONMENT_GROUP
        self._contact_force = np.zeros(6)
        self.recorded = 0

    def record(self):
        """Copy the simulation's current state as the next frame."""
        data, index = self.simulation.data, self.recorded
        self.qpos[index] = data.qpos
        self.qvel[index] = data.qvel
        self.actuator_force[index] = data.actuator_force
        self.body_pos[index] = data.xpos[self._bodies]
        self.body_quat[index] = data.xquat[self._bodies]
        self.foot_pos[index] = data.geom_xpos[self._feet]
        self.foot_axis[index] = data.geom_xmat[self._feet][:, 2::3]
        contacts = data.contact
        own = self._own_geom[contacts.geom[:data.ncon]].any(axis=1)
        self.deepest_contact_m[index] = -min(0.0, float(contacts.dist[:data.ncon][own].min(
            initial=0.0)))
        self.body_com[index] = data.xipos[self._bodies]
        hold = self.simulation.hold
        if hold is not None and hold.held:
            self.held_com[index] = data.xipos[hold.body]
            self.held_mass_kg[index] = hold.carried_mass_kg
        self._record_help(index)
        self.recorded += 1

    def _record_help(self, index):
        """The external wrench on the character and the ground's vertical force on it: on
        every body that touches the ground or a collider (soles, hands, knees, back), not the
        load it carries or a ball.

        Joint actuators and joint damping act between bodies; only the root pin, the bone
        pins and the root's own damping act from outside, and they are exactly the
        generalized force on the free joint: its translation dofs (world frame) hold the
        external force, its rotation dofs (root frame) the torque about the root.
        """
        data, model, dof = self.simulation.data, self.simulation.model, self._root_dof
        if data.time > 0.0:  # at the reset pose no step, and no control, has acted yet
            external = data.qfrc_actuator[dof:dof + 6] + data.qfrc_damper[dof:dof + 6]
            self.external_force_n[index] = external[:3]
            root = self.simulation.ragdoll.body_ids[0]
            self.external_torque_nm[index] = data.xmat[root].reshape(3, 3) @ external[3:]
        if not data.ncon:
            return
        pairs = data.contact.geom[:data.ncon]
        vertical = 0.0
        for first, second in ((0, 1), (1, 0)):
            soles = self._is_sole[pairs[:, first]]
            touching = soles >= 0
            self.sole_contact[index, soles[touching]] = True
            supporting = self._own_geom[pairs[:, first]] & self._ground[pairs[:, second]]
            for contact in np.flatnonzero(supporting):
                mujoco.mj_contactForce(model, data, int(contact), self._contact_force)
                frame = data.contact.frame[contact].reshape(3, 3)
                vertical += abs(float(frame.T @ self._contact_force[:3] @ [0.0, 0.0, 1.0]))
        self.ground_force_n[index] = vertical

    def body_world(self):
        """(F, nb, 4, 4) rigid world transform of each body at each recorded frame."""
        return rigid(matrix_from_quat(self.body_quat), self.body_pos)

    def joint_error_rad(self, targets):
        """(F, nb-1) angle between simulated and target joint rotations, radians."""
        adr = self.simulation.ragdoll.joint_qpos_adr[:, None] + np.arange(4)
        return quat_angle(self.qpos[:, adr], targets.joint_quat)

    def joint_torque_nm(self):
        """(F, nb-1) norm of each joint's control torque (servo, feed-forward, damping), N*m."""
        simulation = self.simulation
        dofs = simulation.ragdoll.joint_dof_adr[:, None] + np.arange(3)
        torque = (self.actuator_force[:, simulation.joint_force_index]
                  + self.actuator_force[:, simulation.motor_force_index]
                  - simulation.joint_kd[:, None] * self.qvel[:, dofs])
        return np.linalg.norm(torque, axis=-1)

    def root_position_error_m(self, targets):
        """(F,) distance between the simulated and the animated root position, metres."""
        root = self._root
        return np.linalg.norm(self.qpos[:, root:root + 3] - targets.root_pos, axis=-1)

    def trunk_body(self):
        """Body index of the trunk: the chest, else the spine, else the root (0)."""
        roles = self.simulation.ragdoll.layout.roles
        return next((roles.index(role) for role in ("chest", "spine") if role in roles), 0)

    def trunk_lean_rad(self):
        """(F,) tilt of the simulated trunk away from upright, radians.

        Upright is the trunk's rest orientation: the trunk axis that points up (world +Z) in
        the rest pose is followed, and its angle to +Z is the lean (0 when standing as in
        rest, pi/2 lying down). Defined at every frame, with or without a load.
        """
        layout, body = self.simulation.ragdoll.layout, self.trunk_body()
        rest = layout.skeleton.rest_world[layout.bones[body], :3, :3]
        up_local = rest.T @ np.array([0.0, 0.0, 1.0])
        up = matrix_from_quat(self.body_quat[:, body]) @ up_local
        return np.arccos(np.clip(up[:, 2], -1.0, 1.0))

    def centre_of_mass(self):
        """(F, 3) world centre of mass of the ragdoll, plus the part of what the hands held
        that they carried (Simulation.hold: ``carried_mass_kg``) at frames it was held."""
        masses = self.simulation.model.body_mass[self._bodies]
        moment, mass = np.einsum("b,fbi->fi", masses, self.body_com), np.full(
            len(self.frames), masses.sum())
        held = ~np.isnan(self.held_com[:, 0])
        if held.any():
            held_mass = self.held_mass_kg[held]
            moment[held] += held_mass[:, None] * self.held_com[held]
            mass[held] += held_mass
        return moment / mass[:, None]

    def com_support_distance_m(self):
        """(F,) horizontal distance of the centre of mass outside the feet's support, metres.

        The support is the convex hull of the foot and toe capsules within
        SUPPORT_HEIGHT_M of the ground, grown by their radius; 0 while the centre of
        mass is over it (for all frames at once). NaN at frames with no foot on the ground,
        and for rigs without feet.
        """
        count = len(self.frames)
        if not len(self._feet):
            return np.full(count, np.nan)
        model = self.simulation.model
        half_length, radius = model.geom_size[self._feet, 1], model.geom_size[self._feet, 0]
        offset = self.foot_axis * half_length[:, None]
        ends = np.stack([self.foot_pos + offset, self.foot_pos - offset], axis=2)
        touching = ends[..., 2].min(axis=2) - radius < SUPPORT_HEIGHT_M
        points = ends[..., :2].reshape(count, -1, 2)
        valid = np.repeat(touching, 2, axis=1)
        outside = _distance_outside_hulls(points, valid, self.centre_of_mass()[:, :2])
        grown = np.where(touching, radius, 0.0).max(axis=1)
        return np.where(valid.any(axis=1), np.maximum(outside - grown, 0.0), np.nan)

    def lowest_foot_point_m(self):
        """(F,) lowest z of any foot or toe capsule surface (NaN without feet), metres."""
        if not len(self._feet):
            return np.full(len(self.frames), np.nan)
        model = self.simulation.model
        half_length, radius = model.geom_size[self._feet, 1], model.geom_size[self._feet, 0]
        lowest = self.foot_pos[..., 2] - np.abs(self.foot_axis[..., 2]) * half_length - radius
        return lowest.min(axis=1)

    def summary(self, targets):
        """Report fields (plain Python types, ready for JSON), measured against ``targets``."""
        errors = self.joint_error_rad(targets)
        heights = self.qpos[:, self._root + 2]
        fallen = heights < FALL_HEIGHT_FRACTION * targets.root_pos[:, 2]
        fall_frame = int(self.frames[np.argmax(fallen)]) if fallen.any() else None
        root_error = self.root_position_error_m(targets)
        limit = DIVERGED_REACH_MULTIPLE * self.simulation.reach_m
        standing = self.frames < fall_frame if fall_frame is not None else True
        away = (root_error > limit) & standing
        speed = np.linalg.norm(self.qvel[:, self._root_dof:self._root_dof + 3], axis=-1)
        diverged = (heights - targets.root_pos[:, 2] > limit) | (speed > MAX_ROOT_SPEED_MS)
        diverged_frame = int(self.frames[np.argmax(diverged)]) if diverged.any() else None
        feet = self.lowest_foot_point_m()
        has_joints = errors.shape[1] > 0
        per_frame = errors.mean(axis=1) if has_joints else np.zeros(len(self.frames))
        torque = self.joint_torque_nm()
        support = self.com_support_distance_m()
        return {
            "tracking": {
                "mean_joint_error_rad": float(errors.mean()) if has_joints else 0.0,
                "max_joint_error_rad": float(errors.max()) if has_joints else 0.0,
                "per_frame_mean_joint_error_rad": [round(float(e), 6) for e in per_frame],
                "mean_root_position_error_m": float(root_error.mean()),
                "max_root_position_error_m": float(root_error.max()),
            },
            "root_height_m": {"min": float(heights.min()), "max": float(heights.max())},
            "lowest_foot_point_m": None if np.isnan(feet).all() else float(np.nanmin(feet)),
            "mean_joint_torque_nm": float(torque.mean()) if has_joints else 0.0,
            "fell": fall_frame is not None,
            "fall_frame": fall_frame,
            "diverged": diverged_frame is not None,
            "diverged_frame": diverged_frame,
            "divergence_limit_m": limit,
            "left_animation_frame": int(self.frames[np.argmax(away)]) if away.any() else None,
            "max_root_speed_ms": float(speed.max()) if len(speed) else 0.0,
            "per_frame": {
                "root_height_m": _rounded(heights),
                "animated_root_height_m": _rounded(targets.root_pos[:, 2]),
                "root_position_error_m": _rounded(root_error),
                "joint_torque_nm": _rounded(torque.mean(axis=1) if has_joints
                                            else np.zeros(len(self.frames))),
                "trunk_lean_rad": _rounded(self.trunk_lean_rad()),
                "com_support_distance_m": _rounded(support),
            },
            "bones": {
                name: {"mean_error_rad": float(errors[:, joint].mean()),
                       "max_error_rad": float(errors[:, joint].max()),
                       "mean_torque_nm": float(torque[:, joint].mean())}
                for joint, name in enumerate(self.simulation.ragdoll.layout.names[1:])},
        }


def _distance_outside_hulls(points, valid, query, eps=1e-12):
    """(F,) distance of ``query`` (F, 2) outside the convex hull of the valid ``points``.

    Vectorised over frames: every pair of valid points (F, n, 2) is tried as a hull edge (all
    other valid points on its left) and as the segment nearest to the query. Inf where a
    frame has no valid point; 0 inside a hull with area.
    """
    n = points.shape[1]
    first, second = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    first, second = first.ravel(), second.ravel()
    start, edge = points[:, first], points[:, second] - points[:, first]
    pair = valid[:, first] & valid[:, second]
    to_points = points[:, None, :, :] - start[:, :, None, :]
    side = edge[..., None, 0] * to_points[..., 1] - edge[..., None, 1] * to_points[..., 0]
    left = np.all((side >= -eps) | ~valid[:, None, :], axis=2)
    hull_edge = pair & (first != second) & left & (np.abs(edge).sum(axis=-1) > eps)
    area = np.any(pair[..., None] & valid[:, None, :] & (np.abs(side) > eps), axis=(1, 2))
    to_query = query[:, None, :] - start
    query_side = edge[..., 0] * to_query[..., 1] - edge[..., 1] * to_query[..., 0]
    inside = area & np.all((query_side >= -eps) | ~hull_edge, axis=1)
    t = np.clip(np.einsum("fpi,fpi->fp", to_query, edge)
                / np.maximum(np.einsum("fpi,fpi->fp", edge, edge), eps), 0.0, 1.0)
    gap = np.linalg.norm(to_query - t[..., None] * edge, axis=-1)
    nearest = np.where(pair, gap, np.inf).min(axis=1)
    return np.where(inside, 0.0, nearest)


def _rounded(values, digits=6):
    """(F,) floats as a JSON-ready list rounded to ``digits``; NaN becomes None."""
    return [None if np.isnan(v) else round(float(v), digits) for v in values]
