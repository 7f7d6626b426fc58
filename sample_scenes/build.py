"""Build the Active Ragdoll sample scenes from nothing.

Run headless with the ``bpy`` module (there is no ``blender`` executable needed)::

    python sample_scenes/build.py            # every scene
    python sample_scenes/build.py --only walk

Each scene is written as ``sample_scenes/<name>.blend``.  The builders are plain
functions that fill the *current* (emptied) file, so tests and benchmarks can call
them directly, e.g. ``build_walk_scene(duration_s=42)`` for a 1000-frame walk.

The walk is generated procedurally and is deterministic.  Foot contacts are planned
in world space first (plants, heel rise, toe pivot, swing arcs); the legs are then
solved with analytic two-bone IK, so the stance foot really stands still on the
ground, which is what a physics ragdoll tracking the animation needs.

Physics geometry: the builder imports it from the physics core instead of copying it.
A bone of role ``segments.bone_role(name)`` has radius
``anthropometry.RADIUS_PER_LENGTH[role] * length`` and the shape of
``model_builder.capsule_geometry``: a capsule whose caps *included* span exactly head to
tail (its segment runs from ``r`` after the head to ``r`` before the tail), or a sphere at
the middle of a bone no longer than its diameter (here hips, spine, chest and head).
Nothing pokes past a joint, so the lowest point of a bone is the lower of its two segment
ends, minus ``r``.  Under that rule the only way for the heel to touch the floor together
with the ball is a flat foot: the foot bone (ankle -> ball) is horizontal at the height of
its own radius (0.22 * 0.16 m = 3.5 cm), so its capsule lies on z = 0 from heel end to
ball end; the toe slopes down from the ball until its front cap touches z = 0 too.  In
stance the foot stands flat, then turns about the toe joint (heel rise) while the still toe
carries it on its front cap, then foot and toe roll on that cap without slipping.
"""

import argparse
import math
import os
import sys
import tempfile

if "bpy" not in sys.modules:  # standalone run: keep Blender out of ~/.config
    os.environ.setdefault(
        "BLENDER_USER_RESOURCES",
        os.path.join(tempfile.gettempdir(), "active_ragdoll_blender_user"),
    )

import bpy  # noqa: E402
import numpy as np  # noqa: E402

# The physics core is the single source of truth for the collision geometry (the venv has
# the package installed editable: the repository root is ``active_ragdoll``).
from active_ragdoll.addon.compat import new_fcurve  # noqa: E402
from active_ragdoll.physics.anthropometry import RADIUS_PER_LENGTH  # noqa: E402
from active_ragdoll.physics.model_builder import capsule_geometry  # noqa: E402
from active_ragdoll.physics.segments import bone_role  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

# --------------------------------------------------------------------------------------
# Rig
# --------------------------------------------------------------------------------------

BONE_NAMES = (
    "hips", "spine", "chest", "neck", "head",
    "shoulder.L", "upper_arm.L", "forearm.L", "hand.L",
    "shoulder.R", "upper_arm.R", "forearm.R", "hand.R",
    "thigh.L", "shin.L", "foot.L", "toe.L",
    "thigh.R", "shin.R", "foot.R", "toe.R",
)

# Leg landmarks (left side, metres).  The ankle/ball/toe heights are solved below so
# that the rest pose stands exactly on z = 0 with the physics' capsules.
HIP_JOINT = (0.09, 0.0, 0.92)
KNEE = (0.09, -0.01, 0.50)      # slight forward knee: the IK always knows which way to bend
ANKLE_Y = 0.02
BALL_Y = -0.14                  # foot bone tail = ball of the foot (toe joint)
TOE_TIP_Y = -0.20
TOE_GROUND_GAP = 0.0            # toe capsule bottom above ground when the foot is flat


def capsule_radius(bone_name, length):
    """The physics' capsule radius of a bone (``RADIUS_PER_LENGTH`` of its role)."""
    return RADIUS_PER_LENGTH[bone_role(bone_name)] * length


def capsule_segment(head, tail, radius):
    """``(p0, p1, r)``: the physics' collision shape of a bone, in the bone's space.

    The shape is every point within ``r`` of the segment p0-p1 (p0 near the head);
    ``p0 == p1`` for a sphere.  Taken from ``model_builder.capsule_geometry``, whose
    fields are in the bone frame (+Y from head to tail, points on the Y axis).
    """
    head = np.asarray(head, float)
    tail = np.asarray(tail, float)
    length = float(np.linalg.norm(tail - head))
    axis = (tail - head) / length
    geom = capsule_geometry(length, float(radius))
    if "fromto" in geom:
        ft = [float(v) for v in geom["fromto"]]
        if any(ft[i] for i in (0, 2, 3, 5)):
            raise ValueError(f"capsule off the bone axis: {geom}")
        y0, y1 = ft[1], ft[4]
    else:
        pos = [float(v) for v in geom["pos"]]
        if pos[0] or pos[2]:
            raise ValueError(f"sphere off the bone axis: {geom}")
        y0 = y1 = pos[1]
    return head + y0 * axis, head + y1 * axis, float(geom["size"][0])


def capsule_lowest(head, tail, radius):
    """Lowest point (x, y, z) of the physics shape of a bone from head to tail."""
    p0, p1, r = capsule_segment(head, tail, radius)
    p = p0 if p0[2] <= p1[2] else p1
    return np.array([p[0], p[1], p[2] - r])


def bone_lowest(name, head, tail):
    head = np.asarray(head, float)
    tail = np.asarray(tail, float)
    return capsule_lowest(head, tail, capsule_radius(name, np.linalg.norm(tail - head)))


def _bisect(fn, lo, hi, target=0.0, iters=60):
    """x in [lo, hi] with fn(x) = target, fn increasing."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if fn(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _solve_leg_heights():
    """Heights of ankle, ball and toe tip so that the rest foot stands on z = 0.

    The foot bone is horizontal (ankle and ball at one height), so the whole underside of
    its capsule, heel end to ball end, touches the ground: the only way a capsule whose
    caps end at the joints has its heel and its ball on the floor together.  The toe
    slopes down to the ground from the ball.
    """
    hx = HIP_JOINT[0]
    za = _bisect(lambda z: bone_lowest("foot.L", (hx, ANKLE_Y, z), (hx, BALL_Y, z))[2],
                 0.0, 0.5)
    zb = za
    zt = _bisect(lambda z: bone_lowest("toe.L", (hx, BALL_Y, zb), (hx, TOE_TIP_Y, z))[2],
                 0.0, zb, target=TOE_GROUND_GAP)
    return za, zb, zt


def rest_skeleton():
    """``{name: (head, tail, parent, connected)}`` of the rest pose (metres, Z up).

    Facing -Y (Blender's front view), the character's left side is +X.
    """
    za, zb, zt = _solve_leg_heights()
    hx, hy, hz = HIP_JOINT
    left = {
        "shoulder": ((0.02, 0.0, 1.42), (0.17, 0.0, 1.42), "chest", False),
        "upper_arm": ((0.18, 0.0, 1.42), (0.23, 0.0, 1.13), "shoulder", False),
        "forearm": ((0.23, 0.0, 1.13), (0.26, -0.02, 0.88), "upper_arm", True),
        "hand": ((0.26, -0.02, 0.88), (0.27, -0.02, 0.70), "forearm", True),
        "thigh": ((hx, hy, hz), KNEE, "hips", False),
        "shin": (KNEE, (hx, ANKLE_Y, za), "thigh", True),
        "foot": ((hx, ANKLE_Y, za), (hx, BALL_Y, zb), "shin", True),
        "toe": ((hx, BALL_Y, zb), (hx, TOE_TIP_Y, zt), "foot", True),
    }
    bones = {
        "hips": ((0.0, 0.0, 0.95), (0.0, 0.0, 1.05), None, False),
        "spine": ((0.0, 0.0, 1.05), (0.0, 0.0, 1.25), "hips", True),
        "chest": ((0.0, 0.0, 1.25), (0.0, 0.0, 1.45), "spine", True),
        "neck": ((0.0, 0.0, 1.45), (0.0, 0.0, 1.55), "chest", True),
        "head": ((0.0, 0.0, 1.55), (0.0, 0.0, 1.74), "neck", True),
    }
    for side, sx in (("L", 1.0), ("R", -1.0)):
        for kind, (h, t, parent, conn) in left.items():
            if parent not in ("chest", "hips"):
                parent = f"{parent}.{side}"
            bones[f"{kind}.{side}"] = (
                (sx * h[0], h[1], h[2]), (sx * t[0], t[1], t[2]), parent, conn)
    return {name: bones[name] for name in BONE_NAMES}


def create_humanoid(name="Humanoid"):
    """Armature object ``name`` (data ``name``) at the origin in its rest pose."""
    return armature_from_bones(name, rest_skeleton())


def armature_from_bones(name, bones):
    """Armature object ``name`` (data ``name``) at the origin, made of ``bones``: {bone name:
    (head (3,), tail (3,), parent name or None, connected)}, in metres; quaternion pose
    bones and a skinned low-poly body (add_body)."""
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    obj.show_in_front = True
    view_layer = bpy.context.view_layer
    for o in view_layer.objects:
        o.select_set(False)
    view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    for bname, (head, tail, parent, connected) in bones.items():
        eb = arm.edit_bones.new(bname)
        eb.head = head
        eb.tail = tail
        eb.roll = 0.0
    for bname, (head, tail, parent, connected) in bones.items():
        if parent:
            eb = arm.edit_bones[bname]
            eb.parent = arm.edit_bones[parent]
            eb.use_connect = connected
    bpy.ops.object.mode_set(mode="OBJECT")
    for pb in obj.pose.bones:
        pb.rotation_mode = "QUATERNION"
    add_body(obj)
    return obj


BODY_SIDES = 6


def add_body(armature, name=None):
    """A low-poly skinned body for ``armature``: one closed six-sided prism per bone, as
    thick as its capsule, weighted fully to that bone (vertex group of its name), parented
    to the armature and deformed by an Armature modifier. Not a collider: the physics does
    not see it."""
    name = name or f"{armature.name}_body"
    verts, faces, groups = [], [], []
    for bone in armature.data.bones:
        head, tail = np.array(bone.head_local), np.array(bone.tail_local)
        axis = _unit(tail - head)
        side = _unit(_cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0]))
        other = _cross(axis, side)
        radius = capsule_radius(bone.name, bone.length)
        base = len(verts)
        for end in (head - axis * radius * 0.5, tail + axis * radius * 0.5):
            for k in range(BODY_SIDES):
                angle = 2 * math.pi * k / BODY_SIDES
                verts.append(tuple(end + radius * (math.cos(angle) * side
                                                   + math.sin(angle) * other)))
        faces.append([base + k for k in reversed(range(BODY_SIDES))])
        faces.append([base + BODY_SIDES + k for k in range(BODY_SIDES)])
        faces += [[base + k, base + (k + 1) % BODY_SIDES, base + BODY_SIDES + (k + 1) % BODY_SIDES,
                   base + BODY_SIDES + k] for k in range(BODY_SIDES)]
        groups.append((bone.name, list(range(base, base + 2 * BODY_SIDES))))
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    body = bpy.data.objects.new(name, mesh)
    for collection in armature.users_collection or (bpy.context.scene.collection,):
        collection.objects.link(body)
    body.parent = armature
    for bone, indices in groups:
        body.vertex_groups.new(name=bone).add(indices, 1.0, "REPLACE")
    body.modifiers.new("Armature", "ARMATURE").object = armature
    return body


# --------------------------------------------------------------------------------------
# Small maths helpers (numpy, right-handed, column vectors)
# --------------------------------------------------------------------------------------

def _rot(axis, angle):
    x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ])


def _rx(a):
    return _rot((1, 0, 0), a)


def _ry(a):
    return _rot((0, 1, 0), a)


def _rz(a):
    return _rot((0, 0, 1), a)


def _unit(v):
    return v / math.sqrt(v @ v)


def _cross(a, b):
    return np.array((a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]))


def _rigid_inv(m):
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def _frame(a, b):
    """Orthonormal frame with first axis a (unit) and second axis b (unit, ⟂ a)."""
    return np.column_stack((a, b, _cross(a, b)))


def _mat_to_quat(m):
    """Rotation matrix -> (w, x, y, z), Shepperd's method."""
    t = m[0, 0] + m[1, 1] + m[2, 2]
    if t > 0.0:
        s = math.sqrt(t + 1.0) * 2.0
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    q = np.array(q)
    return q / np.linalg.norm(q)


def _smoothstep(x, a, b):
    u = min(max((x - a) / (b - a), 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def _hermite(u, p0, p1, m0, m1):
    """Cubic Hermite on u in [0, 1]; m0/m1 are derivatives with respect to u."""
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0
            + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1)


def _swing_pitch(u, start_pitch, start_rate, dorsi):
    """Foot pitch (rad) at swing phase ``u`` (0..1): from the toe-off pitch, changing at
    ``start_rate`` per unit of ``u``, to ``dorsi`` (slightly toes-up) at 0.55, flat from 0.85."""
    u1, u2 = 0.55, 0.85
    if u < u1:
        return _hermite(u / u1, start_pitch, dorsi, start_rate * u1, 0.0)
    if u < u2:
        return _hermite((u - u1) / (u2 - u1), dorsi, 0.0, 0.0, 0.0)
    return 0.0


# --------------------------------------------------------------------------------------
# Walk planner
# --------------------------------------------------------------------------------------

WALK = dict(
    cycle_s=1.1,            # gait cycle (two steps)
    speed=1.2,              # m/s along -Y
    duty=0.62,              # stance fraction of the cycle (12 % double support twice)
    heel_rise=0.30,         # heel rise starts this many cycles before toe-off
    toe_pivot=0.075,        # toe roll (on the toe's front cap) lasts this many cycles;
    #                         it starts > 1 frame after the other foot has landed
    ball_lift=0.001,        # the ball rises this much (m) during the heel rise, so the
    #                         landing foot is unambiguously the lowest in double support
    heel_rise_deg=25.0,     # foot pitch gained turning about the toe joint (ball)
    toe_pivot_deg=20.0,     # foot+toe pitch gained rolling on the toe's front cap
    ankle_over_hip=0.2,     # fraction of the cycle after touchdown when hip is over ankle
    swing_lift=0.07,        # extra height of the ball of the foot in swing: ~8 cm of
    #                         clearance at mid-swing, ~3 cm two frames before touchdown,
    #                         so a ragdoll lagging a little behind does not stub its toe
    swing_lift_shape=(2, 2),  # the lift is u^a (1-u)^b: peak at a / (a + b) of the swing
    swing_set_down=0.93,    # horizontal swing travel ends at this fraction of the swing
    swing_dorsi_deg=6.0,    # toes-up foot pitch at late swing
    pelvis_height=0.905,    # mean height of the hips bone head while walking
    pelvis_bob=0.017,       # vertical bob amplitude (two bumps per cycle)
    pelvis_low_phase=0.02,  # lowest pelvis at this phase after each touchdown
    pelvis_sway=0.025,      # lateral sway amplitude, over the stance foot
    pelvis_yaw_deg=5.0,     # transverse rotation (swing-side hip forward)
    pelvis_list_deg=3.0,    # frontal drop on the swing side
    pelvis_tilt_deg=4.0,    # forward tilt
    thorax_yaw_deg=4.0,     # thorax counter-rotation
    arm_swing_deg=18.0,     # shoulder flexion/extension amplitude
    elbow_deg=(10.0, 14.0), # elbow flexion: mean extra bend, extra when arm is forward
    start_s=0.3,            # standing still; the first (left) toe-off happens here
    ramp_s=1.2,             # forward speed ramps from 0 over this time
    min_knee_deg=4.0,       # the IK never straightens a knee beyond this
)


class _Foot:
    """World-space plan of one foot: a sequence of ground plants joined by swings.

    A foot pose is (b, pitch_foot, pitch_toe): b is the ball joint (foot tail), the
    pitches are rotations about world +X applied to the rest orientations (positive:
    heel up / toe tip down).

    A stance, on the physics' capsules: flat (heel end and ball end of the foot capsule
    and the front cap of the toe capsule on the ground), heel rise (the foot turns about
    the toe joint while the toe stays flat and still: the toe's front cap carries the
    foot), toe roll (foot and toe roll together, without slipping, on the toe's front
    cap), lift-off.
    """

    def __init__(self, rest_ball, rest_ankle, toe_cap_centre, toe_radius, params):
        self.p = params
        self.ball0 = np.asarray(rest_ball, float)
        self.ankle_rel = np.asarray(rest_ankle, float) - self.ball0
        self.cap_rel = np.asarray(toe_cap_centre, float) - self.ball0
        self.toe_radius = float(toe_radius)
        self.stances = []  # dicts: t_land, t_off, ball, beta, gamma

    def add_stance(self, t_land, t_off, ball_xy, amount):
        T = self.p["cycle_s"]
        self.stances.append(dict(
            t_land=t_land, t_off=t_off,
            ball=np.array([ball_xy[0], ball_xy[1], self.ball0[2]]),
            t_heel=max(t_land, t_off - self.p["heel_rise"] * T),
            t_pivot=t_off - self.p["toe_pivot"] * T,
            beta=math.radians(self.p["heel_rise_deg"]) * amount,
            gamma=math.radians(self.p["toe_pivot_deg"]) * amount,
            lift=self.p["ball_lift"],
        ))

    def _stance_pose(self, st, t):
        if t <= st["t_heel"]:
            return st["ball"].copy(), 0.0, 0.0
        if t <= st["t_pivot"]:  # heel rise: foot turns about b, the toe stays still
            u = (t - st["t_heel"]) / (st["t_pivot"] - st["t_heel"])
            b = st["ball"].copy()
            b[2] += st["lift"] * u * u
            return b, st["beta"] * u * u, 0.0
        # roll on the toe's front cap: foot+toe turn rigidly about the cap's centre while
        # the centre moves forward (-Y) by radius * angle, so the contact does not slip
        dh = st["t_pivot"] - st["t_heel"]
        dp = st["t_off"] - st["t_pivot"]
        w0 = 2.0 * st["beta"] / dh if dh > 0 else 0.0
        c = (st["gamma"] - w0 * dp) / (dp * dp)
        s = t - st["t_pivot"]
        g = w0 * s + c * s * s
        ball = st["ball"] + np.array([0.0, 0.0, st["lift"]])
        cap = ball + self.cap_rel
        b = cap + _rx(g) @ (ball - cap) + np.array([0.0, -self.toe_radius * g, 0.0])
        return b, st["beta"] + g, g

    def pose(self, t):
        st = self.stances
        for i, s in enumerate(st):
            if t <= s["t_off"] or i == len(st) - 1:
                if t >= s["t_land"] or i == 0:
                    return self._stance_pose(s, min(t, s["t_off"]))
                return self._swing_pose(st[i - 1], s, t)
        raise AssertionError("unreachable")

    def _swing_pose(self, a, b, t):
        dur = b["t_land"] - a["t_off"]
        u = (t - a["t_off"]) / dur
        eps = 1e-4
        p0, f0, _ = self._stance_pose(a, a["t_off"])
        pm, fm, _ = self._stance_pose(a, a["t_off"] - eps)
        v0 = (p0 - pm) / eps * dur          # d/du at lift-off
        fv0 = (f0 - fm) / eps * dur
        g0 = a["gamma"]
        amount = max(a["gamma"] / max(math.radians(self.p["toe_pivot_deg"]), 1e-9), 0.0)
        # horizontal travel ends a little before touchdown: the foot is set down
        # vertically, so the lowest point never slides along the ground
        uh = min(u / self.p["swing_set_down"], 1.0)
        pos = np.array([_hermite(uh, p0[k], b["ball"][k], v0[k] * self.p["swing_set_down"], 0.0)
                        for k in range(2)]
                       + [_hermite(u, p0[2], b["ball"][2], v0[2], 0.0)])
        lift = self.p["swing_lift"] * (0.8 + 0.2 * max(amount, 0.0))
        a, c = self.p["swing_lift_shape"]
        peak = a / (a + c)
        pos[2] += lift * (u ** a * (1.0 - u) ** c) / (peak ** a * (1.0 - peak) ** c)
        # foot pitch: plantarflexed at toe-off -> slightly toes-up -> flat before landing
        dorsi = -math.radians(self.p["swing_dorsi_deg"]) * min(amount * 3.0, 1.0)
        pitch = _swing_pitch(u, f0, fv0, dorsi)
        toe = _hermite(min(u / 0.5, 1.0), g0, 0.0, 0.0, 0.0)
        return pos, pitch, toe

    def ankle(self, b, pitch):
        return b + _rx(pitch) @ self.ankle_rel


class WalkPlanner:
    """Armature-space pose matrices of every bone, for any time t (seconds)."""

    def __init__(self, rest, duration_s, params=None):
        self.p = dict(WALK)
        if params:
            self.p.update(params)
        p = self.p
        self.rest = rest  # name -> dict(head, tail, matrix (4x4), parent)
        T = p["cycle_s"]
        self.T = T
        # first left touchdown; cycle phase 0 = left touchdown
        self.t0 = p["start_s"] + (1.0 - p["duty"]) * T
        self.feet = {}
        for side in ("L", "R"):
            r_ball = rest[f"foot.{side}"]["tail"]
            r_ankle = rest[f"foot.{side}"]["head"]
            toe = rest[f"toe.{side}"]
            _, cap, r_toe = capsule_segment(
                toe["head"], toe["tail"],
                capsule_radius(f"toe.{side}", np.linalg.norm(toe["tail"] - toe["head"])))
            self.feet[side] = _Foot(r_ball, r_ankle, cap, r_toe, p)
        self._plan_steps(duration_s + T)
        self.leg_len = {}
        for side in ("L", "R"):
            th, sh = rest[f"thigh.{side}"], rest[f"shin.{side}"]
            self.leg_len[side] = (np.linalg.norm(th["tail"] - th["head"]),
                                  np.linalg.norm(sh["tail"] - sh["head"]))
        self.reach_clamped = 0
        self.clamp_log = []
        # rest offset of each bone in its parent's rest frame: R_p^-1 * R_i
        self.rel = {n: np.linalg.inv(rest[r["parent"]]["matrix"]) @ r["matrix"]
                    for n, r in rest.items() if r["parent"]}

    # --- time envelopes ---------------------------------------------------------------
    def phase(self, t):
        return (t - self.t0) / self.T

    def e_speed(self, t):
        return _smoothstep(t, 0.1, self.p["ramp_s"])

    def e_sway(self, t):
        return _smoothstep(t, 0.0, self.p["start_s"] + 0.1)

    def e_gait(self, t):
        return _smoothstep(t, 0.05, self.t0 + 0.3 * self.T)

    def pelvis_y(self, t):
        # integral of -speed * e_speed, closed form of the smoothstep integral
        a, b = 0.1, self.p["ramp_s"]
        v = self.p["speed"]
        if t <= a:
            return 0.0
        w = b - a
        if t >= b:
            return -v * (0.5 * w + (t - b))
        u = (t - a) / w
        return -v * w * (u ** 3 - 0.5 * u ** 4)

    # --- foot plants -----------------------------------------------------------------
    def _plan_steps(self, t_end):
        p, T = self.p, self.T
        for side, offset in (("L", 0.0), ("R", 0.5)):
            foot = self.feet[side]
            # initial stance: standing in the rest pose
            # the stance that "would have landed" one cycle earlier ends here
            # (left: at start_s; right: just after the first left touchdown)
            first_off = self.t0 + (offset - 1.0 + p["duty"]) * T
            foot.add_stance(-1e9, first_off, foot.ball0[:2], self.e_speed(first_off))
            k = 0
            while True:
                t_land = self.t0 + (offset + k) * T
                if t_land > t_end + T:
                    break
                t_off = t_land + p["duty"] * T
                t_over = t_land + p["ankle_over_hip"] * T
                ankle_y = self.pelvis_y(t_over)
                ball_y = ankle_y - foot.ankle_rel[1]
                foot.add_stance(t_land, t_off, (foot.ball0[0], ball_y), self.e_speed(t_off))
                k += 1

    # --- full pose --------------------------------------------------------------------
    def pelvis(self, t):
        p = self.p
        ph = self.phase(t)
        eg, es = self.e_gait(t), self.e_sway(t)
        z_rest = self.rest["hips"]["head"][2]
        z_walk = p["pelvis_height"] - p["pelvis_bob"] * math.cos(4 * math.pi * (ph - p["pelvis_low_phase"]))
        z = z_rest + self.e_speed(t) * (z_walk - z_rest)
        x = p["pelvis_sway"] * es * math.cos(2 * math.pi * (ph - 0.28))
        pos = np.array([x, self.pelvis_y(t), z])
        yaw = -math.radians(p["pelvis_yaw_deg"]) * eg * math.cos(2 * math.pi * ph)
        lst = -math.radians(p["pelvis_list_deg"]) * eg * math.cos(2 * math.pi * (ph - 0.3))
        tilt = math.radians(p["pelvis_tilt_deg"]) * eg * (1.0 + 0.25 * math.cos(4 * math.pi * (ph - 0.1)))
        rot = _rz(yaw) @ _ry(lst) @ _rx(tilt)
        return pos, rot, (yaw, lst, tilt)

    def pose(self, t):
        """{bone: 4x4 armature-space pose matrix} at time t."""
        p, rest = self.p, self.rest
        ph = self.phase(t)
        eg = self.e_gait(t)
        W = {}   # world rotation applied on top of the rest orientation
        P = {}

        def place(name, w):
            """Pose matrix of a bone whose head follows its parent."""
            r = rest[name]
            m = np.eye(4)
            m[:3, :3] = w @ r["matrix"][:3, :3]
            par = r["parent"]
            if par is None:
                raise ValueError(name)
            # P_i = P_p * (R_p^-1 * R_i) * B_i with B_i a pure rotation: head follows
            m[:3, 3] = P[par][:3, :3] @ self.rel[name][:3, 3] + P[par][:3, 3]
            W[name] = w
            P[name] = m

        # pelvis
        pos, rot, (yaw, lst, tilt) = self.pelvis(t)
        m = np.eye(4)
        m[:3, :3] = rot @ rest["hips"]["matrix"][:3, :3]
        m[:3, 3] = pos
        W["hips"], P["hips"] = rot, m

        # trunk: counter-rotation of the thorax, head kept level and looking ahead
        thorax_yaw = math.radians(p["thorax_yaw_deg"]) * eg * math.cos(2 * math.pi * ph)
        rel_yaw = thorax_yaw - yaw
        place("spine", W["hips"] @ _rz(0.5 * rel_yaw) @ _ry(-0.6 * lst) @ _rx(-0.4 * tilt))
        place("chest", W["spine"] @ _rz(0.5 * rel_yaw) @ _ry(-0.3 * lst) @ _rx(-0.1 * tilt))
        place("neck", W["chest"] @ _rz(-0.5 * thorax_yaw) @ _rx(-0.2 * tilt))
        place("head", _rx(math.radians(2.0) * eg))  # absolute: level, slight look-down

        # arms: swing opposite to the legs, elbow bends more when the arm is forward
        for side, off in (("L", 0.0), ("R", 0.5)):
            swing = math.cos(2 * math.pi * (ph - off))        # +1: arm fully back
            sh = W["chest"] @ _rx(math.radians(1.5) * eg * swing)
            place(f"shoulder.{side}", sh)
            ua_ang = eg * (math.radians(p["arm_swing_deg"]) * swing - math.radians(3.0))
            place(f"upper_arm.{side}", W[f"shoulder.{side}"] @ _rx(ua_ang))
            ua = rest[f"upper_arm.{side}"]
            u_dir = _unit(ua["tail"] - ua["head"])
            hinge = _unit(np.array([1.0, 0, 0]) - u_dir[0] * u_dir)
            flex = eg * math.radians(p["elbow_deg"][0] + p["elbow_deg"][1] * 0.5 * (1.0 - swing))
            place(f"forearm.{side}", W[f"upper_arm.{side}"] @ _rot(hinge, -flex))
            place(f"hand.{side}", W[f"forearm.{side}"] @ _rx(-0.3 * flex))

        # legs: feet from the plan, thigh/shin by two-bone IK
        for side in ("L", "R"):
            foot = self.feet[side]
            b, pitch_f, pitch_t = foot.pose(t)
            ankle = foot.ankle(b, pitch_f)
            th, sh = f"thigh.{side}", f"shin.{side}"
            hip = P["hips"][:3, :3] @ self.rel[th][:3, 3] + P["hips"][:3, 3]
            l1, l2 = self.leg_len[side]
            d = ankle - hip
            dist = np.linalg.norm(d)
            kmin = math.radians(p["min_knee_deg"])
            dmax = math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(kmin))
            if dist > dmax:
                self.reach_clamped += 1
                self.clamp_log.append((t, side, dist - dmax))
                dist = dmax
            dn = d / np.linalg.norm(d)
            fwd = _unit(W["hips"] @ np.array([0.0, -1.0, 0.0]) + np.array([0.0, -1.0, 0.0]))
            fperp = _unit(fwd - (fwd @ dn) * dn)
            cos_a = (l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist)
            a = math.acos(min(max(cos_a, -1.0), 1.0))
            knee = hip + l1 * (math.cos(a) * dn + math.sin(a) * fperp)
            tdir = _unit(knee - hip)
            sdir = _unit(ankle - knee)
            hinge = _unit(_cross(tdir, sdir))
            t0 = rest[th]["dir"]
            s0 = rest[sh]["dir"]
            h0 = _unit(_cross(t0, s0))
            place(th, _frame(tdir, hinge) @ _frame(t0, h0).T)
            place(sh, _frame(sdir, hinge) @ _frame(s0, h0).T)
            place(f"foot.{side}", _rx(pitch_f))
            place(f"toe.{side}", _rx(pitch_t))
        return P


def _rest_data(obj):
    rest = {}
    for bone in obj.data.bones:
        m = np.array(bone.matrix_local)
        head = np.array(bone.head_local)
        tail = np.array(bone.tail_local)
        rest[bone.name] = dict(
            matrix=m, head=head, tail=tail, dir=_unit(tail - head),
            parent=bone.parent.name if bone.parent else None,
        )
    return rest


LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def bake_walk_action(obj, n_frames, fps, name="Walk", params=None):
    """Key the procedural walk on frames 1..n_frames into a new layered action."""
    rest = _rest_data(obj)
    duration = n_frames / fps
    planner = WalkPlanner(rest, duration, params)
    names, quats, locs = basis_channels(obj, rest, planner.pose, n_frames, fps)
    if planner.reach_clamped:
        print(f"warning: walk IK could not reach the planned ankle {planner.reach_clamped}"
              " times (leg-frames)")

    act, slot, _ = key_pose_action(obj, name, names, quats, locs, n_frames)
    return act, slot, planner


def basis_channels(obj, rest, pose, n_frames, fps):
    """Bone rotations and root location (matrix_basis) for planned armature-space poses.

    Args:
        rest: _rest_data(obj).
        pose: callable(t seconds) -> {bone: 4x4 armature-space pose matrix}.

    Returns:
        (bone names, {bone: (n_frames, 4)} sign-continuous quaternions,
        {bone: (n_frames, 3)} locations, zero but for the root).
    """
    names = [b.name for b in obj.data.bones]
    quats = {n: np.zeros((n_frames, 4)) for n in names}
    locs = {n: np.zeros((n_frames, 3)) for n in names}
    inv_rest = {n: np.linalg.inv(rest[n]["matrix"]) for n in names}
    # B_i = R_i^-1 R_p P_p^-1 P_i (root: B = R^-1 P); the first factor is constant
    pre = {n: inv_rest[n] @ rest[rest[n]["parent"]]["matrix"] if rest[n]["parent"] else inv_rest[n]
           for n in names}
    for f in range(n_frames):
        P = pose(f / fps)
        for n in names:
            par = rest[n]["parent"]
            B = pre[n] @ P[n] if par is None else pre[n] @ (_rigid_inv(P[par]) @ P[n])
            q = _mat_to_quat(B[:3, :3])
            if f and q @ quats[n][f - 1] < 0.0:
                q = -q
            quats[n][f] = q
            if par is None:
                locs[n][f] = B[:3, 3]
    return names, quats, locs


def key_pose_action(obj, name, names, quats, locs, n_frames):
    """A new layered action keying every frame of ``names``' rotation and location.

    Args:
        quats, locs: {bone: (n_frames, 4)}, {bone: (n_frames, 3)} channel values.

    Returns:
        (action, slot, channelbag), so callers can add more curves to the same slot.
    """
    act = bpy.data.actions.new(name)
    slot = act.slots.new(id_type="OBJECT", name=obj.name)
    bag = act.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    co = np.empty((n_frames, 2))
    co[:, 0] = np.arange(1, n_frames + 1, dtype=float)
    for n in names:
        for path, arr in (("rotation_quaternion", quats[n]), ("location", locs[n])):
            for i in range(arr.shape[1]):
                fc = new_fcurve(bag, f'pose.bones["{n}"].{path}', i, n)
                fc.keyframe_points.add(n_frames)
                co[:, 1] = arr[:, i]
                fc.keyframe_points.foreach_set("co", co.ravel())
                fc.keyframe_points.foreach_set("interpolation", [LINEAR] * n_frames)
                fc.update()
    return act, slot, bag


# --------------------------------------------------------------------------------------
# Scene pieces
# --------------------------------------------------------------------------------------

def _setup_scene(scene, n_frames, fps):
    scene.render.fps = fps
    scene.render.fps_base = 1.0
    scene.frame_start = 1
    scene.frame_end = n_frames
    scene.frame_current = 1
    scene.unit_settings.system = "METRIC"
    scene.unit_settings.scale_length = 1.0
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x = 480
    scene.render.resolution_y = 270
    scene.render.resolution_percentage = 100


def add_ground(scene, size=40.0, name="Ground"):
    h = size / 2.0
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(-h, -h, 0.0), (h, -h, 0.0), (h, h, 0.0), (-h, h, 0.0)], [], [(0, 1, 2, 3)])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj["ragdoll_collider"] = True
    scene.collection.objects.link(obj)
    return obj


def add_camera(scene, target, half_width, name="Camera"):
    """A camera at the character's left front side (+X, -Y) framing 2*half_width."""
    import mathutils

    lens_min = 24.0
    dist = max(7.0, half_width * lens_min / 18.0)
    direction = mathutils.Vector((1.0, -0.35, 0.12)).normalized()
    tgt = mathutils.Vector(target)
    loc = tgt + direction * dist
    cam_data = bpy.data.cameras.new(name)
    cam_data.lens = min(50.0, 18.0 * dist / half_width)
    cam_data.clip_end = max(100.0, 3 * dist)
    cam = bpy.data.objects.new(name, cam_data)
    cam.location = loc
    cam.rotation_mode = "QUATERNION"
    cam.rotation_quaternion = (tgt - loc).to_track_quat("-Z", "Y")
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def add_sun(scene, name="Sun"):
    light = bpy.data.lights.new(name, type="SUN")
    light.energy = 3.0
    obj = bpy.data.objects.new(name, light)
    obj.location = (4.0, 4.0, 10.0)
    obj.rotation_euler = (math.radians(40.0), 0.0, math.radians(35.0))
    scene.collection.objects.link(obj)
    return obj


# --------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------

def build_walk_scene(duration_s=5.0, fps=24, params=None):
    """Fill the current (empty) file with the walk scene; return the armature object.

    The armature ``Humanoid`` walks along -Y at ~1.2 m/s (after standing still for
    0.3 s and ramping up), driven by the NLA strip ``Walk`` (no active action).
    ``params`` overrides entries of ``WALK``.
    """
    scene = bpy.context.scene
    n_frames = int(round(duration_s * fps))
    if n_frames < 2:
        raise ValueError("duration too short")
    _setup_scene(scene, n_frames, fps)
    obj = create_humanoid("Humanoid")
    act, slot, planner = bake_walk_action(obj, n_frames, fps, "Walk", params)

    ad = obj.animation_data_create()
    ad.action = None
    track = ad.nla_tracks.new()
    track.name = "Walk"
    strip = track.strips.new("Walk", 1, act)
    strip.action_slot = slot
    strip.extrapolation = "HOLD"

    add_ground(scene)
    y_end = planner.pelvis_y((n_frames - 1) / fps)
    add_camera(scene, (0.0, 0.5 * y_end, 0.85), 0.5 * abs(y_end) + 0.9)
    add_sun(scene)
    scene.frame_set(1)
    return obj


def add_humanoid_copy(source, name, offset_m, animated=True):
    """A second character: a copy of ``source`` (bones, settings and, if ``animated``, its
    NLA walk; otherwise it stands in the rest pose) moved by ``offset_m`` (x, y, z)."""
    obj = source.copy()
    obj.data = source.data.copy()
    obj.name = obj.data.name = name
    obj.location = [a + b for a, b in zip(source.location, offset_m)]
    if not animated:
        obj.animation_data_clear()
    for collection in source.users_collection:
        collection.objects.link(obj)
    add_body(obj)
    return obj


SCENES = {
    "walk": build_walk_scene,
}


def all_scenes():
    """Every sample scene builder by name: the walk here, the others in their own modules
    (imported late, because they build on this module)."""
    sys.path.insert(0, HERE)
    from lift_carry import build_lift_carry_scene
    from world_scenes import SCENES as WORLD_SCENES

    return {**SCENES, "lift_carry": build_lift_carry_scene, **WORLD_SCENES}


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
        if "--" in argv:  # tolerate `blender -b -P build.py -- --only walk`
            argv = argv[argv.index("--") + 1:]
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", choices=sorted(all_scenes()),
                        help="build only this scene (repeatable)")
    parser.add_argument("--outdir", default=HERE)
    args = parser.parse_args(argv)
    scenes = all_scenes()
    for name in args.only or sorted(scenes):
        bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
        scenes[name]()
        path = os.path.join(args.outdir, f"{name}.blend")
        bpy.context.preferences.filepaths.save_version = 0  # no <name>.blend1 backups
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
