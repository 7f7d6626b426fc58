"""After a fall: the report says when the body came to rest and whether it lies on its back,
front or side (the start of a get-up), from the simulated bodies."""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig
from active_ragdoll.physics.fallen import fallen_state
from physics_helpers import body_index, run_frames, standing_simulation

FRAMES = 96  # 4 s at 24 fps: long enough to fall and lie still


def pushed_over(direction_sign, **settings):
    """(fallen_state, Run) of the test humanoid, its balance and joints weakened, pushed at the
    chest along (+1) or against (-1) the way it faces."""
    config = RagdollConfig(pin_strength=0.0, kp=40.0, **settings)
    simulation, target = standing_simulation(config)
    facing = simulation.facing_xy()
    push = direction_sign * 40.0 * np.append(facing / np.linalg.norm(facing), 0.0)
    simulation.apply_impulse(body_index(simulation, "chest"), push)
    run = run_frames(simulation, [target] * FRAMES)
    summary = run.summary()
    return fallen_state(run.log, run.targets, summary["fall_frame"]), run


@pytest.mark.parametrize("sign, lying", [(1.0, "front"), (-1.0, "back")])
def test_a_body_pushed_over_comes_to_rest_on_the_side_it_was_pushed_to(sign, lying):
    fallen, run = pushed_over(sign)
    assert fallen is not None, "it fell"
    assert fallen["lying"] == lying
    assert abs(fallen["facing_up"]) > 0.7
    assert fallen["pelvis_height_m"] < 0.3
    assert fallen["rest_frame"] is not None
    rest = int(np.flatnonzero(run.log.frames == fallen["rest_frame"])[0])
    moved = np.linalg.norm(run.log.body_pos[rest:, 0] - run.log.body_pos[rest, 0], axis=-1)
    assert moved.max() < 0.1, "at rest from then on"


def test_a_standing_body_has_no_fallen_state():
    simulation, target = standing_simulation()
    run = run_frames(simulation, [target] * 24)
    assert run.summary()["fall_frame"] is None
    assert fallen_state(run.log, run.targets, None) is None


def test_the_heavy_ball_lays_the_sample_on_its_back_until_it_is_hoisted():
    """ball_hit with a 10 kg ball at 10 m/s, hit in the chest from the front: on its back at
    the lowest, and (without 'stay down') up again before it ever lies still."""
    import os

    import bpy

    from active_ragdoll.addon.bake import bake
    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "ball_hit.blend"))
    source, scene = bpy.data.objects["Humanoid"], bpy.context.scene
    source.active_ragdoll.bake_to = "PHYSICS"
    source.active_ragdoll.ball.ball_mass_kg, source.active_ragdoll.ball.ball_speed_ms = 10.0, 10.0
    fallen = bake(source, scene, 1, 240)["fallen"]
    assert fallen["lying"] == "back" and fallen["pelvis_height_m"] < 0.2
    assert fallen["rest_frame"] is None, "the root pin lifts it after the limp time"
    source.active_ragdoll.world.stay_down = True
    fallen = bake(source, scene, 1, 240)["fallen"]
    assert fallen["lying"] == "back" and fallen["rest_frame"] is not None


def test_after_a_fall_the_character_gets_up_where_it_fell_not_back_on_its_path():
    """A standing target hit by a 10 kg ball: the body falls back about a third of a metre,
    and the animation it recovers into is moved there (feet where they lie), so the pin does
    not drag it back to the spot it was hit on."""
    from test_world import throw

    simulation, _, root, _, target = throw(10.0, 10.0, frames=200)
    events = simulation.balance.rejoin.events
    assert len(events) == 1 and simulation.balance.fallen
    offset = np.array(events[0]["offset_m"])
    assert np.linalg.norm(offset) > 0.2, "it fell away from the spot"
    pelvis = simulation.data.xipos[simulation.ragdoll.body_ids[0]]
    assert root[-1] > 0.9 * target.root_pos[2], "up again"
    moved = pelvis[:2] - target.com_pos[0][:2]
    assert np.linalg.norm(moved - offset) < 0.1, "it stands where it rejoined"
