"""The thrown ball as a feature: its hooks into the model and the Simulation, and its recorder."""

import numpy as np

from ..features import Feature, Recorder
from ..transforms import rigid
from .projectile import Thrower, add_projectile, throw_warning


class BallFeature(Feature):
    """A ball thrown at the character: parked until its launch frame, then thrown.

    Args:
        projectile: physics.ball.projectile.ProjectileSpec.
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

    def hitters(self, simulation):
        return [self.thrower.geom]

    def hitting(self, simulation):
        return self.thrower.launched

    def before_frame(self, simulation, target, next_target, inputs):
        self.thrower.before_frame(simulation.frame + 1, simulation.facing_xy())
        return target, next_target

    def recorder(self, simulation, frames):
        return BallRecorder(self, simulation, frames)

    def warnings(self, simulation, frames, report):
        """The throw's frame outside the bake, and a ball fast enough to pass through the
        body between two physics steps."""
        ball, dt = self.projectile, simulation.ragdoll.physics_dt_s
        warning = throw_warning(ball, int(frames[0]), int(frames[-1]),
                                1.0 / simulation.ragdoll.frame_dt_s)
        warnings = [warning] if warning else []
        if ball.speed_ms * dt > ball.radius_m:
            warnings.append(
                f"The ball '{ball.name}' moves {ball.speed_ms * dt * 100:.3g} cm per physics "
                f"step ({ball.speed_ms:g} m/s at {1 / dt:.0f} Hz), more than its radius "
                f"({ball.radius_m * 100:g} cm): it can pass through the body without hitting "
                f"it; lower its speed below {ball.radius_m / dt:.3g} m/s, or raise physics_hz")
        return warnings


class BallRecorder(Recorder):
    """The ball's world pose, frame by frame."""

    name = "ball"

    def __init__(self, feature, simulation, frames):
        self.feature, self.simulation = feature, simulation
        self.ball_pose = np.empty((len(frames), 4, 4))

    def record(self, index, world):
        data, body = self.simulation.data, self.feature.thrower.body
        self.ball_pose[index] = rigid(data.xmat[body].reshape(3, 3), data.xpos[body])

    def report(self, inputs):
        return {"ball_pose": self.ball_pose}
