"""The ground carries the body through its legs and the limbs on it, instead of an outside pin.

What the root pin applies from outside (physics.simulation: the body's weight, the spring and
damper that pull the pelvis toward the animation, the servo that keeps the trunk's
orientation) is made, for the share ``1 - assist`` (physics.config), by the legs whose soles
touch the ground:

- **height and weight**: each stance leg has an axial spring from the foot's centre of mass
  to the pelvis's (a MuJoCo tendon servo, run at every physics step, as stiff and damped as
  the root pin) that pushes with its share of the weight, the load the hands carry
  included. Its force acts along the line between its ends, so it is internal: the ground
  carries it, or the foot lifts;
- **trunk orientation**, for the share ``1 - turn_assist`` (none by default: the pin keeps
  it, as the legs could not hold up a 30 kg carrier's trunk): the root pin's orientation
  servo, mapped onto the stance legs' joints by the transposed rotational Jacobian of the
  sole (virtual model control: Pratt et al., "Virtual model control: an intuitive approach
  for bipedal locomotion", IJRR 2001; Coros, Beaudoin and van de Panne, "Generalized Biped
  Walking Control", SIGGRAPH 2010), set once per animation frame;
- **the path**, for the share ``leg_pull`` (physics.config): once the body has fallen more
  than PULL_GATE_START_M behind its animation (its centre of mass's lag, low-passed over a
  stride), the stance feet push the centre of mass toward the animation's, through the legs'
  joints by the transposed positional Jacobian of the sole, each foot within a share of the
  friction its measured contact force allows. A body that keeps up is left to its joint
  servos and the pin's share (docs/DESIGN.md, "Motion capture").

- **the other bodies on the ground**: a hand, an elbow, a knee, a thigh or a back
  (LIMB_SUPPORT_ROLES) that touches the ground where the animation has it, or a body below it
  on its limb, on the ground too carries a share of the weight, by a vertical servo between
  the pelvis and the body (a site actuator, run at every physics step, as stiff as the leg
  springs), and pushes its share of the pull. Not during a get-up: its joints at full gains
  and the pin's held share lift the body there, and the limbs' push on top of them popped a
  generated Rigify rig's pelvis up at 1.58 m/s (1.41 without).

- **the swing legs' tilt**, while the pull acts: a leg off the ground swings as the
  animation's does in the world, not relative to a pelvis that has tilted away from the
  animation's (``swing_hip_turns``): its hip's target is turned by the pelvis's tilt error,
  in the pelvis's own heading. A pelvis pitched back by the pull swung the landing foot
  ahead with it, the heel strike braked the body, and it fell further behind (Yin, Loken and
  van de Panne, "SIMBICON: simple biped locomotion control", SIGGRAPH 2007, hold the swing
  hip in the world frame for this reason).

Stance comes from the contacts at the frame's start; in double stance the foot nearer the
centre of mass carries more; with a limb down, the shares put the supports' mean under the
centre of mass. While nothing of the body touches the ground or a collider the pin takes
over (LOST_CONTACT_ASSIST) for as long as a flight lasts (LONGEST_FLIGHT_S), less of it
(BOUNCE_TAKE_OVER) while a foot of the animation is still (a bounce, not a flight of its
own); hands, knees or a back on the ground count as touching, as the crawl and the get-ups
need.
"""

from typing import NamedTuple

import mujoco
import numpy as np

from . import config as cfg
from .environment import ENVIRONMENT_GROUP
from .segments import bone_side
from .transforms import quat_conjugate, quat_exp, quat_log, quat_multiply

# The root pin's share while no sole touches the ground (a flight phase, a foot that missed
# its step): the legs cannot hold the body then. Half of the old pin: the full pin (1)
# jerked the lift sample's 30 kg box out of the hands when a heel left the floor.
LOST_CONTACT_ASSIST = 0.5
# How long the pin keeps that share while nothing touches: a running stride's flight lasts
# 0.1-0.15 s; a body in the air longer is being held there by the pin (the corpus crawl hung
# on it for a second with no hand or knee down, the pin carrying its weight, 0.52 of it over
# the clip), so after LONGEST_FLIGHT_S the share fades to the assist over FLIGHT_FADE_S and
# the body comes down onto its limbs. The crawl's pin fell to 0.38, the run's from 0.88 to
# 0.52, the dances' by a fifth (docs/DESIGN.md, "Motion capture").
LONGEST_FLIGHT_S = 0.15
FLIGHT_FADE_S = 0.1
# While the animation has a foot still (a foot or toe body's centre of mass moving less than
# ANIMATED_STILL_STEP_M horizontally over the frame: the planted-foot detection's own speed,
# physics/feet/planted_feet.py), a body off the ground has bounced off a heel strike and
# comes down onto that foot by itself: the pin takes over only BOUNCE_TAKE_OVER of its share
# then. The animation's own flights (a run's, a jump's, where both feet move) and a foot that
# missed its step keep it all. The bounces made most of the walks' pin force (on the corpus
# walk 34 of its 152 frames, 62% of the mean); with no take-over in them at all, a walk at
# the top gains (kp 100000, kd 10000), whose stiff joints kick the body into hops, left its
# path by 27 and 21 cm (6 and 9 before), at 0.3 by 11 and 8 (docs/DESIGN.md, "Motion capture").
ANIMATED_STILL_STEP_M = 0.01
BOUNCE_TAKE_OVER = 0.3
# How fast the pin's share falls back to the assist once a sole touches again (per second):
# at once, it would drop the body the moment a toe grazes the ground.
ASSIST_SETTLE_PER_S = 10.0
# Natural frequency of the legs' servo on the pelvis's orientation (critically damped). It is
# set once per animation frame, and a servo that fast sampled that slowly overshoots:
# standing still at 24 fps with no assist, 1 Hz and above fell within 4 s, 0.5 Hz stood.
# (As a MuJoCo servo of the pelvis relative to the foot, run every step, it rolled the feet
# off the ground: the walk lost contact in 16 of its frames at 0.5 Hz, 12 at 1 Hz.)
LEG_TURN_HZ = 0.5
# Natural frequency and damping ratio of a stance leg's axial spring: the root pin's, so the
# legs hold the body's height as firmly as the pin did.
LEG_SPRING_HZ = 2.5
LEG_SPRING_DAMPING_RATIO = 1.0
# The spring's target leads by its damping over its stiffness, so it follows a moving target
# without lag (as the root pin's target does).
LEG_SPRING_LEAD_S = 2.0 * LEG_SPRING_DAMPING_RATIO / (2.0 * np.pi * LEG_SPRING_HZ)
# A leg's push is its weight share over the cosine of the leg's tilt, tilts beyond 60
# degrees counted as 60 (a leg that far over would throw the body sideways).
MIN_LEG_UPRIGHT = 0.5
LEG_ROLES = ("thigh", "shin", "foot", "toe")
# Roles of the bodies that carry weight on the ground besides the soles: hands and elbows
# (a crawl, a push-up from the ground), knees (kneeling, a crawl), thighs and a back (sitting,
# lying, the get-ups). A neck, a head or a clavicle is not leaned on.
LIMB_SUPPORT_ROLES = ("hand", "forearm", "upper_arm", "shin", "thigh", "spine", "chest")
# A body besides the soles carries weight only where the animation, too, has it or a body
# below it on the ground: that body's lowest point in the animation (its capsule turned as the
# ragdoll's is, at the animated centre of mass) within this of the contact's height. A hand
# that meets the ground in a stumble is not pushed on.
LIMB_GROUND_MARGIN_M = 0.05
# Among several supports (soles, hands, knees), the shares of the weight are those that put
# the supports' mean under the centre of mass, kept near shares in inverse proportion to each
# one's horizontal distance from it (a distance under this counted as this; it also weighs
# that prior, as a length squared).
NEAREST_SUPPORT_M = 0.05
# The leg pull (``leg_pull``): a critically damped spring of this natural frequency on the
# body's mass, from its centre of mass to the animation's, horizontal only; each stance
# foot pushes at most this share of its contact's normal force (the friction coefficient
# is 1). Set once per frame. Chosen on the corpus's walks: 1-2 Hz left them 11-31 cm behind,
# 0.8 of the normal force slid the feet 1.5 cm per frame (docs/DESIGN.md). The goal is the
# animation's centre of mass at the frame's end, so the spring leads by a frame: aimed at the
# frame's start, the forward walk stayed 31 cm behind.
PULL_HZ = 3.0
PULL_FRICTION_SHARE = 0.6
# The pull is gated by how far the body has fallen behind: its centre of mass's horizontal
# offset from the animation's, low-passed over PULL_GATE_TIME_S (a stride's worth, so the
# sway within a stride does not count), opens the pull from nothing at PULL_GATE_START_M to
# all of it PULL_GATE_WIDTH_M further. A body that keeps up (the samples, 1-2 cm) is left to
# its joint servos; one that drifts (motion capture, 10-50 cm in 5 s) is pushed back. An
# ungated pull, always on, made the stairs sample's planted feet slip 0.47 cm per frame
# (0.25 without it): it fought the sway within each stride through the feet. Measured on the
# corpus and the samples (docs/DESIGN.md, "Motion capture").
PULL_GATE_START_M = 0.02
PULL_GATE_WIDTH_M = 0.03
PULL_GATE_TIME_S = 0.5
# Share of the leg joints' stiffness (kp) and damping (kd) kept while the stance legs' springs
# carry the whole weight (assist 0); they rise in proportion to the assist, to the full gains
# at assist 1, where the pin carries the body and the joints hold the legs under it. At full
# gains the leg joints were locked to the animation's velocity (the knee's damping over its
# inertia is 0.03 ms, a fiftieth of a physics step), and every change of that velocity at a
# frame's start kicked the feet: a foot touching down bounced the body off the ground and a
# stance foot hopped forward. At the default assist (0.1) this keeps 0.2 of the stiffness and
# 0.4 of the damping: planted feet slip 0.17 cm per frame on the walk (0.35 at full gains),
# 0.27 on the stairs (0.47) and 0.22 on the terrain (0.43), and no frame has both feet in
# the air where the animation has one planted (2 on the stairs, 24 on the terrain); a tenth
# of the stiffness or a third of the damping more or less gave more of either.
LEG_JOINT_STIFFNESS = 1.0 / 9.0
LEG_JOINT_DAMPING = 1.0 / 3.0


LEGS, LIMBS = "legs", "limbs"


class PullingSupport(NamedTuple):
    """One support the pull toward the animation goes through: its ``share`` of the pull,
    where the ground holds it (``point`` (3,), on MuJoCo body ``body``), the joints between
    it and the pelvis (``dofs`` (n,), ``joints`` (n/3,)), and whose it is (``kind`` LEGS or
    LIMBS, ``index`` among them)."""

    share: float
    point: np.ndarray
    body: int
    dofs: np.ndarray
    joints: np.ndarray
    kind: str
    index: int


class GroundSupport:
    """The share of the root's balance the ground carries for one ragdoll, through the stance
    legs and the limbs on the ground: the legs' springs' and the limbs' servos' gains, and the
    joint torques that turn the pelvis and pull the body along its path, set once per
    animation frame.

    Args:
        simulation: physics.simulation.Simulation (its ragdoll has two legs with a foot).
        legs: [{role: body index}] of each leg, from ``find_legs``.
    """

    def __init__(self, simulation, legs):
        self.simulation = simulation
        ragdoll, model = simulation.ragdoll, simulation.model
        self.legs = legs
        self._root_body = int(ragdoll.body_ids[0])
        self._root_site = model.site(f"{ragdoll.prefix}{ragdoll.layout.names[0]}_legs").id
        self._root_dof = ragdoll.root_dof_adr
        self.mass_kg = float(model.body_mass[ragdoll.body_ids].sum())
        # Each leg's joint indices and dofs, thigh to toe.
        self._leg_joints = [np.array([leg[role] - 1 for role in LEG_ROLES if role in leg])
                            for leg in legs]
        self._leg_dofs = [joint_dofs(ragdoll, joints) for joints in self._leg_joints]
        self.leg_joints = np.concatenate(self._leg_joints)
        # Each sole geom's leg, and its rank: 0 on the foot (capsule, heel), 1 on the toe.
        self._sole_owner = np.full(model.ngeom, -1)
        self._sole_rank = np.zeros(model.ngeom, dtype=int)
        self._sole_body = []
        soles = []
        for index, leg in enumerate(legs):
            roles = [role for role in ("foot", "toe") if role in leg]
            soles += [leg[role] for role in roles]
            self._sole_body.append([int(ragdoll.body_ids[leg[role]]) for role in roles])
            for rank, role in enumerate(roles):
                geoms = sole_geoms(ragdoll, leg[role])
                self._sole_owner[geoms] = index
                self._sole_rank[geoms] = rank
        self.feet = np.array([leg["foot"] for leg in legs], dtype=int)
        self._soles = np.array(soles, dtype=int)
        self.animation_planted = False
        self._springs = ragdoll.leg_springs
        # The other bodies that carry on the ground (limb_support_bodies): their vertical
        # servos, capsule geoms, chains of joints up to the pelvis.
        self.limbs = np.array(limb_support_bodies(ragdoll.layout), dtype=int)
        self._limb_actuators = ragdoll.limb_supports
        self._limb_gear = model.actuator_outadr[ragdoll.limb_supports]
        self._limb_of_geom = np.full(model.ngeom, -1)
        self._limb_of_geom[ragdoll.geoms[self.limbs]] = np.arange(len(self.limbs))
        self._half_length = 0.5 * ragdoll.layout.lengths_m
        self._radius = ragdoll.layout.radii_m
        self._limb_subtrees = [subtree(ragdoll.layout, body) for body in self.limbs]
        self._limb_joints = [chain_joints(ragdoll.layout, body) for body in self.limbs]
        self._limb_dofs = [joint_dofs(ragdoll, joints) for joints in self._limb_joints]
        self.limb_stance = np.zeros(len(self.limbs), dtype=bool)
        self._jacr = np.zeros((3, model.nv))
        self._jacp = np.zeros((3, model.nv))
        self._body_fraction = model.body_mass[ragdoll.body_ids] / self.mass_kg
        self._own_geom = ragdoll.own_geom_mask()
        self._contact_force = np.zeros(6)
        self._error, self._goal_spin = np.zeros(3), np.zeros(3)
        self.torque = np.zeros((len(ragdoll.joint_dof_adr), 3))
        self._foot_sites = [model.site(f"{ragdoll.prefix}{ragdoll.layout.names[foot]}_com").id
                            for foot in self.feet]
        self._ground = model.geom_group == ENVIRONMENT_GROUP
        self.share = self.turn_share = self.pull_share = 0.0
        self.stance = np.zeros(len(legs), dtype=bool)
        self.touching = False
        self.lag_m = np.zeros(3)
        self.pull_gate = 0.0
        self.airborne_s = 0.0

    def reset(self):
        """Forget the low-passed lag behind the animation and the time in the air (a new run
        starts)."""
        self.lag_m[:] = 0.0
        self.pull_gate = 0.0
        self.airborne_s = 0.0

    def set_share(self, share, turn_share, pull_share=0.0):
        """Set the fractions (0..) of the root's balance the legs make: of its weight and
        height (pin strength times (1 - assist) times what the weak balance leaves), of
        the pelvis's orientation (the same with the turn assist), and of the pull toward the
        animated path (the same times ``leg_pull``)."""
        self.share, self.turn_share = float(share), float(turn_share)
        self.pull_share = float(pull_share)

    def _ground_contacts(self):
        """Contacts of the body with the ground or a collider now.

        Returns (leg (k,), sole rank (k,), position (k, 3), contact index (k,)) of those of a
        sole geom (rank 0 is the foot's capsule or heel, 1 the toe), and (limb (j,), position
        (j, 3), contact index (j,)) of those of a limb support body's capsule (an index into
        ``limbs``). Also sets ``touching``: whether any of the body's geoms touches."""
        data = self.simulation.data
        count = data.ncon
        pairs = data.contact.geom[:count]
        ground = self._ground[pairs]
        own = self._own_geom[pairs]
        self.touching = bool((own[:, 0] & ground[:, 1]).any() or (own[:, 1] & ground[:, 0]).any())
        mine = np.where(own[:, 0] & ground[:, 1], pairs[:, 0],
                        np.where(own[:, 1] & ground[:, 0], pairs[:, 1], -1))
        hits = np.flatnonzero(mine >= 0)
        geoms = mine[hits]
        positions = data.contact.pos[:count][hits]
        sole = self._sole_owner[geoms] >= 0
        limb = self._limb_of_geom[geoms] >= 0
        return ((self._sole_owner[geoms[sole]], self._sole_rank[geoms[sole]], positions[sole],
                 hits[sole]),
                (self._limb_of_geom[geoms[limb]], positions[limb], hits[limb]))

    def update(self, target, next_target):
        """Set the supports for the coming frame from the state now (the stance legs'
        springs, the grounded limbs' vertical servos), and return the joint torques
        (nb-1, 3) that turn the pelvis toward its target and pull the body along its path
        (zeros in the air).

        Args:
            target, next_target: one-frame TargetPoses the frame tracks from and to.
        """
        self.torque[:] = 0.0
        steps = (next_target.com_pos[self._soles, :2] - target.com_pos[self._soles, :2])
        self.animation_planted = bool((np.linalg.norm(steps, axis=1)
                                       < ANIMATED_STILL_STEP_M).any())
        (legs, ranks, positions, contacts), limb_contacts = self._ground_contacts()
        self.airborne_s = 0.0 if self.touching else (
            self.airborne_s + self.simulation.ragdoll.frame_dt_s)
        stance = np.zeros(len(self.legs), dtype=bool)
        stance[legs] = True
        self.stance = stance
        limb_points = (self._grounded_limbs(next_target, *limb_contacts[:2])
                       if self.simulation.help_limit is None else [None] * len(self.limbs))
        self.limb_stance = np.array([point is not None for point in limb_points], dtype=bool)
        if self.share <= 0.0 or not (stance.any() or self.limb_stance.any()):
            self._write_springs(np.zeros(len(self.legs)), 0.0)
            self._write_limbs(np.zeros(len(self.limbs)), 0.0)
            return self.torque
        model, data = self.simulation.model, self.simulation.data
        mujoco.mj_comPos(model, data)
        mass, com = self._centre_of_mass()
        soles = [self._sole_point(leg, legs, ranks, positions) for leg in range(len(self.legs))]
        if self.limb_stance.any():
            shares = lever_shares([None if sole is None else sole[0] for sole in soles]
                                  + limb_points, com)
            leg_shares, limb_shares = shares[:len(self.legs)], shares[len(self.legs):]
        else:
            leg_shares = self._leg_shares(soles, com, stance)
            limb_shares = np.zeros(len(self.limbs))
        self._write_springs(leg_shares * self.share, mass)
        self._write_limbs(limb_shares * self.share, mass)
        if self.pull_share > 0.0:
            ids = self.simulation.ragdoll.body_ids
            supports = [PullingSupport(share, *soles[leg], self._leg_dofs[leg],
                                       self._leg_joints[leg], LEGS, leg)
                        for leg, share in enumerate(leg_shares) if share > 0]
            supports += [PullingSupport(share, limb_points[limb], int(ids[self.limbs[limb]]),
                                        self._limb_dofs[limb], self._limb_joints[limb], LIMBS,
                                        limb)
                         for limb, share in enumerate(limb_shares) if share > 0]
            self._add_pull(target, next_target, supports, (legs, contacts), limb_contacts)
        if self.turn_share <= 0.0:
            return self.torque
        turn = self.turn_share * self._pelvis_torque(target, next_target)
        for leg, leg_share in enumerate(leg_shares):
            if leg_share <= 0.0:
                continue
            point, sole = soles[leg]
            mujoco.mj_jac(model, data, None, self._jacr, point, sole)
            tau = -self._jacr[:, self._leg_dofs[leg]].T @ (leg_share * turn)
            self.torque[self._leg_joints[leg]] += tau.reshape(-1, 3)
        return self.torque

    def swing_hip_turns(self, target):
        """[(hip joint index, unit quaternion (4,))] for each leg off the ground: the turn to
        put before its hip's target (in the hip's parent frame) so that its thigh has the
        animation's tilt in the world, at the pelvis's real heading (``heading_tilt``), while
        the pull acts (as far as its gate is open: the pull's push below the centre of mass
        is what pitches the pelvis back). None while the body keeps up, while the legs carry
        nothing (a limp body) or during a get-up, whose pelvis lies far from its target on
        purpose. Ungated it did more for the corpus (the walk 3.3 cm from its animation, its
        slip 0.53 cm per frame) but changed the samples that keep up too: 7 of 17 falls of the
        stairs sample got up with a foot off its tread, 2 of 17 without it (docs/DESIGN.md,
        "Motion capture").

        Args:
            target: one-frame TargetPoses at the frame's start.
        """
        share = self.pull_gate
        if share <= 0.0 or self.share <= 0.0 or self.simulation.help_limit is not None:
            return []
        model, data = self.simulation.model, self.simulation.data
        ids = self.simulation.ragdoll.body_ids
        tilt = heading_tilt(data.xquat[self._root_body], target.root_quat)
        if share < 1.0:
            tilt = quat_exp(share * quat_log(tilt))
        turns = []
        for leg, standing in zip(self.legs, self.stance):
            if standing:
                continue
            rest = model.body_quat[ids[leg["thigh"]]]
            turns.append((leg["thigh"] - 1,
                          quat_multiply(quat_conjugate(rest), quat_multiply(tilt, rest))))
        return turns

    def _grounded_limbs(self, next_target, limbs, positions):
        """[(mean contact point (3,)) or None] per limb support body: the point where it
        touches the ground now, where the animation has it, or a body below it on its limb
        (a knee's foot, an elbow's hand), on the ground too: that body's lowest point within
        LIMB_GROUND_MARGIN_M of the contact's height. A body that sagged onto its knee is
        pushed up from it until its foot is down."""
        points = [None] * len(self.limbs)
        if not len(limbs):
            return points
        data, ids = self.simulation.data, self.simulation.ragdoll.body_ids
        axis_z = np.abs(data.xmat[ids].reshape(-1, 3, 3)[:, 2, 1])
        lowest = next_target.com_pos[:, 2] - axis_z * self._half_length - self._radius
        for limb in np.unique(limbs):
            point = positions[limbs == limb].mean(axis=0)
            if lowest[self._limb_subtrees[limb]].min() - point[2] <= LIMB_GROUND_MARGIN_M:
                points[limb] = point
        return points

    def lost_contact_assist(self):
        """The root pin's share (0..1) while nothing of the body touches the ground or a
        collider: LOST_CONTACT_ASSIST for LONGEST_FLIGHT_S in the air, then fading to none
        over FLIGHT_FADE_S (the caller keeps at least the assist); BOUNCE_TAKE_OVER of that
        while the animation has a foot still."""
        fading = (self.airborne_s - LONGEST_FLIGHT_S) / FLIGHT_FADE_S
        bounce = BOUNCE_TAKE_OVER if self.animation_planted else 1.0
        return bounce * LOST_CONTACT_ASSIST * float(np.clip(1.0 - fading, 0.0, 1.0))

    def _normal_forces(self, owners, contacts, count):
        """(count,) normal force, N, of the contacts ``contacts`` (k,) summed by their
        ``owners`` (k,): a leg's or a limb's index."""
        model, data = self.simulation.model, self.simulation.data
        normals = np.zeros(count)
        for owner, contact in zip(owners, contacts):
            mujoco.mj_contactForce(model, data, int(contact), self._contact_force)
            normals[owner] += self._contact_force[0]
        return normals

    def _add_pull(self, target, next_target, supports, sole_contacts, limb_contacts):
        """Add to ``torque`` the supports' joint torques that push the body's centre of mass
        horizontally toward the animation's (a PULL_HZ spring and damper on the body's mass,
        times ``pull_share`` and the lag's gate): each support its share of it, within
        PULL_FRICTION_SHARE of its normal force (measured only while the gate is open).

        Args:
            supports: [PullingSupport] of the legs in stance, then the grounded limbs.
            sole_contacts: (leg (k,), contact index (k,)) of the soles' contacts.
            limb_contacts: (limb (j,), position (j, 3), contact index (j,)) of the limbs'.
        """
        model, data = self.simulation.model, self.simulation.data
        frame_dt = self.simulation.ragdoll.frame_dt_s
        goal = self._body_fraction @ next_target.com_pos
        now = self._body_fraction @ target.com_pos
        goal_velocity = (goal - now) / frame_dt
        com = data.subtree_com[self._root_body]
        lag = now - com
        lag[2] = 0.0
        self.lag_m += frame_dt / (PULL_GATE_TIME_S + frame_dt) * (lag - self.lag_m)
        self.pull_gate = float(np.clip((np.linalg.norm(self.lag_m) - PULL_GATE_START_M)
                                       / PULL_GATE_WIDTH_M, 0.0, 1.0))
        if self.pull_gate <= 0.0:
            return
        normals = {LEGS: self._normal_forces(*sole_contacts, len(self.legs)),
                   LIMBS: self._normal_forces(limb_contacts[0], limb_contacts[2],
                                              len(self.limbs))}
        mujoco.mj_subtreeVel(model, data)
        offset = goal - com
        velocity_error = goal_velocity - data.subtree_linvel[self._root_body]
        omega = 2.0 * np.pi * PULL_HZ
        pull = self.pull_gate * self.pull_share * self.mass_kg * (
            omega**2 * offset + 2.0 * omega * velocity_error)
        pull[2] = 0.0
        for support in supports:
            force = support.share * pull
            most = PULL_FRICTION_SHARE * normals[support.kind][support.index]
            size = float(np.linalg.norm(force))
            if size > most:
                force *= most / size
            mujoco.mj_jac(model, data, self._jacp, None, support.point, support.body)
            tau = -self._jacp[:, support.dofs].T @ force
            self.torque[support.joints] += tau.reshape(-1, 3)

    def _pelvis_torque(self, target, next_target):
        """(3,) world torque of the root pin's orientation servo at full strength and
        LEG_TURN_HZ, toward ``next_target``'s root orientation, N*m."""
        data, frame_dt = self.simulation.data, self.simulation.ragdoll.frame_dt_s
        omega = 2.0 * np.pi * LEG_TURN_HZ
        damping = 2.0 * cfg.PIN_DAMPING_RATIO * omega
        mujoco.mju_subQuat(self._error, next_target.root_quat, data.xquat[self._root_body])
        mujoco.mju_subQuat(self._goal_spin, next_target.root_quat, target.root_quat)
        spin = data.qvel[self._root_dof + 3:self._root_dof + 6]
        rotation = data.xmat[self._root_body].reshape(3, 3)
        inertia = self.simulation.ragdoll.root_inertia_kgm2
        return inertia * (rotation @ (omega**2 * self._error
                                      + damping * (self._goal_spin / frame_dt - spin)))

    def _sole_point(self, leg, legs, ranks, positions):
        """(mean contact point (3,), body id) where the ground holds ``leg``: its foot when the
        foot touches, else its toe; None in the air."""
        mine = legs == leg
        if not mine.any():
            return None
        nearest = mine & (ranks == ranks[mine].min())
        return positions[nearest].mean(axis=0), self._sole_body[leg][int(ranks[nearest][0])]

    def _write_springs(self, shares, mass):
        """Set each leg's axial spring for its ``shares`` (legs,) of the body: the root pin's
        stiffness and damping on that share of the body's mass, and a push that carries that
        share of the weight of ``mass`` kg (body and carried load) along the leg."""
        data = self.simulation.data
        pelvis = data.site_xpos[self._root_site]
        for leg, (spring, leg_share) in enumerate(zip(self._springs, shares)):
            push = 0.0
            if leg_share > 0.0:
                line = pelvis - data.site_xpos[self._foot_sites[leg]]
                upright = max(line[2] / max(np.linalg.norm(line), 1e-6), MIN_LEG_UPRIGHT)
                push = leg_share * mass * cfg.GRAVITY_MS2 / upright
            self._write_servo(spring, leg_share, push)

    def _write_limbs(self, shares, mass):
        """Set each limb support's vertical servo for its ``shares`` (limbs,) of the body:
        turned to the world's vertical (its gear is in the pelvis site's frame), the legs'
        spring stiffness and damping on that share of the body's mass, and a push that
        carries that share of the weight of ``mass`` kg."""
        model, data = self.simulation.model, self.simulation.data
        down = -data.site_xmat[self._root_site].reshape(3, 3)[2]
        for actuator, gear, limb_share in zip(self._limb_actuators, self._limb_gear, shares):
            model.actuator_gear[gear, :3] = down
            self._write_servo(actuator, limb_share, limb_share * mass * cfg.GRAVITY_MS2)

    def _write_servo(self, actuator, share, push):
        """Give a support's servo (a leg spring or a limb's) the stiffness and damping of a
        LEG_SPRING_HZ, LEG_SPRING_DAMPING_RATIO spring on ``share`` of the body's mass, and a
        constant ``push``, N."""
        omega = 2.0 * np.pi * LEG_SPRING_HZ
        damping = 2.0 * LEG_SPRING_DAMPING_RATIO * omega
        kp, kv = share * self.mass_kg * omega**2, share * self.mass_kg * damping
        model = self.simulation.model
        model.actuator_gainprm[actuator, 0] = kp
        model.actuator_biasprm[actuator, 0:3] = (push, -kp, -kv)

    def _centre_of_mass(self):
        """(mass kg, centre of mass (3,)) of the body plus the load its hands carry."""
        simulation, data = self.simulation, self.simulation.data
        com, mass = data.subtree_com[self._root_body].copy(), self.mass_kg
        hold = simulation.hold
        if hold is not None and hold.held and hold.carried_mass_kg > 0.0:
            carried = hold.carried_mass_kg
            com = (mass * com + carried * data.xipos[hold.body]) / (mass + carried)
            mass += carried
        return mass, com

    def _leg_shares(self, contacts, com, stance):
        """(legs,) share of the wrench each stance leg carries: in double stance, by where the
        centre of mass lies between the two contact points (the nearer foot carries more)."""
        shares = stance.astype(float)
        if stance.all() and len(stance) == 2:
            first, second = contacts[0][0][:2], contacts[1][0][:2]
            between = second - first
            length = float(between @ between)
            along = 0.5 if length < 1e-8 else float(
                np.clip((com[:2] - first) @ between / length, 0.0, 1.0))
            shares = np.array([1.0 - along, along])
        return shares


def heading_tilt(actual, wanted):
    """(4,) unit quaternion in ``actual``'s own frame that gives it ``wanted``'s tilt from
    the world's vertical (Z) and keeps its heading: ``actual * heading_tilt(actual, wanted)``
    is ``wanted`` turned about the vertical by the heading between them (a swing-twist
    split of the world rotation from ``actual`` to ``wanted``).

    Args:
        actual, wanted: (4,) unit quaternions (w, x, y, z), body to world.
    """
    world = quat_multiply(wanted, quat_conjugate(actual))
    twist = np.array([world[0], 0.0, 0.0, world[3]])
    size = float(np.linalg.norm(twist))
    tilt = world if size < 1e-9 else quat_multiply(quat_conjugate(twist / size), world)
    return quat_multiply(quat_conjugate(actual), quat_multiply(tilt, actual))


def sole_geoms(ragdoll, body):
    """Geom ids that a foot or toe body stands on: its capsule, and a foot's heel sphere."""
    heel = ragdoll.heel_geoms.get(body)
    return [int(ragdoll.geoms[body])] + ([int(heel)] if heel is not None else [])


def limb_support_bodies(layout):
    """Layout body indices of the bodies besides the soles that can carry the body's weight
    on the ground (hands, elbows, knees, hips, a back): those of LIMB_SUPPORT_ROLES in a
    humanoid, none otherwise."""
    if not layout.humanoid:
        return []
    return [body for body, role in enumerate(layout.roles)
            if body > 0 and role in LIMB_SUPPORT_ROLES]


def lever_shares(points, com):
    """(n,) share of the weight of each support at ``points`` [(3,) or None], none for a
    None: the shares, summing to 1, whose weighted mean of the points lies nearest
    ``com`` (3,) horizontally (so the supports' pushes turn the body as little as they
    can), kept near shares in inverse proportion to each point's distance from it (the
    lever rule for two), negative ones dropped."""
    used = [index for index, point in enumerate(points) if point is not None]
    at = np.array([points[index][:2] for index in used])
    nearness = 1.0 / np.maximum(np.linalg.norm(at - com[:2], axis=1), NEAREST_SUPPORT_M)
    prior = nearness / nearness.sum()
    count = len(used)
    system = np.zeros((count + 1, count + 1))
    system[:count, :count] = at @ at.T + NEAREST_SUPPORT_M**2 * np.eye(count)
    system[:count, count] = system[count, :count] = 1.0
    goal = np.append(at @ com[:2] + NEAREST_SUPPORT_M**2 * prior, 1.0)
    solved = np.clip(np.linalg.lstsq(system, goal, rcond=None)[0][:count], 0.0, None)
    shares = np.zeros(len(points))
    shares[used] = solved / solved.sum() if solved.sum() > 0.0 else prior
    return shares


def subtree(layout, body):
    """(n,) layout body indices of ``body`` and every body below it."""
    inside = np.zeros(len(layout.parents), dtype=bool)
    inside[body] = True
    for child in range(body + 1, len(layout.parents)):
        inside[child] = layout.parents[child] >= 0 and inside[layout.parents[child]]
    return np.flatnonzero(inside)


def joint_dofs(ragdoll, joints):
    """(3n,) dof addresses of the ball joints ``joints`` (n,) (joint index: body - 1)."""
    return np.concatenate([ragdoll.joint_dof_adr[joint] + np.arange(3) for joint in joints])


def chain_joints(layout, body):
    """(n,) joint indices (body - 1) from the pelvis's child down to layout body ``body``:
    the joints a push at that body goes through to reach the pelvis."""
    chain = []
    while body > 0:
        chain.append(body - 1)
        body = int(layout.parents[body])
    return np.array(chain[::-1], dtype=int)


def find_legs(layout):
    """[{role: body index}] of the layout's legs (each with a thigh, shin and foot), left
    first; empty unless there are exactly two."""
    legs = []
    for side in "LR":
        bones = {role: body for body, (name, role) in enumerate(zip(layout.names, layout.roles))
                 if role in LEG_ROLES and bone_side(name) == side}
        if {"thigh", "shin", "foot"} <= set(bones):
            legs.append(bones)
    return legs if len(legs) == 2 else []


def upper_trunk(layout):
    """Body index of the chest or spine body farthest from the pelvis in the neutral pose
    (the trunk's up is pelvis to it), or 0 without one. The farthest, not the first: a
    motion-capture chest with no length is merged into a spine body that may start at the
    pelvis itself."""
    rest = layout.skeleton.rest_world[layout.bones]
    trunk = [body for body, role in enumerate(layout.roles) if role in ("chest", "spine")]
    if not trunk:
        return 0
    return max(trunk, key=lambda body: np.linalg.norm(rest[body, :3, 3] - rest[0, :3, 3]))
