"""A crate on the floor in front of the character: a free box it can bump into (the example
prop of docs/DESIGN.md, "How to add a prop")."""

import mujoco
import numpy as np

from .features import Feature, Recorder
from .settings import Setting

CRATE_SETTINGS = (
    Setting("crate_mass_kg", 20.0, 0.1, 1e4, "kg", "Crate Mass", "Mass of the crate",
            source="a moving box of books"),
    Setting("crate_distance_m", 0.6, 0.0, 10.0, "m", "Crate Distance",
            "How far in front of the character's root the crate stands at the first frame",
            source="within a step of the sample walker"),
)
PROP_SETTINGS = ("crate", CRATE_SETTINGS)
HALF_SIZE_M = 0.2


class CrateFeature(Feature):
    """A free box of ``mass_kg`` standing ``position`` (3,) on the floor.

    Args:
        mass_kg: its mass.
        position: (3,) where its centre starts, m.
    """

    def __init__(self, mass_kg, position):
        self.mass_kg, self.position = float(mass_kg), np.asarray(position, float)
        self.body = None

    def add_to_spec(self, spec, layout, prefix, context):
        body = spec.worldbody.add_body(name=prefix + "crate", pos=self.position)
        body.add_freejoint()
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[HALF_SIZE_M] * 3,
                      mass=self.mass_kg)

    def attach(self, simulation):
        self.body = simulation.model.body(simulation.ragdoll.prefix + "crate").id

    def recorder(self, simulation, frames):
        return CrateRecorder(self, simulation)


class CrateRecorder(Recorder):
    """How far the crate was pushed."""

    name = "crate"

    def __init__(self, feature, simulation):
        self.feature, self.simulation = feature, simulation
        self.farthest_m = 0.0

    def record(self, index, world):
        moved = self.simulation.data.xpos[self.feature.body] - self.feature.position
        self.farthest_m = max(self.farthest_m, float(np.linalg.norm(moved[:2])))

    def report(self, grabs):
        return {"mass_kg": self.feature.mass_kg, "pushed_m": self.farthest_m}
