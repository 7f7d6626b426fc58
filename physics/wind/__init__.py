"""A constant wind: the example of a feature in its own folder (docs/DESIGN.md, "How to add a
feature"). Its settings table and its feature class are all it declares; the registry line
"wind" (physics/feature_registry.py) gives it its Blender properties, panel, ``--set`` keys,
report settings and rows of docs/SETTINGS.md."""

import numpy as np

from ..features import Feature, FeatureKind
from ..settings import Setting

WIND_SETTINGS = (
    Setting("wind_force_n", 0.0, 0.0, 500.0, "N", "Wind Force",
            "Force of a constant wind on the whole character, shared over its bodies by "
            "mass; 0 is no wind",
            source="off, so a bake is as without wind; a storm of 30 m/s pushes an adult "
                   "with about 500 N (0.5 * 1.2 kg/m^3 * (30 m/s)^2 * 1 m^2)",
            soft_maximum=200.0),
    Setting("wind_heading_deg", 0.0, -360.0, 360.0, "deg", "Wind Heading",
            "Direction the wind blows toward, in the ground plane: 0 along +X, 90 along +Y",
            source="along +X"),
)


class WindFeature(Feature):
    """A constant horizontal force on every body of the character, in proportion to its mass.

    The force is MuJoCo's ``xfrc_applied`` of the bodies, written before each frame and again
    after every physics step (an impulse, physics.world, clears its body's after its step),
    so the character is stepped frame by frame.

    Args:
        force_n: the whole character's force, N.
        heading_deg: the direction it blows toward, degrees from +X toward +Y.
    """

    interactive = True

    def __init__(self, force_n, heading_deg=0.0):
        heading = np.radians(heading_deg)
        self.force_n = np.array([np.cos(heading), np.sin(heading), 0.0]) * float(force_n)
        self._bodies = self._forces = None

    def attach(self, simulation):
        self._bodies = simulation.ragdoll.body_ids
        masses = simulation.model.body_mass[self._bodies]
        self._forces = masses[:, None] / masses.sum() * self.force_n

    def before_frame(self, simulation, target, next_target, inputs):
        self._blow(simulation)
        return target, next_target

    def substep_watcher(self, simulation):
        return lambda: self._blow(simulation)

    def _blow(self, simulation):
        """Set each body's share of the force, (nb, 3) N, for the next physics step."""
        simulation.data.xfrc_applied[self._bodies, :3] = self._forces


def wind_features(values):
    """[WindFeature] when ``wind_force_n`` is above 0, else none (a bake as without it)."""
    force = values["wind_force_n"]
    return [WindFeature(force, values["wind_heading_deg"])] if force > 0 else []


FEATURE = FeatureKind("wind", WIND_SETTINGS, build=wind_features)
