"""The weak balance as a feature (falls, the get-up, the rejoin): its hooks and recorder."""

from ..features import Feature, Recorder
from ..support import find_legs
from .get_up import GetUp
from .rejoin import Rejoin, moved_targets
from .weak_balance import WeakBalance


class BalanceFeature(Feature):
    """The weak root balance: hits above a threshold make the character limp and fall.

    Args:
        settings: physics.balance.weak_balance.BalanceSettings.

    What can hit: the character's own balls, animated colliders and the other characters
    of the world; attach it after the balls and after every character's Simulation exists.
    """

    def __init__(self, settings):
        self.settings = settings
        self.balance = None

    def attach(self, simulation):
        model = simulation.model
        hitters = [geom for feature in simulation.features
                   for geom in feature.hitters(simulation)]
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
            placed = simulation.moved_targets(rejoin.matrix()) if rejoin.active else None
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

    def reported_targets(self, simulation, targets, frames):
        """The animation where each rejoin moved it."""
        return moved_targets(targets, frames, self.balance.rejoin.events)

    def warnings(self, simulation, frames, report):
        return list(self.balance.get_up.warnings) if self.balance.get_up is not None else []

    def substep_watcher(self, simulation):
        launched = any(feature.hitting(simulation) for feature in simulation.features)
        watch = self.balance.watching and (
            launched or bool(simulation.ragdoll.mocap_bodies) or simulation.near_another())
        return self.balance.after_substep if watch else None

    def after_frame(self, simulation):
        self.balance.after_frame(simulation.frame, simulation.ragdoll.frame_dt_s)


class GetUpRecorder(Recorder):
    """The get-ups for the report (physics.balance.get_up records them as they happen)."""

    name = "get_up"

    def __init__(self, get_up):
        self.get_up = get_up

    def report(self, inputs):
        return self.get_up.report()
