"""Get up after a fall: the limbs push the body up through a get-up motion chosen by how it
lies, the root pin held to its assist, and the animation goes on from where it stands."""

import numpy as np
import pytest

from active_ragdoll.physics import Simulation, build_model
from active_ragdoll.physics.balance.feature import BalanceFeature
from active_ragdoll.physics.balance.get_up import GetUpSettings
from active_ragdoll.physics.balance.weak_balance import BalanceSettings
from active_ragdoll.physics.environment import ColliderSpec
from active_ragdoll.physics.transforms import rigid
from physics_helpers import balance_of, body_index, standing_simulation

FRAMES = 200  # 8.3 s at 24 fps: fall, lie still, get up, stand
PUSH_NS = 40.0


def knocked_down(sign, simulation=None, target=None, frames=FRAMES, on_frame=None, **get_up):
    """The test humanoid standing, pushed at the chest along (+1) or against (-1) the way it
    faces and knocked limp at frame 6; returns (simulation, per-frame body positions (F, nb, 3),
    standing target)."""
    if simulation is None:
        simulation, target = standing_simulation()
    simulation.attach([BalanceFeature(BalanceSettings(get_up=GetUpSettings(**get_up)))])
    facing = simulation.facing_xy()
    for _ in range(5):
        simulation.step_frame(target, target)
    simulation.apply_impulse(body_index(simulation, "chest"),
                             sign * PUSH_NS * np.append(facing / np.linalg.norm(facing), 0.0))
    balance_of(simulation).knock_down(simulation.frame)
    positions = []
    for _ in range(frames):
        if on_frame is not None:
            on_frame(simulation)
        simulation.step_frame(target, target)
        positions.append(simulation.data.xpos[simulation.ragdoll.body_ids].copy())
    return simulation, np.array(positions), target


@pytest.mark.parametrize("sign, lying", [(1.0, "front"), (-1.0, "back")])
def test_a_fallen_character_gets_up_through_its_limbs_and_stands(sign, lying):
    simulation, positions, target = knocked_down(sign)
    dt = simulation.ragdoll.frame_dt_s
    first = int(simulation.frame) - FRAMES + 1
    (event,) = balance_of(simulation).get_up.report()
    assert event["lying"] == lying and event["motion"] == lying
    assert positions[:, 0, 2].min() < 0.2, "it really fell"
    assert event["standing_frame"] is not None, "it stood up"
    assert (event["standing_frame"] - event["rest_frame"]) * dt <= 4.0, "within 4 s of resting"
    assert positions[-24:, 0, 2].min() >= 0.9 * target.root_pos[2], "and stays standing"
    rising = slice(event["start_frame"] - first, event["standing_frame"] - first + 1)
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=-1)[rising] / dt
    rise = np.diff(positions[:, 0, 2])[rising] / dt
    assert rise.max() <= 1.5, "the pelvis never rises faster than 1.5 m/s"
    assert speed.max() <= 8.0, "no body part faster than 8 m/s"
    help_ = event["help_fraction_of_weight"]
    assist = simulation.base_config.assist
    # Each axis of the pin's force is clamped at 2 weights times its share (support included).
    assert help_["max"] <= np.sqrt(3.0) * 2.0 * assist + 1e-6, "the pin stays within its share"
    assert help_["mean"] < 0.3, "the limbs carry most of the body"
    adr = simulation.ragdoll.joint_qpos_adr[:, None] + np.arange(4)
    error = 2 * np.arccos(np.clip(np.abs(np.sum(simulation.data.qpos[adr] * target.joint_quat,
                                                -1)), 0, 1))
    assert error.mean() < 0.1, "back on its animation"


def test_the_back_and_front_get_ups_are_different_motions():
    back, back_positions, _ = knocked_down(-1.0)
    front, front_positions, _ = knocked_down(1.0)
    (back_event,), (front_event,) = balance_of(back).get_up.report(), balance_of(front).get_up.report()
    assert back_event["motion"] == "back" and front_event["motion"] == "front"
    # From the back the body sits up first: the chest rises above the pelvis while the
    # pelvis is still on the ground; from the front it pushes up onto hands and knees first.
    first = int(back.frame) - FRAMES + 1
    chest = body_index(back, "chest")
    start = back_event["start_frame"] - first
    sat = back_positions[start:start + 12]
    assert (sat[:, chest, 2] - sat[:, 0, 2]).max() > 0.25
    start = front_event["start_frame"] - first
    pushed = front_positions[start:start + 12]
    assert pushed[:, 0, 2].max() > 0.35, "pelvis lifted onto the knees"


def test_the_animation_goes_on_from_where_it_stands():
    """After the get-up the targets are the animation moved by a constant offset: the pelvis
    stands still where it got up, not on the spot it was hit on."""
    simulation, positions, target = knocked_down(1.0, frames=260)
    (event,) = balance_of(simulation).get_up.report()
    assert np.linalg.norm(event["offset_m"]) > 0.1, "it got up away from its animation"
    tail = positions[-48:, 0, :2]
    assert np.linalg.norm(tail - tail[-1], axis=-1).max() < 0.05, "stands where it rejoined"
    offset = np.array(event["offset_m"])
    assert np.linalg.norm(positions[-1, 0, :2] - target.root_pos[:2] - offset) < 0.3


def test_stay_down_stays_down_and_get_up_off_recovers_the_old_way():
    simulation, target = standing_simulation()
    simulation.attach([BalanceFeature(BalanceSettings(stay_down=True))])
    balance_of(simulation).knock_down(simulation.frame)
    for _ in range(FRAMES):
        simulation.step_frame(target, target)
    assert simulation.data.qpos[2] < 0.5 and not balance_of(simulation).get_up.report()
    simulation, positions, _ = knocked_down(1.0, enabled=False)
    assert balance_of(simulation).get_up is None
    assert positions[:, 0, 2].min() < 0.2 and positions[-1, 0, 2] > 0.9, "lifted by the pin"


def test_a_get_up_under_a_box_stays_down_with_a_warning():
    """A slab lowered over the body (its underside 0.4 m up) once it has lain for a while: the get-up cannot lift it; the
    character stays down, limp, with a warning, and nothing explodes."""
    simulation, target = standing_simulation()
    slab = ColliderSpec("Slab", "box", rigid(np.eye(3), [0.0, 0.0, -10.0]),
                        half_extents_m=np.array([1.5, 1.5, 0.05]), animated_poses=np.empty(0))
    floor = ColliderSpec("Floor", "plane", np.eye(4), half_extents_m=np.array([20.0, 20.0, 0.0]))
    ragdoll = build_model(simulation.ragdoll.layout, simulation.config, 24,
                          colliders=[floor, slab])
    simulation = Simulation(ragdoll, simulation.config)
    simulation.reset(1, target)

    def lower_the_slab(simulation):
        balance = balance_of(simulation)
        if balance.fallen and balance.time_s > 1.2:
            pelvis = simulation.data.xpos[simulation.ragdoll.body_ids[0]]
            simulation.set_mocap_pose("Slab", rigid(np.eye(3), [pelvis[0], pelvis[1], 0.45]))

    simulation, positions, _ = knocked_down(1.0, simulation, target, frames=260,
                                            on_frame=lower_the_slab)
    get_up = balance_of(simulation).get_up
    assert get_up.warnings and "stays down" in get_up.warnings[0]
    assert get_up.report()[0]["standing_frame"] is None
    assert np.isfinite(positions).all() and positions[-48:, :, 2].min() > -0.05
    assert positions[-48:, :, 2].max() < 0.5, "down under the slab"
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=-1) / simulation.ragdoll.frame_dt_s
    assert speed.max() < 8.0, "no explosion"


def clip_of_the_built_in_front_get_up(simulation, turn_rad=0.5, shift=(5.0, 3.0, 1.0)):
    """A GetUpClip made of the built-in get-up from the front, sampled frame by frame and
    placed somewhere else, turned: what an artist's keyed get-up action gives."""
    from active_ragdoll.physics.balance.get_up import GetUpClip
    from active_ragdoll.physics.balance.get_up_motions import GET_UP_MOTIONS, GetUpPoser
    from active_ragdoll.physics.transforms import quat_from_matrix, matrix_from_quat, quat_nlerp

    layout = simulation.ragdoll.layout
    poser = GetUpPoser(layout, layout.radii_m)
    cosine, sine = np.cos(turn_rad), np.sin(turn_rad)
    frame = np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])
    keys = GET_UP_MOTIONS["front"]
    poses = [poser.pose(key, frame, shift[2], shift[:2]) for _, key, _ in keys]
    times = [time for time, _, _ in keys]
    frames = []
    for time in np.arange(0.0, times[-1] + 1e-9, simulation.ragdoll.frame_dt_s):
        index = min(int(np.searchsorted(times, time, side="right")) - 1, len(times) - 2)
        fraction = np.clip((time - times[index]) / (times[index + 1] - times[index]), 0, 1)
        a, b = poses[index], poses[index + 1]
        quat = quat_nlerp(quat_from_matrix(a[:, :3, :3]), quat_from_matrix(b[:, :3, :3]),
                          fraction)
        pose = rigid(matrix_from_quat(quat), a[:, :3, 3] + fraction * (b[:, :3, 3] - a[:, :3, 3]))
        bones = np.tile(np.eye(4), (len(layout.skeleton.names), 1, 1))
        bones[layout.bones] = pose
        frames.append(bones)
    return GetUpClip("ArtistGetUpFront", np.array(frames))


def test_an_artists_get_up_clip_is_used_from_where_the_body_lies():
    simulation, target = standing_simulation()
    clip = clip_of_the_built_in_front_get_up(simulation)
    simulation, positions, target = knocked_down(1.0, simulation, target, front_clip=clip)
    (event,) = balance_of(simulation).get_up.report()
    assert event["source"] == "ArtistGetUpFront" and event["lying"] == "front"
    assert event["standing_frame"] is not None
    assert positions[-24:, 0, 2].min() >= 0.9 * target.root_pos[2]
    lying = positions[event["start_frame"] - int(simulation.frame) + FRAMES - 2, 0]
    # The clip was keyed 6 m away (shift (5, 3)); it is played where the body lies, and the
    # body stands up over its knees and feet, within a body length of where its pelvis lay.
    standing = positions[event["standing_frame"] - int(simulation.frame) + FRAMES - 1, 0]
    assert np.linalg.norm(standing[:2] - lying[:2]) < 1.5, "got up where it lay"
