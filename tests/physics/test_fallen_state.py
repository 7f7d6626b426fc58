"""After a fall: the body comes to rest on its back, front or side (physics.balance.fallen),
and, recovering without a get-up, rejoins the animation where it fell."""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig
from active_ragdoll.physics.balance.fallen import fallen_state
from physics_helpers import balance_of, body_index, run_frames, standing_simulation
from .test_ball_hits import throw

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


def test_after_a_fall_the_character_gets_up_where_it_fell_not_back_on_its_path():
    """A standing target hit by a 10 kg ball, with the old recovery (get-up off): the body
    falls back about a third of a metre, and the animation it recovers into is moved there
    (feet where they lie), so the pin does not drag it back to the spot it was hit on."""
    from active_ragdoll.physics.balance.get_up import GetUpSettings

    simulation, _, root, _, target = throw(10.0, 10.0, frames=200,
                                           get_up=GetUpSettings(enabled=False))
    events = balance_of(simulation).rejoin.events
    assert len(events) == 1 and balance_of(simulation).fallen
    offset = np.array(events[0]["offset_m"])
    assert np.linalg.norm(offset) > 0.2, "it fell away from the spot"
    pelvis = simulation.data.xipos[simulation.ragdoll.body_ids[0]]
    assert root[-1] > 0.9 * target.root_pos[2], "up again"
    moved = pelvis[:2] - target.com_pos[0][:2]
    assert np.linalg.norm(moved - offset) < 0.1, "it stands where it rejoined"
