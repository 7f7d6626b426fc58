"""Run the physics core on the Blender-free test humanoid."""

import numpy as np

from active_ragdoll.physics import (RagdollConfig, Simulation, TargetPose, build_model,
                                    plan_bodies, target_from_world)
from active_ragdoll.physics.tracking import TrackingLog
from humanoid_data import make_skeleton

FPS = 24


def standing_simulation(config=None, fps=FPS):
    """(simulation, standing target) for the test humanoid in its rest pose."""
    config = config or RagdollConfig()
    skeleton = make_skeleton()
    ragdoll = build_model(plan_bodies(skeleton, config.total_mass_kg), config, fps)
    simulation = Simulation(ragdoll, config)
    target = target_from_world(ragdoll, skeleton.rest_world)
    simulation.reset(1, target)
    return simulation, target


class Run:
    """What run_frames saw: the TrackingLog and the targets it is measured against."""

    def __init__(self, log, targets):
        self.log, self.targets = log, TargetPose.stack(targets)

    def summary(self):
        return self.log.summary(self.targets)

    @property
    def root_height_m(self):
        return self.log.qpos[:, 2]


def run_frames(simulation, targets):
    """Step through ``targets`` (a list; the first is the current state); returns a Run."""
    frames = np.arange(simulation.frame + 1, simulation.frame + len(targets))
    log = TrackingLog(simulation, frames)
    for index in range(1, len(targets)):
        simulation.step_frame(targets[index - 1], targets[index])
        log.record()
    return Run(log, targets[1:])


def body_index(simulation, name):
    return simulation.ragdoll.layout.names.index(name)


def body_position(simulation, name):
    return simulation.body_world()[body_index(simulation, name), :3, 3].copy()


def arm_swing_targets(frames, amplitude_deg=50.0, fps=FPS, mass=70.0):
    """Targets that swing both arms forward and back (same model as standing_simulation)."""
    from active_ragdoll.physics.transforms import quat_exp, quat_multiply

    simulation, rest = standing_simulation(RagdollConfig(total_mass_kg=mass), fps)
    names = simulation.ragdoll.layout.names[1:]
    targets = []
    for frame in range(frames):
        angle = np.deg2rad(amplitude_deg) * np.sin(2 * np.pi * frame / fps)
        joint = rest.joint_quat.copy()
        for side in "LR":
            index = names.index(f"upper_arm.{side}")
            joint[index] = quat_multiply(joint[index], quat_exp(np.array([angle, 0.0, 0.0])))
        targets.append(type(rest)(joint, rest.root_pos, rest.root_quat, rest.com_pos))
    return targets


def balance_of(simulation):
    """The physics.balance.weak_balance.WeakBalance of ``simulation``'s balance feature."""
    from active_ragdoll.physics.balance.feature import BalanceFeature

    return simulation.feature(BalanceFeature).balance


def load_of(simulation):
    """``simulation``'s physics.load.feature.LoadFeature (its hold, posture and pose)."""
    from active_ragdoll.physics.load.feature import LoadFeature

    return simulation.feature(LoadFeature)


def with_features(simulation, features, fps=FPS):
    """A Simulation of ``simulation``'s layout and config with ``features`` built into its
    model and attached (physics.features.Feature, in order)."""
    ragdoll = build_model(simulation.ragdoll.layout, simulation.config, fps, features)
    result = Simulation(ragdoll, simulation.config)
    result.attach(features)
    return result
