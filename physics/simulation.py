"""Step a ragdoll so that it follows target poses, one animation frame at a time."""

import numpy as np

from . import config as cfg
from . import segments
from .support import (ASSIST_SETTLE_PER_S, LEG_JOINT_DAMPING, LEG_JOINT_STIFFNESS,
                      LEG_SPRING_LEAD_S, GroundSupport, find_legs)
from .transforms import (matrix_from_quat, quat_conjugate, quat_exp, quat_from_matrix,
                         quat_log, quat_multiply, quat_nlerp, rigid)
from .targets import TargetPose, target_from_bodies, target_from_world
from .world import World

__all__ = ["Simulation", "TargetPose", "simulate_world", "target_from_bodies",
           "target_from_world"]


def simulate_world(world_model, configs):
    """One Simulation per character of ``world_model``, all sharing one physics.world.World.

    Args:
        world_model: physics.model_builder.WorldModel.
        configs: one physics.config.RagdollConfig per character.
    """
    world = World(world_model.model, world_model.substeps)
    return [Simulation(ragdoll, config, world)
            for ragdoll, config in zip(world_model.characters, configs, strict=True)]


class Simulation:
    """The control that makes one ragdoll track targets, and its state in a World.

    Args:
        ragdoll: physics.model_builder.RagdollModel (gains are written into its MjModel).
        config: physics.config.RagdollConfig.
        world: the physics.world.World the ragdoll lives in, shared with the other characters
            of its model; None makes a world of its own (a model built with build_model).
    """

    def __init__(self, ragdoll, config, world=None):
        self.ragdoll = ragdoll
        self.model = ragdoll.model
        self.world = World(self.model, ragdoll.substeps) if world is None \
            else world
        self.world.simulations.append(self)
        self.config = config
        self._substep_fractions = (np.arange(ragdoll.substeps) + 0.5) / ragdoll.substeps
        self._ctrl_shape = (ragdoll.substeps, self.model.nu)
        self._joint_ctrl = self.model.actuator_ctrladr[ragdoll.joint_actuators][:, None] + np.arange(4)
        self._motor_ctrl = self.model.actuator_ctrladr[ragdoll.joint_motors]
        self._root_quat_ctrl = self.model.actuator_ctrladr[ragdoll.root_rotation_actuator] + np.arange(4)
        self._root_pos_ctrl = self.model.actuator_ctrladr[ragdoll.root_position_actuators]
        self._root_spin_ctrl = self.model.actuator_ctrladr[ragdoll.root_spin_motors]
        self._pin_ctrl = self.model.actuator_ctrladr[ragdoll.pin_actuators]
        self._leg_ctrl = self.model.actuator_ctrladr[ragdoll.leg_springs]
        self._limb_ctrl = self.model.actuator_ctrladr[ragdoll.limb_supports]
        self.joint_force_index = self.model.actuator_outadr[ragdoll.joint_actuators][:, None] + np.arange(3)
        self.motor_force_index = self.model.actuator_outadr[ragdoll.joint_motors]
        self.features = []
        # While set (a get-up), the root pin's share (0..1) whatever the contacts: no more
        # while the limbs lie on the ground than while the feet stand on it; set_help_limit.
        self.help_limit = None
        self._reach_m = None
        legs = find_legs(ragdoll.layout) if ragdoll.layout.humanoid else []
        self.support = GroundSupport(self, legs) if legs else None
        self.apply_gains(config)

    @property
    def data(self):
        """The MjData this ragdoll lives in (its world's, shared with other characters)."""
        return self.world.data

    @property
    def frame(self):
        """The animation frame the state belongs to (None before a reset)."""
        return self.world.frame

    # --- gains -------------------------------------------------------------------------

    def apply_gains(self, config, keep_base=False, weight_support=None):
        """Write the gains of ``config`` into the model; takes effect at the next step.

        Each joint's torque is ``clamp(kp*error, max_torque) + kd*(target velocity -
        velocity)``: the pose spring is limited by the joint's strength, the damping is not
        (it is integrated implicitly; a clamped damper chatters and destabilises light
        bodies such as feet and toes). The root's orientation is damped the same way.

        While the stance legs' springs carry the body (physics.support), the leg joints
        keep support.LEG_JOINT_STIFFNESS and LEG_JOINT_DAMPING of their kp and kd at assist
        0, rising in proportion to the assist to the full gains at assist 1, and full during
        a get-up (set_help_limit).

        With ``keep_base`` the change is temporary (the weak balance scaling the strengths)
        and ``base_config`` keeps the user's gains. ``weight_support`` overrides the pin
        strength that scales the pin's weight support (default: ``config.pin_strength``).

        Only gains change here; a change of mass, physics rate or pinned bones needs a new
        model (see RagdollConfig.structure_key).
        """
        self.config = config
        if not keep_base:
            self.base_config = config
        layout, model, ragdoll = self.ragdoll.layout, self.model, self.ragdoll
        names = layout.names
        control_mass = layout.control_mass_kg[1:]
        strength = layout.strength_nm[1:]
        multiplier = np.array([config.bone_gain.get(name, 1.0) for name in names[1:]])
        damping = multiplier.copy()
        for feature in self.features:
            feature.scale_gains(self, multiplier, damping)
        stiffness = multiplier.copy()
        if (self.support is not None and self.base_config.pin_strength > 0.0
                and self.help_limit is None):
            carried = 1.0 - config.assist
            legs = self.support.leg_joints
            stiffness[legs] *= 1.0 - (1.0 - LEG_JOINT_STIFFNESS) * carried
            damping[legs] *= 1.0 - (1.0 - LEG_JOINT_DAMPING) * carried
        kp = config.kp * control_mass * stiffness
        kd = config.kd * control_mass * damping
        kd = np.maximum(kd, cfg.MIN_DAMPING_RATIO * 2.0 * np.sqrt(
            kp * self.ragdoll.joint_inertia_kgm2))
        limit = self.damping_limit()
        if not keep_base:
            self.damping_capped = tuple(name for name, wanted, most
                                        in zip(names[1:], kd, limit) if wanted > most)
        kd = np.minimum(kd, limit)
        strongest = strength.max() if strength.size else 1.0
        torque = config.max_torque_nm * strength / strongest * multiplier
        self._set_servo(ragdoll.joint_actuators, kp, 0.0, np.zeros_like(kp), torque)
        model.dof_damping[ragdoll.joint_dof_adr[:, None] + np.arange(3)] = kd[:, None]
        self.joint_kd = kd

        balance = config.pin_strength if weight_support is None else weight_support
        self._pin_strengths = (config.pin_strength, balance)
        if self.support is None:
            config = config.with_values(assist=1.0, turn_assist=1.0)
        if self.support is not None:
            self.support.set_share(balance * (1.0 - config.assist),
                                   balance * (1.0 - max(config.assist, config.turn_assist)),
                                   balance * (1.0 - config.assist) * config.leg_pull)
        self._root_assist = self._root_assist_key = None
        self.write_root_pin(config.assist if self.help_limit is None else self.help_limit)

        omega = 2.0 * np.pi * cfg.PIN_FREQUENCY_HZ
        weights = np.array([config.bone_pin.get(names[b], 0.0) for b in ragdoll.pin_bodies])
        pin_mass = layout.masses_kg[ragdoll.pin_bodies]
        for body, actuators, weight, body_mass in zip(ragdoll.pin_bodies, ragdoll.pin_actuators,
                                                      weights, pin_mass):
            k = weight * body_mass * omega**2
            c = weight * 2.0 * cfg.PIN_DAMPING_RATIO * body_mass * omega
            limit = weight * cfg.PIN_MAX_FORCE_BODY_WEIGHTS * body_mass * cfg.GRAVITY_MS2
            self._set_servo(actuators, k, c, -limit, limit)
        self._pin_feedforward = 2.0 * cfg.PIN_DAMPING_RATIO / omega

    def set_help_limit(self, limit):
        """Hold the root pin's share at ``limit`` (0..1) whatever the contacts, or None to give
        it back to the assist and the contacts (a get-up through the limbs). While it is held
        the leg joints have their full gains: a get-up pushes the body up through its hips
        and knees, mostly with no sole on the ground for the legs' springs to push from."""
        if limit == self.help_limit:
            return
        self.help_limit = limit
        self.apply_gains(self.config, keep_base=self.config is not self.base_config)

    def write_root_pin(self, assist):
        """Write the root pin's gains for the share ``assist`` (0..1) of the root wrench it
        applies from outside (the stance legs produce the rest; physics.support)."""
        if (assist, self.help_limit) == self._root_assist_key:
            return
        self._root_assist_key = (assist, self.help_limit)
        self._root_assist = assist
        ragdoll, model = self.ragdoll, self.model
        strength, balance = self._pin_strengths
        mass = ragdoll.layout.subtree_mass_kg[0]
        omega = 2.0 * np.pi * cfg.PIN_FREQUENCY_HZ
        pin = strength * assist
        turn = strength * max(assist, self.config.turn_assist)
        k_rot = turn * ragdoll.root_inertia_kgm2 * omega**2
        c_rot = turn * 2.0 * cfg.PIN_DAMPING_RATIO * ragdoll.root_inertia_kgm2 * omega
        self._set_servo([ragdoll.root_rotation_actuator], k_rot, 0.0, 0.0,
                        k_rot * cfg.PIN_MAX_TORQUE_ERROR_RAD)
        model.dof_damping[ragdoll.root_dof_adr + 3:ragdoll.root_dof_adr + 6] = c_rot
        # The animation's spin is fed forward as the joints' is: motors outside the servo's
        # clamp, by the damping (which acts on the root's absolute spin). A lead on the
        # setpoint, inside the clamp, let no spin faster than the clamp over the damping
        # (3.9 rad/s) be followed: the corpus's dance_a lagged 135 degrees and unwound. In a
        # get-up the lead stays inside the clamp: fed forward, the turn from sitting onto
        # hands and knees popped the generated Rigify rig's pelvis up at 1.65 m/s (1.5 allowed).
        getting_up = self.help_limit is not None
        self._root_rot_feedforward = c_rot / k_rot if getting_up and k_rot > 0 else 0.0
        self._root_spin_damping = 0.0 if getting_up else c_rot
        k_lin = pin * mass * omega**2
        c_lin = pin * 2.0 * cfg.PIN_DAMPING_RATIO * mass * omega
        f_max = pin * cfg.PIN_MAX_FORCE_BODY_WEIGHTS * mass * cfg.GRAVITY_MS2
        self._set_servo(ragdoll.root_position_actuators, k_lin, c_lin, -f_max, f_max)
        model.actuator_biasprm[ragdoll.root_position_actuators, 0] = 0.0
        model.actuator_biasprm[ragdoll.root_position_actuators[2], 0] = (
            balance * assist * cfg.PIN_WEIGHT_SUPPORT * mass * cfg.GRAVITY_MS2)

    def damping_limit(self):
        """(nb-1,) most joint damping the timestep keeps stable, N*m*s/rad.

        The damping is implicit, but the contacts are solved against the explicit
        acceleration of the damped velocity error, so a damping far above the joint's
        inertia per step (``dt * kd`` over its smallest effective inertia, kg*m^2) makes the
        ground kick the body away: kd 10000 launched the sample walk 20 m up. The limit,
        cfg.MAX_DAMPING_STEP_RATIO inertias per step, is above what the default kd asks of any
        joint of the sample humanoid at any allowed physics rate.
        """
        dofs = self.ragdoll.joint_dof_adr[:, None] + np.arange(3)
        inertia = 1.0 / self.model.dof_invweight0[dofs].max(axis=1)
        return cfg.MAX_DAMPING_STEP_RATIO * inertia / self.model.opt.timestep

    def _set_servo(self, actuators, kp, kd, force_min, force_max):
        model = self.model
        model.actuator_gainprm[actuators, 0] = kp
        model.actuator_biasprm[actuators, 1] = -np.asarray(kp)
        model.actuator_biasprm[actuators, 2] = -np.asarray(kd)
        model.actuator_forcerange[actuators, 0] = force_min
        model.actuator_forcerange[actuators, 1] = force_max

    # --- state ---------------------------------------------------------------------------

    def reset(self, frame, target):
        """Put the ragdoll (alone in its world) in the target pose, at rest, at ``frame``."""
        self.world.reset(frame, [target])

    def place(self, target):
        """Write the target pose (one frame) into the state; physics.world.World.reset's part."""
        qpos, root = self.data.qpos, self.ragdoll.root_qpos_adr
        qpos[root:root + 3] = target.root_pos
        qpos[root + 3:root + 7] = target.root_quat
        qpos[self.ragdoll.joint_qpos_adr[:, None] + np.arange(4)] = target.joint_quat
        if self.support is not None:
            self.support.reset()

    def apply_impulse(self, body, impulse_ns):
        """Give a body a linear impulse (N*s, world frame) at its centre of mass.

        It is applied as a force over the first physics step of the next frame.
        """
        self.world.impulses.append((int(self.ragdoll.body_ids[body]),
                                    np.asarray(impulse_ns, dtype=float)))

    def step_frame(self, target, next_target, inputs=None):
        """Advance one animation frame, tracking from ``target`` (now) to ``next_target``.

        The features' hooks run first, given this frame's animated ``inputs`` ({name: value},
        e.g. a load's ``grab``, which attaches, keeps or releases its hold). The ragdoll must
        be alone in its world (else step the World).

        Raises:
            RagdollError: when MuJoCo reports an unstable state or the state is not finite.
        """
        self.world.step_frame([target], [next_target], [inputs or {}])

    def before_frame(self, target, next_target, inputs):
        """Run the features' hooks before a frame; World.step_frame's part.

        Returns:
            (target, next target) as the features changed them, and what to call after every
            physics step of the frame (None when no feature watches the steps).
        """
        for feature in self.features:
            target, next_target = feature.before_frame(self, target, next_target, inputs)
        watchers = [watcher for watcher in (feature.substep_watcher(self)
                                            for feature in self.features) if watcher]
        if len(watchers) > 1:
            def after_substep():
                for watcher in watchers:
                    watcher()
            return target, next_target, after_substep
        return target, next_target, watchers[0] if watchers else None

    def others(self):
        """The other characters' Simulations in this world."""
        return [other for other in self.world.simulations if other is not self]

    @property
    def reach_m(self):
        """Farthest any of this ragdoll's capsules reaches from its root in the rest pose, m."""
        if self._reach_m is None:
            layout = self.ragdoll.layout
            rest = layout.skeleton.rest_world[layout.bones]
            tails = rest[:, :3, 3] + rest[:, :3, 1] * layout.lengths_m[:, None]
            ends = np.concatenate([rest[:, :3, 3], tails]) - rest[0, :3, 3]
            self._reach_m = float(np.linalg.norm(ends, axis=1).max() + layout.radii_m.max())
        return self._reach_m

    def near_another(self):
        """Whether another character is close enough to touch this one now (roots within the
        sum of their reaches)."""
        xpos, own = self.data.xpos, self.ragdoll.body_ids[0]
        return any(np.linalg.norm(xpos[other.ragdoll.body_ids[0]] - xpos[own])
                   < self.reach_m + other.reach_m for other in self.others())

    def after_frame(self):
        """Let the features see the frame just stepped; World.step_frame's part."""
        for feature in self.features:
            feature.after_frame(self)

    def attach(self, features):
        """Hook ``features`` (physics.features.Feature, already in the model) to this ragdoll,
        in order; attach after every character's Simulation of the world exists."""
        for feature in features:
            self.features.append(feature)
            feature.attach(self)

    @property
    def interactive(self):
        """Whether a feature needs the ragdoll stepped one frame at a time."""
        return self.legs_carry or any(feature.interactive for feature in self.features)

    @property
    def legs_carry(self):
        """Whether the stance legs produce part of the root wrench (then every frame's
        control depends on the state, so the ragdoll is stepped one frame at a time)."""
        config = self.base_config
        return (self.support is not None and config.assist < 1.0
                and config.pin_strength > 0.0)

    def add_leg_support(self, rows, target, next_target):
        """Set the stance legs' springs for the coming frame from the state now, add their
        joint torques to its control ``rows`` (substeps, nu), turn the swing legs' hip targets
        by the pelvis's tilt error, and set the root pin's share of the balance; see
        physics.support."""
        if self.legs_carry:
            rows[:, self._motor_ctrl] += self.support.update(target, next_target)
            for joint, turn in self.support.swing_hip_turns(target):
                hip = self._joint_ctrl[joint]
                rows[:, hip] = quat_multiply(turn, rows[:, hip])
            if self.help_limit is not None:
                self.write_root_pin(self.help_limit)
                return
            wanted = self.config.assist if self.support.touching else max(
                self.config.assist, self.support.lost_contact_assist())
            settle = ASSIST_SETTLE_PER_S * self.ragdoll.frame_dt_s
            self.write_root_pin(max(wanted, self._root_assist - settle))

    def feature(self, kind):
        """This ragdoll's first feature of class ``kind``, or None without one."""
        return next((feature for feature in self.features if isinstance(feature, kind)), None)

    @property
    def hold(self):
        """What the hands hold (a feature's ``hold``: ``held``, ``body``,
        ``carried_mass_kg``), or None: the legs' support and the measures add its weight."""
        return next((feature.hold for feature in self.features if feature.hold is not None),
                    None)

    def moved_targets(self, move):
        """(target, next target) of the frame about to be stepped, with the animation moved
        rigidly by ``move`` (4, 4), as the first feature that adapts targets places them
        again (Feature.moved_targets), or None where none does."""
        return next((moved for moved in (feature.moved_targets(self, move)
                                         for feature in self.features) if moved is not None),
                    None)

    def set_mocap_pose(self, collider_name, pose):
        """Place an animated collider (its mocap body) at a rigid world pose (4, 4)."""
        mocap = self.ragdoll.mocap_bodies[collider_name]
        self.data.mocap_pos[mocap] = pose[:3, 3]
        self.data.mocap_quat[mocap] = quat_from_matrix(pose[:3, :3])

    def facing_xy(self):
        """Horizontal direction (2,) the character faces: from its right hip to its left, turned."""
        layout, data = self.ragdoll.layout, self.data
        thighs = {segments.bone_side(name): body for body, (name, role)
                  in enumerate(zip(layout.names, layout.roles)) if role == "thigh"}
        if {"L", "R"} <= set(thighs):
            lateral = (data.xpos[self.ragdoll.body_ids[thighs["L"]]]
                       - data.xpos[self.ragdoll.body_ids[thighs["R"]]])
            facing = np.cross(lateral, [0.0, 0.0, 1.0])[:2]
            if np.linalg.norm(facing) > 1e-6:
                return facing
        return -data.xmat[self.ragdoll.body_ids[0]].reshape(3, 3)[:2, 1]

    def control_gains(self):
        """What control_rows reads besides the targets (the joints' damping, the pins'
        feed-forward leads), as bytes: equal bytes plan equal controls."""
        return (self.joint_kd.tobytes()
                + np.array([self._root_rot_feedforward, self._root_spin_damping,
                           self._pin_feedforward]).tobytes())

    def control_rows(self, target, next_target, out=None):
        """(..., substeps, nu) actuator controls for the frame(s) from ``target`` to ``next_target``.

        Within a frame the servo setpoints move linearly from one pose to the next; the
        target's velocity over the frame is fed forward. Takes one-frame or many-frame
        TargetPoses, so a bake can plan every frame's controls in one vectorised pass.
        With ``out`` (the world's rows) only this ragdoll's columns are written.
        """
        fractions = self._substep_fractions[:, None, None]
        frame_dt = self.ragdoll.frame_dt_s
        rows = np.zeros(target.root_pos.shape[:-1] + self._ctrl_shape) if out is None else out

        # The joints and the root (last) blend and feed their velocity forward alike.
        count = target.joint_quat.shape[-2] + 1
        quats = np.concatenate([target.joint_quat, target.root_quat[..., None, :],
                                next_target.joint_quat, next_target.root_quat[..., None, :]], -2)
        q0, q1 = quats[..., :count, :], quats[..., count:, :]
        blend = quat_nlerp(q0[..., None, :, :], q1[..., None, :, :], fractions)
        omega = quat_log(quat_multiply(quat_conjugate(q0), q1))
        rows[..., self._joint_ctrl] = blend[..., :-1, :]
        rows[..., self._motor_ctrl] = (self.joint_kd[:, None] * omega[..., :-1, :]
                                       / frame_dt)[..., None, :, :]
        lead = quat_exp(omega[..., -1:, :] * self._root_rot_feedforward / frame_dt)
        rows[..., self._root_quat_ctrl] = quat_multiply(blend[..., -1, :], lead)
        spin = quat_log(quat_multiply(q1[..., -1, :], quat_conjugate(q0[..., -1, :])))
        rows[..., self._root_spin_ctrl] = (self._root_spin_damping / frame_dt
                                           * spin)[..., None, :]

        step = next_target.com_pos - target.com_pos
        com = target.com_pos[..., None, :, :] + fractions * step[..., None, :, :]
        lead = (self._pin_feedforward / frame_dt) * step[..., None, :, :]
        rows[..., self._root_pos_ctrl] = com[..., 0, :] + lead[..., 0, :]
        if len(self.ragdoll.pin_bodies):
            pins = self.ragdoll.pin_bodies
            rows[..., self._pin_ctrl] = com[..., pins, :] + lead[..., pins, :]
        if self.support is not None:
            feet, limbs = self.support.feet, self.support.limbs

            def led(measure):
                """``measure`` of the centres of mass at each substep, led by the supports'
                lead times its change over the frame."""
                change = measure(next_target.com_pos) - measure(target.com_pos)
                return measure(com) + (LEG_SPRING_LEAD_S / frame_dt) * change[..., None, :]

            rows[..., self._leg_ctrl] = led(lambda at: np.linalg.norm(
                at[..., feet, :] - at[..., :1, :], axis=-1))
            rows[..., self._limb_ctrl] = led(lambda at: at[..., :1, 2] - at[..., limbs, 2])
        return rows

    def step_controls(self, rows, after_substep=None):
        """Advance the world one frame with controls ``rows`` (substeps, nu); see World."""
        self.world.step_controls(rows, after_substep)

    # --- read-outs -----------------------------------------------------------------------

    def body_world(self):
        """(nb, 4, 4) rigid world transform of each body (bone rest frame), metres."""
        ids = self.ragdoll.body_ids
        return rigid(matrix_from_quat(self.data.xquat[ids]), self.data.xpos[ids])
