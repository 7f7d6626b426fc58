"""Features of a character: one object each, hooked into the model and its Simulation.

In the style of dm_control's entities, a feature (a load it can grab and carry, a ball
thrown at it, the weak balance that lets it fall) is one object that

- adds itself to the MjSpec before the model is compiled (``add_to_spec``);
- finds its parts in the compiled model (``attach``);
- says whether a bake must step frame by frame for it (``interactive``);
- changes the whole range's animated targets before the run (``adapt_targets``: foot
  placement);
- changes the targets and the state before each animation frame (``before_frame``);
- may watch every physics step of the frame (``substep_watcher``), and set joint torques
  for the next step there (the load's levelling grip, physics.grip);
- looks at the frame once it is stepped (``after_frame``);
- records what it needs frame by frame and reports it (``recorder``).

Every hook has a default that does nothing, so a feature implements only what it needs. A
Simulation runs its features in order (load, balls, balance: the balance watches for the
balls that were launched this frame); foot placement and air drag are features too. How to add one: docs/DESIGN.md, "How to add a prop".
"""

from dataclasses import dataclass

import numpy as np

from .balance import WeakBalance
from .config import AIR_DENSITY_KG_M3
from .foot_placement import FootPlacer
from .get_up import GetUp
from .grip import LevelGrip
from .load import LOAD_BODY, Hold, add_load
from .posture import DEFAULT_POSTURE, Posture
from .projectile import Thrower, add_projectile
from .rejoin import Rejoin
from .support import find_legs
from .targets import target_from_world
from .transforms import rigid


@dataclass
class FrameInputs:
    """What the animation asks of the features at one frame, besides the target pose.

    Attributes:
        grab: the load's grab switch.
    """

    grab: bool = False


class BuildContext:
    """What the features of every character share while one world is built.

    Attributes:
        balls: how many balls the world has so far (each is parked in its own place).
    """

    def __init__(self):
        self.balls = 0


class Feature:
    """A feature of one character; see the module docstring for the hooks."""

    interactive = False
    adapts_targets = False

    def add_to_spec(self, spec, layout, prefix, context):
        """Add bodies, geoms, equalities or options to the world's MjSpec (before compile).

        Args:
            spec: the world's mujoco.MjSpec, with every character's bodies already in it.
            layout: the character's physics.layout.BodyLayout.
            prefix: the character's name prefix.
            context: the world's BuildContext.
        """

    def attach(self, simulation):
        """Find this feature's parts in the compiled model of ``simulation``."""

    def adapt_targets(self, simulation, world, frames):
        """Change the animated bone world frames (F, n, 4, 4) at ``frames`` (F,) of the whole
        range before the run (only when ``adapts_targets``); returns them, changed."""
        return world

    def before_frame(self, simulation, target, next_target, inputs):
        """Act before the next frame is stepped; returns (target, next_target), changed or not.

        Args:
            simulation: the character's Simulation (its state is the frame just done).
            target, next_target: one-frame TargetPoses the frame tracks from and to.
            inputs: this frame's FrameInputs.
        """
        return target, next_target

    def substep_watcher(self, simulation):
        """A callable to run after every physics step of the coming frame, or None."""
        return None

    def after_frame(self, simulation):
        """Look at the frame that was just stepped."""

    def recorder(self, simulation, frames):
        """A Recorder of this feature over ``frames`` (F,), or None when it records nothing."""
        return None


class Recorder:
    """Records one feature frame by frame during a bake and reports it."""

    name = ""

    def record(self, index, world):
        """Record the state at frame ``index``; ``world`` is the character's (F, n, 4, 4)
        animated bone world frames, for measures against the animation."""

    def report(self, grabs):
        """The report's part of this feature (JSON-ready, raw arrays allowed for the keys).

        Args:
            grabs: (F,) the animation's grab switch at each frame.
        """
        return {}


class LoadFeature(Feature):
    """A load the hands grab and carry, and the posture that keeps body and load balanced.

    Args:
        load: physics.load.LoadSpec.
        posture_method: one of physics.posture.POSTURE_METHODS.
    """

    interactive = True

    def __init__(self, load, posture_method=DEFAULT_POSTURE):
        self.load, self.posture_method = load, posture_method
        self.hold = self.posture = self.grip = None
        self._grip_watcher = None

    def add_to_spec(self, spec, layout, prefix, context):
        hands = [name for name, role in zip(layout.names, layout.roles) if role == "hand"]
        add_load(spec, self.load, hands, prefix)
        for name, role in zip(layout.names, layout.roles):
            if role in ("hand", "forearm"):
                spec.add_exclude(bodyname1=prefix + name, bodyname2=prefix + LOAD_BODY)

    def attach(self, simulation):
        self.hold = Hold(simulation, self.load)
        self.posture = Posture(simulation, self.hold, self.posture_method)
        self.grip = LevelGrip(simulation, self.hold)

    def before_frame(self, simulation, target, next_target, inputs):
        was_held = self.hold.held
        self.hold.update(simulation.frame, inputs.grab)
        if self.hold.held != was_held:
            simulation.apply_gains(simulation.config, keep_base=True)
        self.posture.update()
        self._grip_watcher = self.grip.watcher(target)
        return self.posture.apply(target), self.posture.apply(next_target)

    def substep_watcher(self, simulation):
        return self._grip_watcher

    def recorder(self, simulation, frames):
        return LoadRecorder(self, simulation, frames)


class LoadRecorder(Recorder):
    """The load's pose, whether it is held, and the posture's measures, frame by frame."""

    name = "load"

    def __init__(self, feature, simulation, frames):
        self.feature, self.simulation, self.frames = feature, simulation, frames
        count = len(frames)
        self.load_pose = np.empty((count, 4, 4))
        self.held = np.zeros(count, dtype=bool)
        self.lean = np.zeros(count)
        self.support = np.zeros(count)
        self.carried = np.zeros(count, dtype=bool)
        self.knee_flexion = np.zeros((count, 2))
        self.pelvis_shift = np.zeros(count)
        self.tilt = np.zeros(count)
        self.hand_gap = np.zeros(count)
        self._grab_up = None
        posture = feature.posture
        self.trunk_body = posture.chest if posture.chest is not None else posture.spine
        layout = simulation.ragdoll.layout
        self.trunk_bone = layout.bones[self.trunk_body] if self.trunk_body is not None else None
        self.legs = find_legs(layout)

    def record(self, index, world):
        simulation, hold, posture = self.simulation, self.feature.hold, self.feature.posture
        self.load_pose[index] = simulation.load_pose()
        self.held[index] = hold.held
        self._record_carry(index, world)
        if index and hold.held and self.trunk_bone is not None:
            self.support[index] = posture.support_distance_m()
            if posture.direction is not None:
                simulated_up = simulation.body_world()[self.trunk_body, :3, 1]
                animated_up = world[index, self.trunk_bone, :3, 1]
                self.lean[index] = float(np.dot(animated_up - simulated_up, posture.direction))

    def _record_carry(self, index, world):
        """While the hands carry the whole load: each knee's extra flexion over the
        animation's (rad), the pelvis's shift from the animation's along the facing
        direction (m, negative is back), the load's tilt since the grab (rad) and the
        largest gap between a hand and the load (m)."""
        simulation, hold = self.simulation, self.feature.hold
        if not hold.held:
            self._grab_up = None
            return
        rotation = self.load_pose[index, :3, :3]
        if self._grab_up is None:
            self._grab_up = rotation.T @ np.array([0.0, 0.0, 1.0])
        self.tilt[index] = np.arccos(np.clip((rotation @ self._grab_up)[2], -1.0, 1.0))
        self.carried[index] = hold.carried_share >= 1.0
        layout, bodies = simulation.ragdoll.layout, simulation.body_world()
        for leg_index, leg in enumerate(self.legs):
            chain = [leg[role] for role in ("thigh", "shin", "foot")]
            simulated = _flexion(*(bodies[body, :3, 3] for body in chain))
            animated = _flexion(*(world[index, layout.bones[body], :3, 3] for body in chain))
            self.knee_flexion[index, leg_index] = simulated - animated
        facing = simulation.facing_xy()
        facing = facing / max(np.linalg.norm(facing), 1e-9)
        shift = bodies[0, :2, 3] - world[index, layout.bones[0], :2, 3]
        self.pelvis_shift[index] = float(shift @ facing)
        reach = 4.0 * hold.load.grab_distance_m  # hand_distance_m's farthest measure
        self.hand_gap[index] = min(max(hold.hand_distance_m(), 0.0), reach)

    def report(self, grabs):
        hold, posture, held = self.feature.hold, self.feature.posture, self.held
        drops = [event for event in hold.events if event[0] == "dropped"]
        grab_frames = self.frames[grabs]
        lean, support = self.lean[held], self.support[held]
        return {
            "object": hold.load.name,
            "mass_kg": float(hold.load.mass_kg),
            "posture": posture.method,
            "grab_frames": ([int(grab_frames[0]), int(grab_frames[-1])]
                            if len(grab_frames) else None),
            "held_frames": int(held.sum()),
            "dropped": bool(drops),
            "drop_frame": int(drops[0][1]) if drops else None,
            "events": [{"event": kind, "frame": int(frame), "force_n": round(float(force), 1)}
                       for kind, frame, force in hold.events],
            "mean_trunk_lean_rad": float(lean.mean()) if held.any() else 0.0,
            "com_support_distance_m": {
                "mean": float(support.mean()) if held.any() else 0.0,
                "max": float(support.max()) if held.any() else 0.0},
            "com_in_support_fraction": float(np.mean(support == 0.0)) if held.any() else 0.0,
            "carry": self._carry_report(),
            "load_pose": self.load_pose,
        }

    def _carry_report(self):
        """The carry's measures (see _record_carry) over the frames the whole load is carried."""
        carried = self.carried
        if not carried.any():
            return None
        return {
            "frames": int(carried.sum()),
            "mean_extra_knee_flexion_rad": float(self.knee_flexion[carried].mean()),
            "mean_pelvis_shift_m": float(self.pelvis_shift[carried].mean()),
            "max_tilt_rad": float(self.tilt[carried].max()),
            "max_hand_gap_m": float(self.hand_gap[carried].max()),
        }


def _flexion(hip, knee, ankle):
    """Angle (rad) between the thigh (hip to knee) and the shin (knee to ankle): 0 straight."""
    thigh, shin = knee - hip, ankle - knee
    cosine = thigh @ shin / max(np.linalg.norm(thigh) * np.linalg.norm(shin), 1e-12)
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))


class BallFeature(Feature):
    """A ball thrown at the character: parked until its launch frame, then thrown.

    Args:
        projectile: physics.projectile.ProjectileSpec.
        index: its index among the character's balls.
    """

    interactive = True

    def __init__(self, projectile, index=0):
        self.projectile, self.index = projectile, index
        self.thrower = None

    def add_to_spec(self, spec, layout, prefix, context):
        add_projectile(spec, self.projectile, self.index, prefix, context.balls)
        context.balls += 1

    def attach(self, simulation):
        self.thrower = Thrower(simulation, self.projectile, self.index)

    def before_frame(self, simulation, target, next_target, inputs):
        self.thrower.before_frame(simulation.frame + 1, simulation.facing_xy())
        return target, next_target

    def recorder(self, simulation, frames):
        return BallRecorder(self, simulation, frames)


class BallRecorder(Recorder):
    """The ball's world pose, frame by frame."""

    name = "ball"

    def __init__(self, feature, simulation, frames):
        self.feature, self.simulation = feature, simulation
        self.ball_pose = np.empty((len(frames), 4, 4))

    def record(self, index, world):
        data, body = self.simulation.data, self.feature.thrower.body
        self.ball_pose[index] = rigid(data.xmat[body].reshape(3, 3), data.xpos[body])

    def report(self, grabs):
        return {"ball_pose": self.ball_pose}


class BalanceFeature(Feature):
    """The weak root balance: hits above a threshold make the character limp and fall.

    Args:
        settings: physics.balance.BalanceSettings.

    What can hit: the character's own balls, animated colliders and the other characters
    of the world; attach it after the balls and after every character's Simulation exists.
    """

    def __init__(self, settings):
        self.settings = settings
        self.balance = None

    def attach(self, simulation):
        model = simulation.model
        hitters = [feature.thrower.geom for feature in simulation.features
                   if isinstance(feature, BallFeature)]
        hitters += [g for g in range(model.ngeom)
                    if model.body_mocapid[model.geom_bodyid[g]] >= 0]
        hitters += [int(g) for other in simulation.others() for g in other.ragdoll.geoms]
        self.balance = WeakBalance(simulation, self.settings, hitters)
        self.balance.rejoin = Rejoin(simulation, self.balance)
        layout = simulation.ragdoll.layout
        if (self.settings.get_up.enabled and layout.humanoid and find_legs(layout)
                and any(role in ("spine", "chest") for role in layout.roles)):
            self.balance.get_up = GetUp(simulation, self.balance, self.settings.get_up)

    def before_frame(self, simulation, target, next_target, inputs):
        balance = self.balance
        rejoin, get_up = balance.rejoin, balance.get_up

        def moved(target, next_target):
            """The animation where the rejoin moved it, its feet placed there again."""
            feet = simulation.foot_placement
            placed = feet.placed_where_moved(simulation, rejoin) if (
                feet is not None and rejoin.active) else None
            return placed if placed is not None else (rejoin.apply(target),
                                                      rejoin.apply(next_target))

        if get_up is None:
            rejoin.update(target)
        elif get_up.steering:
            return get_up.targets(rejoin, moved, target, next_target, balance.time_s,
                                  simulation.ragdoll.frame_dt_s)
        return moved(target, next_target)

    def recorder(self, simulation, frames):
        return GetUpRecorder(self.balance.get_up) if self.balance.get_up else None

    def substep_watcher(self, simulation):
        launched = any(feature.thrower.launched for feature in simulation.features
                       if isinstance(feature, BallFeature))
        watch = self.balance.watching and (
            launched or bool(simulation.ragdoll.mocap_bodies) or simulation.near_another())
        return self.balance.after_substep if watch else None

    def after_frame(self, simulation):
        self.balance.after_frame(simulation.frame, simulation.ragdoll.frame_dt_s)


class GetUpRecorder(Recorder):
    """The get-ups for the report (physics.get_up records them as they happen)."""

    name = "get_up"

    def __init__(self, get_up):
        self.get_up = get_up

    def report(self, grabs):
        return self.get_up.report()


class FootPlacementFeature(Feature):
    """Feet placed on stairs and uneven ground: ray casts and two-bone leg IK on the targets.

    Args:
        settings: physics.foot_placement.FootPlacementSettings.

    Attributes:
        placer: its physics.foot_placement.FootPlacer (after attach); live preview places
            one frame at a time with it.
    """

    adapts_targets = True

    def __init__(self, settings):
        self.settings = settings
        self.placer = None
        # Unplaced bone world frames by frame number, and the last moved frame placed again.
        self._unplaced, self._moved = {}, None

    def attach(self, simulation):
        self.placer = FootPlacer(simulation.ragdoll, self.settings)

    def adapt_targets(self, simulation, world, frames):
        self._unplaced = dict(zip((int(frame) for frame in frames), world))
        self._moved = None
        return self.placer.place(world)[0]

    def unplaced_bodies(self, simulation, frames):
        """(F, nb, 4, 4) world frames of the bodies at ``frames`` before foot placement (the
        animation on its own floor), or None unless every frame's unplaced pose is kept (a
        bake keeps the whole range)."""
        if not all(int(frame) in self._unplaced for frame in frames):
            return None
        world = np.stack([self._unplaced[int(frame)] for frame in frames])
        return world[:, simulation.ragdoll.layout.bones]

    def remember(self, frame, world):
        """Keep frame ``frame``'s unplaced bone world frames (n, 4, 4) (live preview places
        one frame at a time), with the frame before it."""
        kept = {frame: np.array(world)}
        if frame - 1 in self._unplaced:
            kept[frame - 1] = self._unplaced[frame - 1]
        self._unplaced = kept

    def placed_where_moved(self, simulation, rejoin):
        """(target, next target) of the frame about to be stepped, from the animation moved by
        ``rejoin`` (physics.rejoin.Rejoin) and its feet placed again on the surfaces where it
        now is: the whole range was placed where the animation was. None without the
        unplaced frames (a frame jumped to in live preview)."""
        frame = int(simulation.frame)
        if frame not in self._unplaced or frame + 1 not in self._unplaced:
            return None
        move = rejoin.matrix()
        if self._moved is not None and self._moved[0] == (frame, move.tobytes()):
            target, placed = self._moved[1], self._moved[2]
        else:
            target, placed = self._place_moved(simulation, frame, move, None)
        next_target, next_placed = self._place_moved(simulation, frame + 1, move, placed)
        self._moved = ((frame + 1, move.tobytes()), next_target, next_placed)
        return target, next_target

    def _place_moved(self, simulation, frame, move, previous):
        frames = move @ self._unplaced[frame]
        placed = self.placer.place_one(frames, previous)
        return target_from_world(simulation.ragdoll, frames), placed


class DragFeature(Feature):
    """Air drag on the character's bodies (MuJoCo's fluid model, one density per world).

    Args:
        coefficient: 0 none, 1 still air; a world shared by characters uses the strongest.
    """

    def __init__(self, coefficient):
        self.coefficient = float(coefficient)

    def add_to_spec(self, spec, layout, prefix, context):
        spec.option.density = max(spec.option.density, AIR_DENSITY_KG_M3 * self.coefficient)
