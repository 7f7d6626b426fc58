"""The example feature, a constant wind: it pushes the body, and only when it blows."""

import mujoco
import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig
from active_ragdoll.physics.feature_registry import FEATURE_NAMES, feature_kinds
from active_ragdoll.physics.setting_tables import ALL_SETTINGS_BY_NAME, FEATURE_OF
from active_ragdoll.physics.wind import WIND_SETTINGS, WindFeature, wind_features
from physics_helpers import standing_simulation, with_features

FRAMES = 24


def _drift(features, frames=FRAMES):
    """(3,) how far the free-standing test humanoid's root moves over ``frames`` frames, m."""
    simulation, target = standing_simulation(RagdollConfig(pin_strength=0.0))
    simulation = with_features(simulation, features)
    simulation.reset(1, target)
    root = simulation.ragdoll.body_ids[0]
    start = simulation.data.xpos[root].copy()
    for _ in range(frames):
        simulation.step_frame(target, target)
    return simulation.data.xpos[root] - start


def test_the_wind_pushes_the_body_the_way_it_blows():
    still, along_x, along_y = _drift([]), _drift([WindFeature(150.0, 0.0)]), _drift(
        [WindFeature(150.0, 90.0)])
    assert along_x[0] - still[0] > 0.1, "150 N along +X pushes the root along +X"
    assert along_y[1] - still[1] > 0.1, "heading 90 degrees pushes along +Y"
    assert abs(along_x[1] - still[1]) < 0.5 * (along_x[0] - still[0])


def test_the_force_on_the_bodies_adds_up_to_the_wind_force_shared_by_mass():
    simulation, target = standing_simulation()
    wind = WindFeature(80.0, 30.0)
    simulation = with_features(simulation, [wind])
    simulation.reset(1, target)
    simulation.step_frame(target, target)
    bodies = simulation.ragdoll.body_ids
    applied = simulation.data.xfrc_applied[bodies, :3]
    heading = np.radians(30.0)
    assert applied.sum(axis=0) == pytest.approx(80.0 * np.array([np.cos(heading),
                                                                np.sin(heading), 0.0]))
    masses = simulation.model.body_mass[bodies]
    assert np.linalg.norm(applied, axis=1) / masses == pytest.approx(80.0 / masses.sum())


def test_no_wind_by_default_and_the_registry_gives_it_its_settings():
    values = {setting.name: setting.default for setting in WIND_SETTINGS}
    assert wind_features(values) == [], "off by default: a bake is as without it"
    assert len(wind_features({**values, "wind_force_n": 5.0})) == 1
    assert "wind" in FEATURE_NAMES and any(kind.name == "wind" for kind in feature_kinds())
    assert FEATURE_OF["wind_force_n"] == "wind" and "wind_heading_deg" in ALL_SETTINGS_BY_NAME


def test_drag_sets_the_density_of_an_inline_model_the_strongest_wins():
    """A feature's add_to_spec on a small MJCF built inline, as mujoco's own tests do."""
    from active_ragdoll.physics.config import AIR_DENSITY_KG_M3
    from active_ragdoll.physics.drag import DragFeature
    from active_ragdoll.physics.features import BuildContext

    spec = mujoco.MjSpec.from_string("""
        <mujoco><worldbody><body name="box"><freejoint/>
          <geom type="box" size=".1 .1 .1" mass="1"/></body></worldbody></mujoco>""")
    for coefficient in (2.0, 0.5):
        DragFeature(coefficient).add_to_spec(spec, None, "", BuildContext())
    model = spec.compile()
    assert model.opt.density == pytest.approx(2.0 * AIR_DENSITY_KG_M3)
    data = mujoco.MjData(model)
    data.qvel[0] = 10.0
    mujoco.mj_step(model, data)
    assert data.qvel[0] < 10.0, "the air slows the moving box"
