"""Build a MuJoCo model of a ragdoll from a BodyLayout with ``mujoco.MjSpec``.

Each body is built in its bone's rest frame (origin at the head, +Y toward the tail), so a
ball joint's quaternion is the bone's rotation relative to its rest pose. Control lives in
MuJoCo's own actuators, so nothing but target updates runs in Python during a step:

- per ball joint, an SO(3) geodesic servo ``kp*log(q^-1 q_target)`` whose torque norm is
  clamped to the joint's max torque, joint damping ``-kd*omega`` (integrated implicitly, so
  light bodies such as toes stay stable at any gain) and three motors that feed the target's
  velocity forward (``+kd*omega_target``), together the thesis' PD torque;
- at the root, an SO(3) servo on the root's orientation and three position servos pulling the
  root's centre of mass toward the target's (the thesis' root force/torque);
- optional per-bone pins: three position servos on a bone's centre of mass;
- per humanoid joint, its anatomical range per axis (physics.joint_ranges): one-sided
  springs inside the ball joint's cone.

Several characters can share one model (``build_world``): each one's bodies, joints,
actuators, load and balls carry its own name prefix, and they collide with each other and
with the same colliders.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from .anthropometry import HEEL_BACK_FRACTION
from .config import GRAVITY_MS2
from .environment import ENVIRONMENT_GROUP, add_colliders
from .features import BuildContext
from .joint_ranges import AXIS_NAMES, joint_ranges
from .support import find_legs, limb_support_bodies
from .transforms import quat_from_matrix

GROUND_NAME = "ground"
# The geom group of every ragdoll capsule (a contact with one is a hit on a character).
RAGDOLL_GROUP = 1
WORLD_SITE = "world_origin"
FOOT_ROLES = ("foot", "toe")
# Contact time constant (s) and damping ratio of the body capsules. MuJoCo's default 0.02 s
# lets a standing character sink ~2 cm into the floor; 4 ms keeps it to a few mm. MuJoCo
# raises the time constant to twice the timestep at low physics rates.
CONTACT_SOLREF = [0.004, 1.0]
# Joint-limit time constant (s) and damping ratio. MuJoCo's default 0.02 s lets a limb run far
# past its cone (an elbow driven by 60 N*m: 26 degrees); with 4 ms a servo driving a joint
# 30 degrees past its cone at full strength is stopped within 4 degrees of it
# (tests/test_joint_limits.py).
LIMIT_SOLREF = [0.004, 1.0]
# Most torque a per-axis range spring pushes back with, in multiples of its joint's strength
# (layout.strength_nm, N*m): a joint started far outside its range (a pose keyed past it)
# comes back instead of being flung. Uncapped, a knee started 98 degrees past its range took
# 8000 N*m, whipped its toe to 400 rad/s in one step and MuJoCo reset the simulation.
RANGE_SPRING_STRENGTHS = 2.0


@dataclass(eq=False)
class RagdollModel:
    """A compiled MuJoCo model and where each ragdoll part lives inside it.

    Attributes:
        layout: the BodyLayout it was built from.
        spec: the MjSpec of its whole world (kept for MJCF export).
        model: the compiled MjModel of its whole world.
        substeps: physics steps per animation frame.
        frame_dt_s: duration of one animation frame in seconds.
        body_ids: (nb,) MuJoCo body id of each layout body.
        joint_qpos_adr: (nb-1,) qpos address of the ball joint of bodies 1..nb-1.
        joint_dof_adr: (nb-1,) dof address of those joints.
        joint_actuators: (nb-1,) actuator id of each joint servo.
        joint_motors: (nb-1, 3) actuator ids of each joint's feed-forward motors (x, y, z).
        root_rotation_actuator: actuator id of the root orientation servo.
        root_spin_motors: (3,) actuator ids of the motors that feed the animation's angular
            velocity forward on the root (world x, y, z torque).
        root_position_actuators: (3,) actuator ids of the root position servos (x, y, z).
        pin_bodies: (k,) layout body index of each pinned non-root body.
        pin_actuators: (k, 3) actuator ids of their position servos.
        com_local: (nb, 3) centre of mass of each body in its own frame, metres.
        root_inertia_kgm2: whole-body rotational inertia about the root in the rest pose.
        joint_inertia_kgm2: (nb-1,) smallest rotational inertia of the bodies each ball joint
            moves, about the joint, in the rest pose.
        foot_geoms: geom ids of the foot and toe capsules and the heel spheres (empty for
            non-humanoids).
        heel_geoms: {foot body index: geom id of its heel sphere}.
        leg_springs: (legs,) actuator id of each leg's axial spring (physics.support.find_legs
            order; empty unless the ragdoll has two legs).
        limb_supports: (k,) actuator id of the vertical support of each body of
            ``limb_support_bodies(layout)`` (physics.support; empty for non-humanoids).
        mocap_bodies: {collider name: mocap id} of animated colliders.
        prefix: name prefix of this character's bodies, joints, actuators, load and balls
            ('' when it is alone in its model).
        root_qpos_adr: qpos address of the root's free joint (position, then quaternion).
        root_dof_adr: dof address of the root's free joint (linear, then angular).
        geoms: (ng,) geom ids of this character's body capsules.
        joint_ranges: physics.joint_ranges.JointRanges of its joints.
        range_actuators: (k,) actuator ids of its per-axis range springs, in
            ``joint_ranges.bounds()`` order.
    """

    layout: object
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    substeps: int
    frame_dt_s: float
    body_ids: np.ndarray
    joint_qpos_adr: np.ndarray
    joint_dof_adr: np.ndarray
    joint_actuators: np.ndarray
    joint_motors: np.ndarray
    root_rotation_actuator: int
    root_spin_motors: np.ndarray
    root_position_actuators: np.ndarray
    pin_bodies: np.ndarray
    pin_actuators: np.ndarray
    com_local: np.ndarray
    root_inertia_kgm2: float
    joint_inertia_kgm2: np.ndarray
    foot_geoms: np.ndarray
    heel_geoms: dict
    leg_springs: np.ndarray
    limb_supports: np.ndarray
    mocap_bodies: dict
    prefix: str
    root_qpos_adr: int
    root_dof_adr: int
    geoms: np.ndarray
    joint_ranges: object
    range_actuators: np.ndarray

    def named(self, name):
        """The model's name of this character's element ``name`` (a bone, 'load', ...)."""
        return self.prefix + name

    def own_geom_mask(self):
        """(ngeom,) bool: the geoms of this character's body, its capsules and the heel
        spheres both (what touches the ground for it)."""
        mask = np.zeros(self.model.ngeom, dtype=bool)
        mask[self.geoms] = True
        mask[self.foot_geoms] = True
        return mask

    @property
    def physics_dt_s(self):
        """Fixed physics timestep in seconds."""
        return self.frame_dt_s / self.substeps

    def to_xml(self):
        """The model as MJCF text."""
        return self.spec.to_xml()


@dataclass(frozen=True, eq=False)
class CharacterSpec:
    """One character to build into a world.

    Attributes:
        layout: physics.layout.BodyLayout.
        config: physics.config.RagdollConfig (physics rate and pinned bones are used here;
            gains are applied by Simulation.apply_gains and can change without a rebuild).
        features: its physics.features.Feature objects (a load, balls, the weak balance),
            which add their parts to the world's spec and are attached to its Simulation.
        prefix: name prefix of its elements; must differ between characters of one world.
    """

    layout: object
    config: object
    features: tuple = ()
    prefix: str = ""


@dataclass(eq=False)
class WorldModel:
    """One compiled model holding one or more characters.

    Attributes:
        spec: the MjSpec.
        model: the compiled MjModel, shared by every character.
        characters: RagdollModel of each character, in CharacterSpec order.
        substeps: physics steps per animation frame.
        frame_dt_s: duration of one animation frame in seconds.
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    characters: tuple
    substeps: int
    frame_dt_s: float


def substeps_per_frame(physics_hz, fps):
    """Whole physics steps per frame so that simulated time equals frame time."""
    return max(1, int(round(physics_hz / fps)))


def build_model(layout, config, fps, features=(), colliders=()):
    """Compile the MuJoCo model of one character alone in its world; see build_world.

    ``features`` (physics.features.Feature) add their parts to it; attach the same objects
    to its Simulation (Simulation.attach).

    Returns:
        Its RagdollModel (names carry no prefix).
    """
    character = CharacterSpec(layout, config, tuple(features))
    return build_world([character], fps, colliders).characters[0]


def build_world(characters, fps, colliders=()):
    """Compile one MuJoCo model of ``characters`` for an animation at ``fps`` frames per second.

    All characters step at the highest physics rate any of them asks for.

    Args:
        characters: CharacterSpec of each character (distinct prefixes).
        fps: animation frame rate (Blender's fps / fps_base).
        colliders: physics.environment.ColliderSpec of the scene; without any, a ground
            plane at z = 0.

    Returns:
        WorldModel.
    """
    prefixes = [character.prefix for character in characters]
    if not characters or len(set(prefixes)) != len(prefixes):
        raise ValueError(f"build_world needs characters with distinct prefixes, got {prefixes}")
    substeps = max(substeps_per_frame(c.config.physics_hz, fps) for c in characters)
    frame_dt = 1.0 / fps
    name = characters[0].layout.skeleton.name if len(characters) == 1 else "world"
    spec = _make_spec(name, frame_dt / substeps, ground=not colliders)
    pinned, ranges = [], []
    for character in characters:
        _add_bodies(spec, character.layout, character.prefix)
        names = character.layout.names
        pinned.append([body for body in range(1, len(names))
                       if character.config.bone_pin.get(names[body], 0.0) > 0])
        _add_actuators(spec, names, pinned[-1], character.prefix)
        ranges.append(joint_ranges(character.layout))
        _add_range_springs(spec, character.layout, ranges[-1], character.prefix)
        _add_leg_springs(spec, character.layout, character.prefix)
        _add_limb_supports(spec, character.layout, character.prefix)
    mocap = add_colliders(spec, colliders)
    _exclude_rest_contacts(spec, characters)
    context = BuildContext()
    for character in characters:
        for feature in character.features:
            feature.add_to_spec(spec, character.layout, character.prefix, context)
    model = spec.compile()
    inertia = _rest_inertia(model)
    mocap_ids = {name: model.body(body).mocapid[0] for name, body in mocap.items()}
    ragdolls = tuple(
        _locate_character(spec, model, inertia, character, pins, joints, substeps, frame_dt,
                          mocap_ids)
        for character, pins, joints in zip(characters, pinned, ranges))
    return WorldModel(spec, model, ragdolls, substeps, frame_dt)


def _locate_character(spec, model, inertia, character, pinned, ranges, substeps, frame_dt,
                      mocap):
    """RagdollModel of one character: where its parts are in the compiled ``model``."""
    layout, prefix = character.layout, character.prefix
    names = [prefix + name for name in layout.names]
    body_ids = np.array([model.body(name).id for name in names])
    joints = [model.joint(f"{name}_joint") for name in names[1:]]
    root = model.joint(f"{names[0]}_joint")
    feet = [model.geom(f"{name}_geom").id for name, role in zip(names, layout.roles)
            if role in FOOT_ROLES]
    legs = find_legs(layout) if layout.humanoid else []
    leg_springs = np.array([model.actuator(f"{names[leg['foot']]}_leg_spring").id
                            for leg in legs], dtype=int)
    limb_supports = np.array([model.actuator(f"{names[body]}_support").id
                              for body in limb_support_bodies(layout)], dtype=int)
    heels = {body: model.geom(f"{name}_heel").id for body, (name, role)
             in enumerate(zip(names, layout.roles)) if role == "foot" and layout.humanoid}
    feet += list(heels.values())
    root_dofs = root.dofadr[0] + np.arange(3, 6)
    range_actuators = np.array([model.actuator(_range_spring_name(names[body], axis, sign)).id
                                for body, axis, sign, _ in ranges.bounds()], dtype=int)
    _set_range_stiffness(spec, model, inertia, ranges, range_actuators,
                         np.array([j.dofadr[0] for j in joints], dtype=int), layout.strength_nm)
    return RagdollModel(
        layout=layout,
        spec=spec,
        model=model,
        substeps=substeps,
        frame_dt_s=frame_dt,
        body_ids=body_ids,
        joint_qpos_adr=np.array([j.qposadr[0] for j in joints], dtype=int),
        joint_dof_adr=np.array([j.dofadr[0] for j in joints], dtype=int),
        joint_actuators=np.array([model.actuator(f"{n}_servo").id for n in names[1:]], dtype=int),
        joint_motors=np.array([[model.actuator(f"{n}_feedforward_{axis}").id for axis in "xyz"]
                               for n in names[1:]], dtype=int).reshape(-1, 3),
        root_rotation_actuator=model.actuator(f"{prefix}root_orientation_pin").id,
        root_spin_motors=np.array(
            [model.actuator(f"{prefix}root_spin_feedforward_{axis}").id for axis in "xyz"],
            dtype=int),
        root_position_actuators=np.array(
            [model.actuator(f"{prefix}root_pin_{axis}").id for axis in "xyz"], dtype=int),
        pin_bodies=np.array(pinned, dtype=int),
        pin_actuators=np.array(
            [[model.actuator(f"{names[b]}_pin_{axis}").id for axis in "xyz"] for b in pinned],
            dtype=int).reshape(-1, 3),
        com_local=model.body_ipos[body_ids].copy(),
        root_inertia_kgm2=float(np.mean(inertia[root_dofs, root_dofs])),
        joint_inertia_kgm2=np.array([np.linalg.eigvalsh(inertia[a:a + 3, a:a + 3]).min()
                                     for a in (j.dofadr[0] for j in joints)]),
        foot_geoms=np.array(feet, dtype=int),
        heel_geoms=heels,
        leg_springs=leg_springs,
        limb_supports=limb_supports,
        mocap_bodies=mocap,
        prefix=prefix,
        root_qpos_adr=int(root.qposadr[0]),
        root_dof_adr=int(root.dofadr[0]),
        geoms=np.array([model.geom(f"{name}_geom").id for name in names], dtype=int),
        joint_ranges=ranges,
        range_actuators=range_actuators,
    )


def _make_spec(name, timestep_s, ground=True):
    spec = mujoco.MjSpec()
    # Every angle we give the spec (joint ranges) is in radians; MjSpec reads degrees by default.
    spec.compiler.degree = False
    spec.modelname = f"{name}_ragdoll"
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -GRAVITY_MS2]
    if ground:
        spec.worldbody.add_geom(name=GROUND_NAME, type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0.0, 0.0, 1.0], rgba=[0.5, 0.5, 0.5, 1.0],
                                group=ENVIRONMENT_GROUP)
    spec.worldbody.add_site(name=WORLD_SITE)
    return spec


def _add_bodies(spec, layout, prefix):
    """Add one character's bodies, ball joints, capsules and COM sites under the world."""
    rest_local = layout.rest_local()
    bodies = []
    for body, bone_name in enumerate(layout.names):
        name = prefix + bone_name
        parent = spec.worldbody if layout.parents[body] < 0 else bodies[layout.parents[body]]
        frame = rest_local[body]
        spec_body = parent.add_body(name=name, pos=frame[:3, 3],
                                    quat=quat_from_matrix(frame[:3, :3]))
        if body == 0:
            spec_body.add_freejoint(name=f"{name}_joint")
        else:
            spec_body.add_joint(name=f"{name}_joint", type=mujoco.mjtJoint.mjJNT_BALL,
                                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                                range=[0.0, float(layout.cone_rad[body])],
                                solref_limit=LIMIT_SOLREF)
        length = float(layout.lengths_m[body])
        spec_body.add_geom(name=f"{name}_geom", mass=float(layout.masses_kg[body]),
                           solref=CONTACT_SOLREF, group=RAGDOLL_GROUP,
                           **capsule_geometry(length, float(layout.radii_m[body])))
        spec_body.add_site(name=f"{name}_com", pos=[0.0, 0.5 * length, 0.0])
        if layout.humanoid and layout.roles[body] == "foot":
            spec_body.add_geom(name=f"{name}_heel", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                               size=[float(layout.radii_m[body]), 0.0, 0.0], mass=0.0,
                               pos=heel_position(layout, body), solref=CONTACT_SOLREF,
                               group=RAGDOLL_GROUP)
        bodies.append(spec_body)


def heel_position(layout, body):
    """(3,) centre of a foot's heel sphere in the foot bone's frame, m.

    The foot bone runs from the ankle to the ball, so its capsule has no heel: the ankle is
    the back edge of the sole and a character whose centre of mass is over its ankles tips
    backward. The heel sphere (the foot capsule's radius) is level with the sole (the foot's
    and toe's capsules) in the rest pose, HEEL_BACK_FRACTION of the foot bone's length behind
    the ankle; "down" is from the pelvis to the feet, so a rest pose lying down gets the
    same heel.
    """
    rest = layout.skeleton.rest_world[layout.bones]
    feet = [foot for foot, role in enumerate(layout.roles) if role == "foot"]
    up = rest[0, :3, 3] - rest[feet, :3, 3].mean(axis=0)
    up /= np.linalg.norm(up)
    length, radius = float(layout.lengths_m[body]), float(layout.radii_m[body])
    axis, ankle = rest[body, :3, 1], rest[body, :3, 3]
    sole = min(_capsule_bottom(layout, sole, up) for sole in [body] + [
        child for child, parent in enumerate(layout.parents)
        if parent == body and layout.roles[child] == "toe"])
    forward = axis - (axis @ up) * up
    reach = float(np.linalg.norm(forward))
    forward = forward / reach if reach > 1e-6 else np.zeros(3)
    heel = ankle - forward * HEEL_BACK_FRACTION * length
    heel += (min(sole + radius, float(ankle @ up)) - heel @ up) * up
    return rest[body, :3, :3].T @ (heel - ankle)


def _capsule_bottom(layout, body, up):
    """Lowest height along ``up`` (3,) of a body's capsule surface in the rest pose, m."""
    rest = layout.skeleton.rest_world[layout.bones[body]]
    length, radius = float(layout.lengths_m[body]), float(layout.radii_m[body])
    ends = [rest[:3, 3] + rest[:3, 1] * min(radius, 0.5 * length),
            rest[:3, 3] + rest[:3, 1] * max(length - radius, 0.5 * length)]
    return min(float(end @ up) for end in ends) - radius


def capsule_geometry(length_m, radius_m):
    """MjSpec geom fields of a bone's capsule in the bone frame (+Y from head to tail).

    The capsule, caps included, spans the bone from head to tail, so it never reaches past
    a joint into the next segment (or into the floor below an ankle). A bone shorter than
    its diameter becomes a sphere at its middle.
    """
    if length_m <= 2.0 * radius_m:
        return {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "size": [radius_m, 0.0, 0.0],
                "pos": [0.0, 0.5 * length_m, 0.0]}
    return {"type": mujoco.mjtGeom.mjGEOM_CAPSULE, "size": [radius_m, 0.0, 0.0],
            "fromto": [0.0, radius_m, 0.0, 0.0, length_m - radius_m, 0.0]}


def _add_actuators(spec, bone_names, pinned, prefix):
    quat_chart = mujoco.mjtCtrlChart.mjCHART_QUAT
    names = [prefix + name for name in bone_names]
    for name in names[1:]:
        servo = spec.add_actuator(name=f"{name}_servo", target=f"{name}_joint",
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT)
        servo.set_to_orientation(kp=1.0, kv=0.0, ctrlspec=quat_chart)
        servo.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        servo.forcerange = [0.0, 1.0]
        for axis_index, axis in enumerate("xyz"):
            gear = [0.0] * 6
            gear[axis_index] = 1.0
            spec.add_actuator(name=f"{name}_feedforward_{axis}", target=f"{name}_joint",
                              trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=gear)
    root_site = f"{names[0]}_com"
    servo = spec.add_actuator(name=f"{prefix}root_orientation_pin", target=root_site,
                              trntype=mujoco.mjtTrn.mjTRN_SITE, refsite=WORLD_SITE)
    servo.set_to_orientation(kp=1.0, kv=0.0, ctrlspec=quat_chart)
    servo.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    servo.forcerange = [0.0, 1.0]
    for axis_index, axis in enumerate("xyz"):
        gear = [0.0] * 6
        gear[3 + axis_index] = 1.0
        spec.add_actuator(name=f"{prefix}root_spin_feedforward_{axis}", target=root_site,
                          trntype=mujoco.mjtTrn.mjTRN_SITE, refsite=WORLD_SITE, gear=gear)
    for label, body in [(f"{prefix}root", 0)] + [(names[b], b) for b in pinned]:
        for axis_index, axis in enumerate("xyz"):
            gear = [0.0] * 6
            gear[axis_index] = 1.0
            pin = spec.add_actuator(name=f"{label}_pin_{axis}", target=f"{names[body]}_com",
                                    trntype=mujoco.mjtTrn.mjTRN_SITE, refsite=WORLD_SITE,
                                    gear=gear)
            pin.set_to_position(kp=1.0, kv=0.0)
            pin.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            pin.forcerange = [-1.0, 1.0]


def _range_spring_name(body_name, axis, sign):
    return f"{body_name}_range_{AXIS_NAMES[axis]}_{'max' if sign > 0 else 'min'}"


def _add_range_springs(spec, layout, ranges, prefix):
    """Per finite bound of ``ranges`` (the layout's JointRanges), a one-sided spring on its
    ball joint.

    The actuator's length is the joint's rotation vector along the axis (its gear), so its
    affine bias ``k*(bound - angle) - b*omega``, clamped to push only back into the range,
    is zero inside the range and a stiff damped spring past the bound. Its gains depend on
    the compiled inertia (_set_range_stiffness); ctrl plays no part.
    """
    for body, axis, sign, _ in ranges.bounds():
        name = prefix + layout.names[body]
        spring = spec.add_actuator(name=_range_spring_name(name, axis, sign),
                                   target=f"{name}_joint", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                   gear=[*ranges.axes[body, axis], 0.0, 0.0, 0.0])
        spring.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        spring.gainprm[0] = 0.0
        spring.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        spring.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        spring.forcerange = [0.0, 1.0] if sign < 0 else [-1.0, 0.0]


def _set_range_stiffness(spec, model, inertia, ranges, actuators, joint_dofs, strength_nm):
    """Give each range spring the stiffness and damping of a MuJoCo limit (LIMIT_SOLREF's
    time constant, at least two physics steps, critically damped) for the joint's inertia
    about its axis in the rest pose, pushing only back into the range and at most
    RANGE_SPRING_STRENGTHS times the joint's strength; written into the compiled ``model``
    and the ``spec`` (MJCF export)."""
    tau = max(LIMIT_SOLREF[0], 2.0 * model.opt.timestep)
    for actuator, (body, axis, sign, bound) in zip(actuators, ranges.bounds()):
        dofs = joint_dofs[body - 1] + np.arange(3)
        direction = ranges.axes[body, axis]
        axis_inertia = float(direction @ inertia[np.ix_(dofs, dofs)] @ direction)
        stiffness = axis_inertia / tau**2
        damping = 2.0 * axis_inertia / tau
        bias = [stiffness * bound, -stiffness, -damping]
        most = RANGE_SPRING_STRENGTHS * float(strength_nm[body])
        force = [0.0, most] if sign < 0 else [-most, 0.0]
        model.actuator_biasprm[actuator, :3] = bias
        model.actuator_forcerange[actuator] = force
        spring = spec.actuator(model.actuator(actuator).name)
        spring.biasprm[:3] = bias
        spring.forcerange = force


def _add_leg_springs(spec, layout, prefix):
    """Per leg of a humanoid, a spatial tendon from the pelvis's centre of mass to the foot's
    and a servo on its length: the stance leg's axial spring (physics.support sets its gains
    each frame; zero while the root pin carries the body). The tendon's force pulls both ends
    along the line between them, so it is internal: no net force or torque on the body. The
    pelvis end is a site of its own: the load's posture moves the root pin's site."""
    if not layout.humanoid:
        return
    root_body = spec.body(f"{prefix}{layout.names[0]}")
    root = root_body.add_site(name=f"{prefix}{layout.names[0]}_legs",
                              pos=[0.0, 0.5 * float(layout.lengths_m[0]), 0.0]).name
    for leg in find_legs(layout):
        foot = f"{prefix}{layout.names[leg['foot']]}"
        tendon = spec.add_tendon(name=f"{foot}_leg")
        tendon.wrap_site(root)
        tendon.wrap_site(f"{foot}_com")
        spring = spec.add_actuator(name=f"{foot}_leg_spring", target=f"{foot}_leg",
                                   trntype=mujoco.mjtTrn.mjTRN_TENDON)
        spring.set_to_position(kp=0.0, kv=0.0)


def _add_limb_supports(spec, layout, prefix):
    """Per body of ``limb_support_bodies``, a vertical servo between the pelvis's site and
    the body's centre of mass: a site actuator with the pelvis site as its reference, its
    length the pelvis's height above the body (physics.support turns its gear to the world's
    vertical and sets its gains each frame; zero while the body does not carry). Like the leg
    springs it is internal: the ground carries its push, or the body lifts."""
    root = f"{prefix}{layout.names[0]}_legs"
    for body in limb_support_bodies(layout):
        name = f"{prefix}{layout.names[body]}"
        support = spec.add_actuator(name=f"{name}_support", target=f"{name}_com",
                                    trntype=mujoco.mjtTrn.mjTRN_SITE, refsite=root)
        support.gear = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
        support.set_to_position(kp=0.0, kv=0.0)


def _exclude_rest_contacts(spec, characters):
    """Exclude contacts between a character's bodies whose capsules touch in the rest pose.

    MuJoCo already skips parent-child pairs; this also removes e.g. the two thighs meeting
    the pelvis, which would otherwise push each other apart at every step. Pairs of two
    characters are kept: characters collide with each other.
    """
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    owner = np.full(model.nbody, -1)
    for index, character in enumerate(characters):
        for name in character.layout.names:
            owner[model.body(character.prefix + name).id] = index
    pairs = set()
    for contact in data.contact[: data.ncon]:
        if RAGDOLL_GROUP not in (model.geom_group[contact.geom1], model.geom_group[contact.geom2]):
            continue
        if model.geom_group[contact.geom1] != model.geom_group[contact.geom2]:
            continue
        bodies = sorted((model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]))
        if owner[bodies[0]] != owner[bodies[1]]:
            continue
        pairs.add(tuple(model.body(b).name for b in bodies))
    for first, second in sorted(pairs):
        spec.add_exclude(bodyname1=first, bodyname2=second)


def _rest_inertia(model):
    """(nv, nv) joint-space inertia matrix in the rest pose."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return full
