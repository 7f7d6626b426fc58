"""A load the ragdoll can carry: a free body, grabbed by welds to the hands, that can drop.

The hold follows the thesis: when the grab switch is on and both hands touch (or nearly
touch) the load, a weld fixes it to each hand at their current relative pose; the hold
breaks, and the load drops, when the force the hands hold it with exceeds the break force.

That force is the load's own: its mass times its acceleration against gravity over the last
frame, ``m * |a - g|`` (what the welds together apply to it when nothing else touches it).
The force of one weld at one physics step, used before, also counts the two hands squeezing
the load between them and one step's chatter, which never pull a load out of a grip.

The load's weight comes onto the hands gradually (``carried_share``) as it leaves what it
rests on; the posture correction counts only that share. Counting the whole load from the
grab on moved the hips back ~12 cm while the box was still on the floor, which yanked it
up through the hands at 2.5 g (measured on the lift sample).
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import RagdollError
from ..settings import Setting, by_name, switch
from ..transforms import quat_from_matrix, rigid_inverse

LOAD_BODY = "load"
LOAD_GROUP = 2
LOAD_GEOM = "load_geom"
# A grip of a 2 kg box at 2 g (a quick lift) is ~40 N; people hold ~300-400 N with both hands
# before their grip slips (Mathiowetz et al., "Grip and pinch strength: normative data for
# adults", Arch. Phys. Med. Rehabil. 66, 1985: grip 400-500 N per hand, used here at a
# fraction because a box is held flat-handed, not gripped): 600 N a hand, 1200 N for the
# pair, which is what the holding force counts.
DEFAULT_BREAK_FORCE_N = 1200.0
GRAB_DISTANCE_M = 0.04
LOAD_MASS_KG = 10.0
WELD_SOLREF = [0.01, 1.0]
# The welds' impedance (MuJoCo solimp: d0, dwidth, width, midpoint, power). MuJoCo's default
# (0.9, 0.95) lets 5-10% of the unconstrained acceleration through, and a hand is light
# against the box, so its wrist servo turned the box in the hand: on the lift sample the 30
# kg box turned 10-25 degrees relative to the left hand while carried. At 0.999 it turns
# about 1 degree.
WELD_SOLIMP = [0.999, 0.9995, 0.001, 0.5, 2.0]
# How fast (share of the load's weight per second) the weight comes onto the hands once the
# load leaves what it rests on, and goes off them when it is set down: 0.25 s from floor to
# fully carried, about the time people take to take up a load's weight.
CARRY_RATE_PER_S = 4.0
# Multiplier of the holding hands' wrist stiffness and strength (kp, max torque) while they
# hold a load.
# A wrist servo stiff enough for a free hand (kp per kg of hand) chatters against the weld of
# a heavy load, whose weight the arms carry anyway: on the lift sample with correct joint
# limits, full wrist gains shook a 15 kg box at 6-12 Hz with a mean holding force of 700 N
# (its weight is 147 N); at a quarter, 156 N (and 317 N for 30 kg, weight 294 N). With the
# stiff welds (WELD_SOLIMP) the box no longer turns in the hands and the hands' own tilt is
# what is left: with the hips' shift made by the pin's point, at half the gains the 30 kg box
# tilts 0.22 rad at most over the carry (0.27 at a quarter, 0.26 at full gains, 0.31 at
# twice them); with the legs' posture 0.21 (0.21 at 0.35, 0.27 at full gains).
HELD_HAND_GAIN = 0.5
# Multiplier of the holding hands' wrist damping (kd). The chatter came from the wrists'
# spring against the weld; their damping is kept, so the box does not sway in the hands with
# every step: with the legs carrying the body, the 30 kg box tilted up to 0.34 rad at a
# quarter of the damping, 0.20 at full damping; at twice it the box dropped.
HELD_HAND_DAMPING = 1.0

LOAD_SETTINGS = (
    Setting("load_mass_kg", LOAD_MASS_KG, 0.0, 1e4, "kg", "Mass",
            "Mass of the load; 0 carries nothing",
            source="the lift-and-carry sample's box (sample_scenes/lift_carry.py)",
            soft_maximum=100.0),
    Setting("load_break_force_n", DEFAULT_BREAK_FORCE_N, 0.0, 1e6, "N", "Break Force",
            "Force the hands hold the load with (its mass times its acceleration against "
            "gravity) above which the hold breaks and the load drops",
            source="grip strength, Mathiowetz et al. 1985, at a fraction for a flat-handed "
                   "hold (physics/load/hold.py)", soft_maximum=5000.0),
    Setting("load_grab_distance_m", GRAB_DISTANCE_M, 0.0, 1.0, "m", "Reach",
            "How close both hands must come to the load to grab it",
            source="project default: a hand's thickness; the lift sample's hands reach the "
                   "box within it", soft_maximum=0.2),
)
LOAD_SETTINGS_BY_NAME = by_name(LOAD_SETTINGS)
# Defaults of the load's switches: grab off until keyed on; simulated as a box.
GRAB = False
# The name of the grab switch among a frame's animated inputs (Feature.before_frame).
GRAB_INPUT = "grab"
USE_BOX = True
USE_BOX_SETTING = switch("use_box", USE_BOX, "Box Shape",
                         "Simulate the load as a box of its dimensions (off: its convex hull)",
                         source="a box is what the samples carry")


@dataclass(frozen=True, eq=False)
class LoadSpec:
    """A carried object.

    Attributes:
        name: the Blender object's name (for messages and keys).
        mass_kg: its mass.
        pose_world: (4, 4) rigid world transform of its origin at the first frame.
        half_extents_m: (3,) half size of its box in its own frame, or None for a hull.
        hull_vertices_m: (k, 3) vertices of its convex hull in its own frame (metres), or None.
        break_force_n: holding force (N) at which the hold breaks (see the module docstring).
        grab_distance_m: how close both hands must come to the load for a grab.
    """

    name: str
    mass_kg: float
    pose_world: np.ndarray
    half_extents_m: np.ndarray = None
    hull_vertices_m: np.ndarray = None
    break_force_n: float = DEFAULT_BREAK_FORCE_N
    grab_distance_m: float = GRAB_DISTANCE_M

    def __post_init__(self):
        if not (np.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise RagdollError(f"Load '{self.name}' has mass {self.mass_kg!r} kg: it must be a "
                               "number above 0 (remove the load to carry nothing)")
        if not (np.isfinite(self.break_force_n) and self.break_force_n >= 0):
            raise RagdollError(f"Load '{self.name}' has break force {self.break_force_n!r} N: "
                               "it must be a number >= 0")
        if self.half_extents_m is None and self.hull_vertices_m is None:
            raise ValueError("LoadSpec needs half_extents_m or hull_vertices_m")
        box = self.half_extents_m is not None
        size = (np.asarray(self.half_extents_m) if box
                else np.ptp(self.hull_vertices_m, axis=0))
        if not np.all(size > 1e-4):
            shown = " x ".join(f"{100 * float(length):.3g}" for length in
                               (2.0 * size if box else size))
            raise RagdollError(f"Load '{self.name}' is flat or empty ({shown} cm along its x, "
                               "y and z): give it a thickness in every direction to be "
                               "carried")


def add_load(spec, load, hand_names, prefix=""):
    """Add ``load`` as a free body with one inactive weld per hand body named in ``hand_names``.

    ``prefix`` is the character's name prefix (physics.model_builder.CharacterSpec).
    """
    pose = load.pose_world
    name = prefix + LOAD_BODY
    body = spec.worldbody.add_body(name=name, pos=pose[:3, 3],
                                   quat=quat_from_matrix(pose[:3, :3]))
    body.add_freejoint(name=f"{name}_joint")
    if load.half_extents_m is not None:
        body.add_geom(name=prefix + LOAD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=list(map(float, load.half_extents_m)), mass=float(load.mass_kg),
                      rgba=[0.8, 0.6, 0.3, 1.0], group=LOAD_GROUP)
    else:
        spec.add_mesh(name=f"{name}_hull",
                      uservert=np.asarray(load.hull_vertices_m, dtype=float).ravel().tolist())
        body.add_geom(name=prefix + LOAD_GEOM, type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=f"{name}_hull", mass=float(load.mass_kg), group=LOAD_GROUP)
    for hand in hand_names:
        spec.add_equality(name=f"{prefix}grab_{hand}", type=mujoco.mjtEq.mjEQ_WELD,
                          objtype=mujoco.mjtObj.mjOBJ_BODY, name1=prefix + hand, name2=name,
                          active=False, solref=WELD_SOLREF, solimp=WELD_SOLIMP)


class Hold:
    """The grab state machine of one load, run once per frame.

    Args:
        simulation: physics.simulation.Simulation whose model has a load.
        load: the LoadSpec.
    """

    def __init__(self, simulation, load):
        model, named = simulation.model, simulation.ragdoll.named
        self.simulation = simulation
        self.load = load
        self.body = model.body(named(LOAD_BODY)).id
        self._dof = int(model.jnt_dofadr[model.body_jntadr[self.body]])
        self.spin_dofs = self._dof + np.arange(3, 6)  # the load's angular velocity, own frame
        self.geom = model.geom(named(LOAD_GEOM)).id
        layout = simulation.ragdoll.layout
        self.hands = [name for name, role in zip(layout.names, layout.roles) if role == "hand"]
        self.hand_indices = [body for body, role in enumerate(layout.roles) if role == "hand"]
        self.hand_bodies = [model.body(named(name)).id for name in self.hands]
        self.hand_geoms = [model.geom(named(f"{name}_geom")).id for name in self.hands]
        self.welds = [model.equality(named(f"grab_{name}")).id for name in self.hands]
        self.held = False
        self.dropped = False
        self.events = []
        self.weld_force_n = 0.0
        self._velocity = None
        self.carried_share = 0.0

    @property
    def carried_mass_kg(self):
        """The part of the load's mass whose weight the hands carry now (kg)."""
        return self.load.mass_kg * self.carried_share if self.held else 0.0

    def hand_distance_m(self):
        """Largest surface distance of any hand to the load (inf beyond the grab reach)."""
        model, data = self.simulation.model, self.simulation.data
        reach = 4.0 * self.load.grab_distance_m
        fromto = np.zeros(6)
        return max((mujoco.mj_geomDistance(model, data, geom, self.geom, reach, fromto)
                    for geom in self.hand_geoms), default=np.inf)

    def update(self, frame, grab_on):
        """Attach, keep, break or release the hold at the end of ``frame``; returns held.

        While the grab is on and the load is not held, every frame tries to catch it; once
        the hold breaks, the load stays down until the grab is switched off and on again.
        """
        if not grab_on:
            if self.held:
                self._release()
                self.events.append(("released", frame, self.weld_force_n))
            self.dropped = False
            return False
        if self.held:
            self.weld_force_n = self.holding_force_n()
            self._update_carried_share()
            if self.weld_force_n > self.load.break_force_n:
                self._release()
                self.dropped = True
                self.events.append(("dropped", frame, self.weld_force_n))
        elif not self.dropped and len(self.hands) >= 2 and (
                self.hand_distance_m() <= self.load.grab_distance_m):
            self._attach()
            self.events.append(("grabbed", frame, 0.0))
        return self.held

    def _attach(self):
        model, data = self.simulation.model, self.simulation.data
        load_pose = _body_pose(data, self.body)
        for weld, hand in zip(self.welds, self.hand_bodies):
            relative = rigid_inverse(_body_pose(data, hand)) @ load_pose
            model.eq_data[weld, 0:3] = 0.0
            model.eq_data[weld, 3:6] = relative[:3, 3]
            model.eq_data[weld, 6:10] = quat_from_matrix(relative[:3, :3])
            model.eq_data[weld, 10] = 1.0
            data.eq_active[weld] = 1
        self.held = True
        self._velocity = None

    def _release(self):
        self.carried_share = 0.0
        for weld in self.welds:
            self.simulation.data.eq_active[weld] = 0
        self.held = False

    def holding_force_n(self):
        """Force (N) needed to hold the load over the last frame: ``m * |a - g|``.

        ``a`` is the change of its linear velocity since the previous call over the frame's
        duration (the first call after a grab counts it as at rest). While the load still
        rests on something this counts its whole weight, so a load too heavy to hold drops
        as soon as it is grabbed.
        """
        simulation = self.simulation
        velocity = simulation.data.qvel[self._dof:self._dof + 3].copy()
        previous = velocity if self._velocity is None else self._velocity
        self._velocity = velocity
        acceleration = (velocity - previous) / simulation.ragdoll.frame_dt_s
        return float(self.load.mass_kg * np.linalg.norm(acceleration
                                                        - simulation.model.opt.gravity))

    def _update_carried_share(self):
        """Move carried_share toward 1 while nothing but the character touches the load, and
        toward 0 while it rests on something, by at most CARRY_RATE_PER_S."""
        simulation = self.simulation
        data, own = simulation.data, set(simulation.ragdoll.geoms.tolist())
        supported = any(self.geom in (c.geom1, c.geom2) and not {c.geom1, c.geom2} & own
                        for c in data.contact[:data.ncon])
        step = CARRY_RATE_PER_S * simulation.ragdoll.frame_dt_s
        self.carried_share = float(np.clip(
            self.carried_share + (-step if supported else step), 0.0, 1.0))


def _body_pose(data, body):
    pose = np.eye(4)
    pose[:3, :3] = data.xmat[body].reshape(3, 3)
    pose[:3, 3] = data.xpos[body]
    return pose
