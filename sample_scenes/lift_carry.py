"""Sample scene: walk up to a box, squat, grab it by its sides, stand up and carry it.

Run headless with the ``bpy`` module::

    python sample_scenes/lift_carry.py      # writes sample_scenes/lift_carry.blend

``build_lift_carry_scene()`` fills the *current* (emptied) file, like the builders of
``build.py``, whose rig (``create_humanoid``), physics shapes (``capsule_radius``,
``capsule_segment``) and scene pieces (ground, camera, sun) it reuses.

The animation is procedural and deterministic, planned in world space and solved with
analytic two-bone IK, so that a ragdoll tracking it can do it for real:

* Feet: plants on the ground (flat foot: heel end and ball end of the foot capsule on
  z = 0), heel rise about the toe joint while the toe stays still on its front cap,
  swings that set the foot down vertically.  A stance foot never slides.
* Box (``Box``, 0.40 x 0.30 x 0.30 m, on the ground in front of the start): the hand
  capsules touch its side faces (hand.L on +X, hand.R on -X) along their whole segment,
  at mid-height, from the grab frame on.  After the grab, both hands keep one constant
  pose relative to a *virtual carried box* (axis aligned, lifted along a path that clears
  the knees and brought in front of the belly), so a box welded to the hands at the grab
  frame is carried without the hands pulling it apart or squeezing it.
* ``object.active_ragdoll.load``: ``object`` = the box, ``load_mass_kg`` = 10, and ``grab``
  keyed (CONSTANT) in the same action as the bones: off, then on from the grab frame.

Phases (24 fps, frame = 1 + t * fps): stand, walk 1.2 m at ~0.8 m/s (short steps), stop
with the feet side by side 0.25 m apart, squat (hips back and down, trunk ~45 deg
forward), hands close on the box, hold, stand up with it, carry it 2 m, stop.
"""

import math
import os
import sys

# build.py first: on a standalone run it keeps Blender out of ~/.config before bpy loads.
sys.path.append(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from sample_scenes import build as _build  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

create_humanoid = _build.create_humanoid
_frame = _build._frame
_hermite = _build._hermite
_mat_to_quat = _build._mat_to_quat
_swing_pitch = _build._swing_pitch
_rest_data = _build._rest_data
_rigid_inv = _build._rigid_inv
_rot = _build._rot
_rx = _build._rx
_ry = _build._ry
_rz = _build._rz
_setup_scene = _build._setup_scene
_unit = _build._unit
capsule_radius = _build.capsule_radius
capsule_segment = _build.capsule_segment
add_ground = _build.add_ground
add_camera = _build.add_camera
add_sun = _build.add_sun

# --------------------------------------------------------------------------------------
# Scene layout (metres, seconds).  The character starts at the origin facing -Y.
# --------------------------------------------------------------------------------------

BOX_SIZE = (0.40, 0.30, 0.30)      # X (between the hands) x Y x Z
BOX_CENTRE_Y = -1.60               # on the ground, 1.6 m in front of the start
LOAD_MASS_KG = 10.0
SQUAT_MAX_TORQUE_NM = 1500.0

PLAN = dict(
    stand_s=0.4,             # first toe-off
    step_period=0.48,        # time between two toe-offs (one step)
    swing_s=0.38,            # swing duration (double support = 0.1 s)
    walk_step=0.40,          # nominal step length (the stride is twice this)
    feet_apart=0.25,         # ankle spacing when stopped at the box and at the end
    toe_gap=0.10,            # box back face to toe tips when stopped
    carry_distance=2.0,      # walked with the box
    carry_step=0.40,
    heel_rise_s=0.16,        # heel rise before each toe-off (toe still on the ground)
    heel_rise_deg=22.0,
    ball_lift=0.001,         # the ball rises this much in the heel rise: the landing
    #                          foot is unambiguously the lowest in double support
    swing_lift=0.06,         # mid-swing clearance of the ball
    walk_drop=0.045,         # the pelvis walks this much lower than standing
    bob=0.012, sway=0.022,   # pelvis oscillations while walking
    arm_swing_deg=10.0,      # arms swing this much in the first walk
    # squat (at full depth): hips offset from standing over the feet, trunk lean
    squat_settle_s=0.05,     # after the last landing, the squat starts
    squat_s=0.95,            # going down until the hands touch the box
    hold_s=0.30,             # hands on the box, still
    rise_s=1.10,             # standing up with the box
    squat_hips_back=0.16, squat_hips_down=0.48,
    squat_pelvis_deg=30.0, squat_spine_deg=16.0, squat_chest_deg=13.0,  # trunk ~50 deg
    squat_neck_deg=-12.0, squat_head_deg=-10.0,
    squat_clavicle_drop_deg=18.0, squat_clavicle_fwd_deg=16.0,
    squat_knee_out=0.25,     # knees point a little outward over the toes
    reach_out=0.06,          # hands close on the box from this far outside its faces
    reach_close_s=0.30,      # ...during the last part of the squat
    hand_pitch_deg=70.0,     # hand axis below horizontal (pointing forward-down)
    hand_tilt_deg=4.0,       # ...and tilted in at the fingers: the wrist clears the box
    hand_back=0.06,          # hand centre behind the box centre (toward the body)
    # carry: box centre relative to the hips bone head (which carries the box)
    carry_box_y=-0.31, carry_box_z=0.04,
    carry_lean_deg=-4.0,     # trunk leans back a little against the load
    carry_clavicle_fwd_deg=6.0,
    max_reach=0.97,          # the carried box stays within this fraction of arm length
    end_s=0.35,              # standing still at the end
)

CONSTANT = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["CONSTANT"].value

# --------------------------------------------------------------------------------------
# Maths helpers
# --------------------------------------------------------------------------------------


def _orth(v, axis):
    """Unit part of v orthogonal to the unit vector axis."""
    return _unit(v - (v @ axis) * axis)


def _align(a, b):
    """Smallest rotation taking unit vector a to unit vector b."""
    c = np.cross(a, b)
    s = np.linalg.norm(c)
    if s < 1e-12:
        return np.eye(3)
    return _rot(c, math.atan2(s, float(a @ b)))


def _quat_to_mat(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _slerp_mat(a, b, u):
    qa, qb = _mat_to_quat(a), _mat_to_quat(b)
    if qa @ qb < 0.0:
        qb = -qb
    q = (1.0 - u) * qa + u * qb  # nlerp: fine for the small blends used here
    return _quat_to_mat(q / np.linalg.norm(q))


def _smooth(t, a, b):
    """Smootherstep 0 -> 1 on [a, b] (zero velocity and acceleration at both ends)."""
    u = min(max((t - a) / (b - a), 0.0), 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


class _Profile:
    """Distance covered along a straight line from t0 to t1: speed ramps up and down."""

    def __init__(self, t0, t1, distance, ramp):
        ts = np.linspace(t0, t1, 2001)
        v = np.array([_smooth(t, t0, t0 + ramp) * (1.0 - _smooth(t, t1 - ramp, t1)) for t in ts])
        s = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(ts))))
        self.ts, self.s = ts, s * (distance / s[-1])
        self.peak_speed = distance / s[-1]

    def __call__(self, t):
        return float(np.interp(t, self.ts, self.s))


# --------------------------------------------------------------------------------------
# Feet
# --------------------------------------------------------------------------------------


class _FootPlan:
    """World-space plan of one foot: plants (flat stance, heel rise) joined by swings.

    A pose is (b, pitch_foot, pitch_toe): b the ball (toe joint), pitches rotations about
    world +X on top of the rest orientations (positive: heel up / toe tip down).  The toe
    stays flat (world pitch 0) while the foot is plantarflexed, so in the heel rise it
    carries the foot on its still front cap.
    """

    def __init__(self, rest_ball, rest_ankle, p):
        self.p = p
        self.ball0 = np.asarray(rest_ball, float)
        self.ankle_rel = np.asarray(rest_ankle, float) - self.ball0
        self.stances = [dict(t_land=-1e9, t_off=1e9, ball=self.ball0.copy())]

    def step(self, t_off, t_land, ball_xy):
        """Lift the foot at t_off (ending the current stance), land it at t_land on ball_xy."""
        self.stances[-1]["t_off"] = t_off
        self.stances.append(dict(t_land=t_land, t_off=1e9,
                                 ball=np.array([ball_xy[0], ball_xy[1], self.ball0[2]])))

    def _stance(self, st, t):
        t_heel = st["t_off"] - self.p["heel_rise_s"]
        if t <= t_heel:
            return st["ball"].copy(), 0.0, 0.0
        u = (min(t, st["t_off"]) - t_heel) / self.p["heel_rise_s"]
        b = st["ball"].copy()
        b[2] += self.p["ball_lift"] * u * u
        return b, math.radians(self.p["heel_rise_deg"]) * u * u, 0.0

    def _swing(self, a, b, t):
        p = self.p
        dur = b["t_land"] - a["t_off"]
        u = (t - a["t_off"]) / dur
        p0, f0, _ = self._stance(a, a["t_off"])
        fv0 = 2.0 * math.radians(p["heel_rise_deg"]) / p["heel_rise_s"] * dur  # d pitch / du
        uh = min(u / 0.9, 1.0)   # horizontal travel ends early: vertical set-down
        sh = uh * uh * uh * (uh * (6.0 * uh - 15.0) + 10.0)
        pos = p0 + sh * (b["ball"] - p0)
        pos[2] = _hermite(u, p0[2], b["ball"][2], 0.0, 0.0)
        pos[2] += p["swing_lift"] * 16.0 * u * u * (1.0 - u) * (1.0 - u)
        pitch = _swing_pitch(u, f0, fv0, -math.radians(5.0))
        return pos, pitch, min(pitch, 0.0)

    def pose(self, t):
        st = self.stances
        for i, s in enumerate(st):
            if t <= s["t_off"]:
                if t >= s["t_land"]:
                    return self._stance(s, t)
                return self._swing(st[i - 1], s, t)
        raise AssertionError("unreachable")

    def swinging(self, t):
        """(sign, u) of the swing in progress at t, or None; sign +1 for any foot."""
        for a, b in zip(self.stances, self.stances[1:]):
            if a["t_off"] <= t <= b["t_land"]:
                return (t - a["t_off"]) / (b["t_land"] - a["t_off"])
        return None

    def ankle(self, b, pitch):
        return b + _rx(pitch) @ self.ankle_rel


# --------------------------------------------------------------------------------------
# Planner
# --------------------------------------------------------------------------------------


class LiftCarryPlanner:
    """Armature-space pose matrices of every bone at any time t (s); facts in ``phases``."""

    def __init__(self, rest, params=None):
        self.p = p = dict(PLAN)
        if params:
            p.update(params)
        self.rest = rest
        self.rel = {n: np.linalg.inv(rest[r["parent"]]["matrix"]) @ r["matrix"]
                    for n, r in rest.items() if r["parent"]}
        self.len = {n: float(np.linalg.norm(r["tail"] - r["head"])) for n, r in rest.items()}
        self.radius = {n: capsule_radius(n, self.len[n]) for n in rest}
        self.hips0 = rest["hips"]["head"].copy()
        self.box_half = 0.5 * np.array(BOX_SIZE)
        self.box_ground = np.array([0.0, BOX_CENTRE_Y, self.box_half[2]])
        self.feet = {s: _FootPlan(rest[f"foot.{s}"]["tail"], rest[f"foot.{s}"]["head"], p)
                     for s in "LR"}
        self.clamped = []
        self._plan()

    # --- timeline and foot plants -------------------------------------------------------
    def _walk(self, t_first_off, y_from, distance, step, x_final, x_walk):
        """Plan steps (left first) covering distance; returns (t_start, t_end, lands)."""
        p = self.p
        n = max(1, int(math.ceil(distance / step - 1e-9)))
        d = distance / n
        ys = [y_from - d * (k + 1) for k in range(n)] + [y_from - distance]
        sides = ["L" if k % 2 == 0 else "R" for k in range(n + 1)]
        t_land = None
        for k, (side, y) in enumerate(zip(sides, ys)):
            sx = 1.0 if side == "L" else -1.0
            x = sx * (x_final if k >= n - 1 else x_walk)
            t_off = t_first_off + k * p["step_period"]
            t_land = t_off + p["swing_s"]
            self.feet[side].step(t_off, t_land, (x, y))
        return t_first_off, t_land, ys

    def _plan(self):
        p = self.p
        ball_y0 = self.feet["L"].ball0[1]
        ankle_y0 = self.rest["foot.L"]["head"][1]
        toe_tip_rel = self.rest["toe.L"]["tail"][1] - ankle_y0     # toe tip ahead of ankle
        # stop at the box: toe tips toe_gap behind its back face
        back_face = BOX_CENTRE_Y + self.box_half[1]
        ankle_stop = back_face + p["toe_gap"] - toe_tip_rel
        self.walk1_distance = ankle_y0 - ankle_stop
        half = 0.5 * p["feet_apart"]
        t1 = p["stand_s"]
        # ball y of each step = ball_y0 - distance covered
        _, t1_end, _ = self._walk(t1, ball_y0, self.walk1_distance, p["walk_step"], half,
                                  0.5 * (half + abs(self.feet["L"].ball0[0])))
        self.t_walk1 = (t1, t1_end)
        ts = t1_end + p["squat_settle_s"]
        self.t_squat = (ts, ts + p["squat_s"])
        self.t_grab = ts + p["squat_s"]
        self.t_hold = (self.t_grab, self.t_grab + p["hold_s"])
        tr = self.t_grab + p["hold_s"]
        self.t_rise = (tr, tr + p["rise_s"])
        t2 = tr + p["rise_s"] + 0.05
        ball_stop = ball_y0 - self.walk1_distance
        _, t2_end, _ = self._walk(t2, ball_stop, p["carry_distance"], p["carry_step"],
                                  0.44 * p["feet_apart"], 0.44 * p["feet_apart"])
        self.t_carry = (t2, t2_end)
        self.duration = t2_end + p["end_s"]
        # pelvis progress along -Y: over the feet at the start and at each stop
        self.prog1 = _Profile(t1 - 0.12, t1_end + 0.18, self.walk1_distance, 0.55)
        self.prog2 = _Profile(t2 - 0.12, t2_end + 0.1, p["carry_distance"], 0.55)

    # --- envelopes ------------------------------------------------------------------------
    def e_walk(self, t):
        """1 while walking (either walk), 0 standing/squatting."""
        a = _smooth(t, self.t_walk1[0] - 0.25, self.t_walk1[0] + 0.25) * (
            1.0 - _smooth(t, self.t_walk1[1] - 0.25, self.t_walk1[1] + 0.15))
        b = _smooth(t, self.t_carry[0] - 0.25, self.t_carry[0] + 0.25) * (
            1.0 - _smooth(t, self.t_carry[1] - 0.25, self.t_carry[1] + 0.2))
        return a + b

    def e_squat(self, t):
        """Depth of the squat, 0..1 (down, hold, up)."""
        return _smooth(t, *self.t_squat) * (1.0 - _smooth(t, self.t_rise[0], self.t_rise[1] - 0.1))

    def e_trunk(self, t):
        """Trunk lean of the squat: it straightens together with the hips rising (a hip
        hinge); straightening later left the body's centre of mass ahead of the feet."""
        return _smooth(t, self.t_squat[0] + 0.05, self.t_squat[1]) * (
            1.0 - _smooth(t, self.t_rise[0], self.t_rise[1] - 0.1))

    def e_carry(self, t):
        return _smooth(t, self.t_rise[0] + 0.2, self.t_rise[1])

    # --- the carried box --------------------------------------------------------------------
    def hips_position(self, t):
        p = self.p
        ew = self.e_walk(t)
        y = self.hips0[1] - self.prog1(t) - self.prog2(t)
        x = 0.0
        z = self.hips0[2] - p["walk_drop"] * ew
        # bob (highest at mid-swing = mid-stance of the other leg) and sway (over stance)
        for side, sx in (("L", -1.0), ("R", 1.0)):
            u = self.feet[side].swinging(t)
            if u is not None:
                z += p["bob"] * math.sin(math.pi * u) ** 2 * ew
        x += p["sway"] * self._sway(t)
        sq = self.e_squat(t)
        y += p["squat_hips_back"] * sq
        z -= p["squat_hips_down"] * sq
        return np.array([x, y, z])

    def _sway(self, t):
        """-1..1 lateral weight shift toward the stance foot (+1: over the left foot)."""
        s = 0.0
        for side, sx in (("L", -1.0), ("R", 1.0)):   # left swinging: sway right
            for a, b in zip(self.feet[side].stances, self.feet[side].stances[1:]):
                t0, t1 = a["t_off"] - 0.15, b["t_land"] + 0.1
                if t0 <= t <= t1:
                    s += sx * math.sin(math.pi * (t - t0) / (t1 - t0)) ** 2
        return s

    def box_centre(self, t):
        """Centre of the (virtual) box: on the ground until lifted, then carried."""
        p = self.p
        if t <= self.t_rise[0]:
            return self.box_ground.copy()
        carry = self.hips_position(t) + np.array([0.0, p["carry_box_y"], p["carry_box_z"]])
        carry[0] *= 0.6
        sz = _smooth(t, self.t_rise[0] + 0.15, self.t_rise[1] - 0.05)
        sy = _smooth(t, self.t_rise[0] + 0.35, self.t_rise[1])
        c = self.box_ground.copy()
        c[0] += sz * (carry[0] - c[0])
        c[1] += sy * (carry[1] - c[1])
        c[2] += sz * (carry[2] - c[2])
        return c

    def _wrist(self, side, box_c):
        W, c = self.hand_target(side, box_c)
        hd = f"hand.{side}"
        return c - 0.5 * self.len[hd] * (W @ self.rest[hd]["dir"])

    def _reachable_box(self, t, box_c, shoulders):
        """The carried box, pulled toward the shoulders where the arms could not reach it:
        rising with straight arms, the body lifts the box (its path stays within reach)."""
        if t <= self.t_grab:
            return box_c
        c = box_c.copy()
        for _ in range(30):
            excess, up = 0.0, 1.0
            for side in "LR":
                reach = self.p["max_reach"] * (self.len[f"upper_arm.{side}"]
                                               + self.len[f"forearm.{side}"])
                d = shoulders[side] - self._wrist(side, c)
                e = float(np.linalg.norm(d)) - reach
                if e > excess:
                    excess, up = e, max(float(_unit(d)[2]), 0.3)
            if excess <= 1e-6:
                break
            c[2] += (excess + 1e-4) / up   # straight up: never into the knees
        return c

    def hand_target(self, side, box_c):
        """World (hand rotation W, hand segment centre) on the box side face of ``side``."""
        p = self.p
        sx = 1.0 if side == "L" else -1.0
        a = math.radians(p["hand_pitch_deg"])
        b = math.radians(p["hand_tilt_deg"])
        d = np.array([-sx * math.sin(b), -math.cos(a) * math.cos(b), -math.sin(a) * math.cos(b)])
        W = _align(self.rest[f"hand.{side}"]["dir"], d)
        r = self.radius[f"hand.{side}"]
        half_seg = 0.5 * self.len[f"hand.{side}"] - r     # the finger end touches the face
        c = box_c + np.array([sx * (self.box_half[0] + r + half_seg * math.sin(b)),
                              p["hand_back"], 0.0])
        return W, c

    # --- full pose ----------------------------------------------------------------------------
    def pose(self, t):
        p, rest = self.p, self.rest
        W, P = {}, {}

        def place(name, w):
            r = rest[name]
            m = np.eye(4)
            m[:3, :3] = w @ r["matrix"][:3, :3]
            par = r["parent"]
            m[:3, 3] = P[par][:3, :3] @ self.rel[name][:3, 3] + P[par][:3, 3]
            W[name], P[name] = w, m

        ew, sq, tr, ca = self.e_walk(t), self.e_squat(t), self.e_trunk(t), self.e_carry(t)
        sway = self._sway(t)
        # swing phase of the first walk's arms: +1 when the left leg is forward
        leg = 0.0
        for side, sx in (("L", 1.0), ("R", -1.0)):
            u = self.feet[side].swinging(t)
            if u is not None:
                leg += sx * math.sin(math.pi * u)

        # pelvis
        pos = self.hips_position(t)
        tilt = math.radians(3.0 * ew + p["squat_pelvis_deg"] * tr + p["carry_lean_deg"] * 0.4 * ca)
        yaw = -math.radians(4.0) * ew * leg * (1.0 - 0.5 * ca)
        lst = -math.radians(2.5) * ew * sway
        rot = _rz(yaw) @ _ry(lst) @ _rx(tilt)
        m = np.eye(4)
        m[:3, :3] = rot @ rest["hips"]["matrix"][:3, :3]
        m[:3, 3] = pos
        W["hips"], P["hips"] = rot, m

        # trunk
        place("spine", W["hips"] @ _rz(-0.5 * yaw) @ _ry(-0.6 * lst)
              @ _rx(math.radians(p["squat_spine_deg"] * tr + p["carry_lean_deg"] * 0.3 * ca)
                    - 0.4 * math.radians(3.0) * ew))
        place("chest", W["spine"] @ _rz(-0.5 * yaw) @ _ry(-0.3 * lst)
              @ _rx(math.radians(p["squat_chest_deg"] * tr + p["carry_lean_deg"] * 0.3 * ca)))
        place("neck", W["chest"] @ _rx(math.radians(p["squat_neck_deg"] * tr)))
        place("head", W["neck"] @ _rx(math.radians(p["squat_head_deg"] * tr + 4.0 * ca)))

        # legs: feet from the plan, thigh/shin by two-bone IK
        for side in "LR":
            sx = 1.0 if side == "L" else -1.0
            foot = self.feet[side]
            b, pitch_f, pitch_t = foot.pose(t)
            ankle = foot.ankle(b, pitch_f)
            th, sh = f"thigh.{side}", f"shin.{side}"
            hip = P["hips"][:3, :3] @ self.rel[th][:3, 3] + P["hips"][:3, 3]
            fwd = _unit(W["hips"] @ np.array([0.0, -1.0, 0.0]) + np.array([0.0, -1.0, 0.0])
                        + np.array([sx * p["squat_knee_out"] * sq, 0.0, 0.0]))
            knee = self._two_bone(hip, ankle, self.len[th], self.len[sh], fwd, 4.0, (t, th))
            tdir, sdir = _unit(knee - hip), _unit(ankle - knee)
            hinge = _unit(np.cross(tdir, sdir))
            t0, s0 = rest[th]["dir"], rest[sh]["dir"]
            h0 = _unit(np.cross(t0, s0))
            place(th, _frame(tdir, hinge) @ _frame(t0, h0).T)
            place(sh, _frame(sdir, hinge) @ _frame(s0, h0).T)
            place(f"foot.{side}", _rx(pitch_f))
            place(f"toe.{side}", _rx(pitch_t))

        # arms: free swing, blended into the reach, then the hands on the (virtual) box
        shoulders = {}
        for side in "LR":
            sx = 1.0 if side == "L" else -1.0
            clav = (math.radians(p["squat_clavicle_fwd_deg"] * tr + p["carry_clavicle_fwd_deg"] * ca),
                    math.radians(p["squat_clavicle_drop_deg"] * tr))
            place(f"shoulder.{side}", W["chest"] @ _rz(-sx * clav[0]) @ _ry(sx * clav[1]))
            sh_m = P[f"shoulder.{side}"]
            shoulders[side] = sh_m[:3, :3] @ self.rel[f"upper_arm.{side}"][:3, 3] + sh_m[:3, 3]
        box_c = self._reachable_box(t, self.box_centre(t), shoulders)
        self.last_box = box_c
        w_reach = _smooth(t, self.t_squat[0] + 0.1, self.t_grab - p["reach_close_s"])
        w_close = _smooth(t, self.t_grab - p["reach_close_s"], self.t_grab)
        for side in "LR":
            sx = 1.0 if side == "L" else -1.0
            shoulder = shoulders[side]
            ua, fa, hd = f"upper_arm.{side}", f"forearm.{side}", f"hand.{side}"
            # free arm (forward kinematics of a hanging, swinging arm)
            swing = -sx * leg * ew * (1.0 - ca)       # +1: this arm forward
            wu = W["chest"] @ _rx(-math.radians(p["arm_swing_deg"]) * swing - math.radians(2.0))
            u_free = wu @ rest[ua]["dir"]
            flex = math.radians(12.0 + 8.0 * max(swing, 0.0))
            h_free = wu @ _orth(np.array([-1.0, 0.0, 0.0]), rest[ua]["dir"])
            f_free = _rot(h_free, flex) @ u_free
            elbow_free = shoulder + self.len[ua] * u_free
            wrist_free = elbow_free + self.len[fa] * f_free
            Wh_free = _align(rest[hd]["dir"], f_free)            # hand in line
            if t < self.t_squat[0] + 0.1:
                target, Wh, pole = wrist_free, Wh_free, elbow_free - shoulder
            else:
                Wb, cb = self.hand_target(side, box_c)
                out = np.array([sx * p["reach_out"] * (1.0 - w_close), 0.0, 0.0])
                wrist_box = cb + out - 0.5 * self.len[hd] * (Wb @ rest[hd]["dir"])
                # blend shoulder-relative, never asking for more than the arm's reach
                rel_box = wrist_box - shoulder
                far = 0.995 * (self.len[ua] + self.len[fa])
                if np.linalg.norm(rel_box) > far:
                    rel_box *= far / np.linalg.norm(rel_box)
                target = shoulder + (wrist_free - shoulder) + w_reach * (
                    rel_box - (wrist_free - shoulder))
                Wh = _slerp_mat(Wh_free, Wb, w_reach)
                # elbows: back and out while reaching down, down and near the body carrying
                pole_box = np.array([sx * 0.8, 1.0, -0.35]) * (1.0 - ca) + np.array(
                    [sx * 0.35, 0.45, -1.0]) * ca
                pole = (1.0 - w_reach) * _unit(elbow_free - shoulder) + w_reach * _unit(pole_box)
            elbow = self._two_bone(shoulder, target, self.len[ua], self.len[fa], _unit(pole), 8.0,
                                   (t, ua))
            udir, fdir = _unit(elbow - shoulder), _unit(target - elbow)
            hinge = _unit(np.cross(udir, fdir))
            ex = np.array([-1.0, 0.0, 0.0])
            u0, f0 = rest[ua]["dir"], rest[fa]["dir"]
            place(ua, _frame(udir, hinge) @ _frame(u0, _orth(ex, u0)).T)
            place(fa, _frame(fdir, hinge) @ _frame(f0, _orth(ex, f0)).T)
            place(hd, Wh)
        return P

    def _two_bone(self, root, target, l1, l2, pole, min_bend_deg, tag):
        """Middle joint of a two-bone chain root->target bending toward ``pole``."""
        d = target - root
        dist = float(np.linalg.norm(d))
        dmax = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(math.radians(min_bend_deg)))
        if dist > dmax:
            self.clamped.append((tag, dist - dmax))
            dist = dmax
        dn = d / np.linalg.norm(d)
        perp = _orth(pole, dn)
        cos_a = (l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist)
        a = math.acos(min(max(cos_a, -1.0), 1.0))
        return root + l1 * (math.cos(a) * dn + math.sin(a) * perp)


# --------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------


def bake_lift_carry_action(obj, fps, name="LiftCarry", params=None):
    """Key the planned motion on every frame into a new layered action (+ the grab)."""
    rest = _rest_data(obj)
    planner = LiftCarryPlanner(rest, params)
    n_frames = int(math.ceil(planner.duration * fps)) + 1
    names, quats, locs = _build.basis_channels(obj, rest, planner.pose, n_frames, fps)
    if planner.clamped:
        print(f"warning: lift/carry IK clamped {len(planner.clamped)} times, worst "
              f"{max(c[1] for c in planner.clamped) * 1000:.1f} mm")
    # first frame with the hands on the box (frame index 0 is Blender frame 1)
    grab_frame = 1 + int(math.ceil(planner.t_grab * fps - 1e-9))

    act, slot, bag = _build.key_pose_action(obj, name, names, quats, locs, n_frames)
    fc = _build.new_fcurve(bag, "active_ragdoll.load.grab", 0, "Active Ragdoll")
    fc.keyframe_points.add(2)
    fc.keyframe_points.foreach_set("co", [1.0, 0.0, float(grab_frame), 1.0])
    fc.keyframe_points.foreach_set("interpolation", [CONSTANT] * 2)
    fc.update()
    return act, slot, planner, n_frames, grab_frame


# --------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------


def add_box(scene, size=BOX_SIZE, centre_y=BOX_CENTRE_Y, name="Box"):
    """Mesh box of ``size`` resting on z = 0 (origin at its centre), not animated."""
    hx, hy, hz = (0.5 * s for s in size)
    verts = [(sx * hx, sy * hy, sz * hz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    obj.location = (0.0, centre_y, hz)
    scene.collection.objects.link(obj)
    return obj


def build_lift_carry_scene(fps=24, params=None):
    """Fill the current (empty) file with the lift-and-carry scene; return the armature.

    ``Humanoid`` walks to ``Box``, lifts it and carries it, driven by the NLA strip
    ``LiftCarry`` (no active action); its ``active_ragdoll.load`` points at the box, and
    ``load.grab`` is keyed on from the frame the hands reach the box.  ``params``
    overrides entries of ``PLAN``.  The planner is kept on ``build_lift_carry_scene.planner``.
    """
    if not hasattr(bpy.types.Object, "active_ragdoll"):
        import active_ragdoll

        active_ragdoll.register()
    scene = bpy.context.scene
    obj = create_humanoid("Humanoid")
    act, slot, planner, n_frames, grab_frame = bake_lift_carry_action(obj, fps, "LiftCarry", params)
    _setup_scene(scene, n_frames, fps)
    box = add_box(scene)

    ad = obj.animation_data_create()
    ad.action = None
    track = ad.nla_tracks.new()
    track.name = "LiftCarry"
    strip = track.strips.new("LiftCarry", 1, act)
    strip.action_slot = slot
    strip.extrapolation = "HOLD"

    load = obj.active_ragdoll.load
    load.object = box
    load.load_mass_kg = LOAD_MASS_KG
    load.grab = False
    # The deep squat (hips at half height) saturates the default 400 N*m: the pinned ragdoll
    # then stops ~15 cm above the box. Measured: 1000 N*m is not enough, 1500 N*m lifts it.
    obj.active_ragdoll.max_torque_nm = SQUAT_MAX_TORQUE_NM

    add_ground(scene)
    y_end = float(planner.hips_position(planner.duration)[1])
    add_camera(scene, (0.0, 0.5 * y_end, 0.75), 0.5 * abs(y_end) + 0.9)
    add_sun(scene)
    scene.frame_set(1)
    build_lift_carry_scene.planner = planner
    build_lift_carry_scene.grab_frame = grab_frame
    return obj


def main(argv=None):
    """Build and save ``lift_carry.blend`` through build.py's command line."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" in argv:
        argv = argv[argv.index("--") + 1:]
    _build.main(argv + ["--only", "lift_carry"])


if __name__ == "__main__":
    main()
