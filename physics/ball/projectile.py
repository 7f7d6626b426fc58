"""A ball thrown at the ragdoll: a free sphere that waits, then flies at a chosen bone."""

from dataclasses import dataclass

import mujoco
import numpy as np

from ..config import GRAVITY_MS2
from ..environment import ENVIRONMENT_GROUP, collider_label
from ..errors import RagdollError
from ..settings import Setting, by_name

PROJECTILE_GROUP = 3
PARKED_Z_M = -50.0
BALL_SAMPLE = "the ball-hit sample (sample_scenes/world_scenes.py): a hand-thrown ball"
BALL_SETTINGS = (
    Setting("ball_mass_kg", 0.5, 0.0, 1000.0, "kg", "Mass", "Mass of the ball",
            source=BALL_SAMPLE, soft_maximum=50.0, above_minimum=True),
    Setting("ball_radius_m", 0.1, 0.0, 10.0, "m", "Radius", "Radius of the ball",
            source=BALL_SAMPLE, soft_maximum=1.0, above_minimum=True),
    Setting("ball_speed_ms", 8.0, 0.0, 1e6, "m/s", "Speed", "Launch speed",
            source=BALL_SAMPLE, soft_maximum=100.0, above_minimum=True),
    Setting("ball_launch_frame", 48, -1e6, 1e6, "frame", "Launch Frame",
            "Frame at which the ball is thrown", source=BALL_SAMPLE + " at 2 s of 24 fps",
            soft_maximum=1000, integer=True),
    Setting("ball_distance_m", 2.0, 0.0, 1000.0, "m", "Distance",
            "How far in front of the target bone the ball starts",
            source=BALL_SAMPLE, soft_maximum=20.0, above_minimum=True),
)
BALL_SETTINGS_BY_NAME = by_name(BALL_SETTINGS)
BALL_TARGET_BONE = "chest"


@dataclass(frozen=True, eq=False)
class ProjectileSpec:
    """One thrown ball.

    Attributes:
        name: name for messages and keys.
        mass_kg, radius_m, speed_ms: the ball.
        launch_frame: frame at which it is released.
        target_body: layout body index it is aimed at.
        distance_m: how far from the target it starts, in front of the character.
    """

    name: str
    mass_kg: float
    radius_m: float
    speed_ms: float
    launch_frame: int
    target_body: int
    distance_m: float

    def __post_init__(self):
        for field in ("mass_kg", "radius_m", "speed_ms", "distance_m"):
            try:
                BALL_SETTINGS_BY_NAME[f"ball_{field}"].check(getattr(self, field))
            except RagdollError as error:
                raise RagdollError(f"Ball '{self.name}': {error}") from None


def arrival_frame(projectile, fps):
    """Frame (float) at which the ball reaches its target: launch + distance / speed."""
    return projectile.launch_frame + projectile.distance_m / projectile.speed_ms * fps


def throw_warning(projectile, first_frame, last_frame, fps):
    """A warning when the ball is not thrown in the baked frames or cannot reach its target
    by the last one, else None.

    The run starts at ``first_frame`` and steps to ``last_frame``: a ball is released while
    stepping into its launch frame, so that frame must be after the first and not after the
    last; a ball that is not released stays parked below the floor (Thrower).
    """
    launch = projectile.launch_frame
    if not first_frame < launch <= last_frame:
        return (f"The ball '{projectile.name}' is thrown at frame {launch} "
                f"(ball_launch_frame), outside the baked frames {first_frame}-{last_frame}: "
                f"it is not thrown in this bake; set ball_launch_frame between "
                f"{first_frame + 1} and {last_frame}, bake a range that contains it, or turn "
                "the ball off")
    arrival = arrival_frame(projectile, fps)
    if arrival <= last_frame:
        return None
    return (f"The ball '{projectile.name}' needs {projectile.distance_m:g} m "
            f"(ball_distance_m) at {projectile.speed_ms:g} m/s (ball_speed_ms) to reach its "
            f"target: it would arrive at frame {int(np.ceil(arrival))}, after the last baked "
            f"frame {last_frame}, so it hits nothing; lower ball_distance_m, raise "
            f"ball_speed_ms, or bake to frame {int(np.ceil(arrival))}")


def add_projectile(spec, projectile, index, prefix="", slot=None):
    """Add the ball as a free body parked far below the world; returns its body name.

    Args:
        index: the ball's index among its character's balls.
        prefix: the character's name prefix (physics.model_builder.CharacterSpec).
        slot: the ball's index among all balls of the world, which parks each ball in its
            own place (default: ``index``).
    """
    name = f"{prefix}projectile_{index}"
    slot = index if slot is None else slot
    body = spec.worldbody.add_body(name=name, pos=[0.0, 0.0, PARKED_Z_M - 10.0 * slot])
    body.add_freejoint(name=f"{name}_joint")
    body.add_geom(name=f"{name}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                  size=[projectile.radius_m, 0, 0], mass=projectile.mass_kg,
                  group=PROJECTILE_GROUP, rgba=[0.9, 0.2, 0.2, 1.0])
    return name


class Thrower:
    """Keeps a ball parked until its launch frame, then throws it at its target.

    Args:
        simulation: physics.simulation.Simulation whose model contains the ball.
        projectile: ProjectileSpec.
        index: the ball's index among its character's balls (projectile_<index>).
    """

    def __init__(self, simulation, projectile, index):
        model = simulation.model
        name = simulation.ragdoll.named(f"projectile_{index}")
        self.simulation, self.projectile = simulation, projectile
        self.body = model.body(name).id
        joint = model.joint(f"{name}_joint")
        self.qpos, self.dof = joint.qposadr[0], joint.dofadr[0]
        self.geom = model.geom(f"{name}_geom").id
        self._parked = model.body_pos[self.body].copy()
        self.launched = False

    def before_frame(self, frame, facing_xy):
        """Park the ball, or launch it at ``frame`` == launch frame from in front; a ball
        stepped past its launch frame without being thrown (stepping began after it) stays
        parked."""
        data = self.simulation.data
        launch = self.projectile.launch_frame
        if frame < launch or (frame > launch and not self.launched):
            data.qpos[self.qpos:self.qpos + 3] = self._parked
            data.qvel[self.dof:self.dof + 6] = 0.0
            return
        if self.launched or frame != self.projectile.launch_frame:
            return
        target = data.xipos[self.simulation.ragdoll.body_ids[self.projectile.target_body]]
        facing = np.append(facing_xy / np.linalg.norm(facing_xy), 0.0)
        start = target + facing * self.projectile.distance_m
        self._check_clear_of_body(start)
        flight = self.projectile.distance_m / self.projectile.speed_ms
        velocity = (target - start) / flight + np.array([0.0, 0.0, 0.5 * GRAVITY_MS2 * flight])
        data.qpos[self.qpos:self.qpos + 3] = start
        data.qpos[self.qpos + 3:self.qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        data.qvel[self.dof:self.dof + 3] = velocity
        data.qvel[self.dof + 3:self.dof + 6] = 0.0
        mujoco.mj_forward(self.simulation.model, data)
        self._check_clear_of_colliders(frame)
        self.launched = True

    def _check_clear_of_body(self, start):
        data, model = self.simulation.data, self.simulation.model
        distance = min(np.linalg.norm(data.geom_xpos[g] - start) - model.geom_rbound[g]
                       for g in range(model.ngeom) if model.geom_group[g] == 1)
        if distance < self.projectile.radius_m:
            raise RagdollError(
                f"Ball '{self.projectile.name}' would start inside the character ("
                f"{self.projectile.distance_m:g} m from its target): raise its distance")

    def _check_clear_of_colliders(self, frame):
        """Raise RagdollError when the ball, just placed, overlaps a collider (the ground
        included): the contact would fling it away."""
        data, model = self.simulation.data, self.simulation.model
        reach = 2.0 * self.projectile.radius_m
        for geom in range(model.ngeom):
            body = model.geom_bodyid[geom]
            if model.geom_group[geom] != ENVIRONMENT_GROUP or (
                    body != 0 and model.body_mocapid[body] < 0):
                continue
            gap = mujoco.mj_geomDistance(model, data, geom, self.geom, reach, None)
            if gap < 0.0:
                projectile = self.projectile
                raise RagdollError(
                    f"Ball '{projectile.name}' would start {-gap:.3g} m inside "
                    f"{collider_label(self.simulation.ragdoll.spec, model.geom(geom).name)} at "
                    f"frame {frame}: with its radius of {projectile.radius_m:g} m "
                    f"(ball_radius_m), {projectile.distance_m:g} m in front of its target "
                    "(ball_distance_m), it overlaps it; lower ball_radius_m or change "
                    "ball_distance_m")
