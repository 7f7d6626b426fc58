"""The ground's share of the weight counts every body that touches the ground, not only soles.

A body lying on the floor, a crawl on hands and knees, a get-up from the ground: the ground
carries them through the back, hips, hands and knees. Counting only the soles reported a
body lying still as carried by nothing.
"""

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig, Simulation, build_model, plan_bodies
from active_ragdoll.physics import TargetPose, target_from_world
from active_ragdoll.physics.config import GRAVITY_MS2
from active_ragdoll.physics.feet.planted_feet import PLANTED_SPEED_M_PER_FRAME
from active_ragdoll.physics.support import (ANIMATED_STILL_STEP_M, BOUNCE_TAKE_OVER,
                                            FLIGHT_FADE_S, LONGEST_FLIGHT_S,
                                            LOST_CONTACT_ASSIST)
from active_ragdoll.physics.tracking import TrackingLog
from humanoid_data import make_skeleton
from physics_helpers import FPS, standing_simulation

FRAMES = 72


def lying_pose(skeleton):
    """(n, 4, 4) world frames of the skeleton's rest pose turned onto its back, its lowest
    bone head 20 cm above the floor."""
    on_back = np.eye(4)
    on_back[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    lying = on_back @ skeleton.rest_world
    lying[:, 2, 3] += 0.2 - lying[:, 2, 3].min()
    return lying


def legs_up(skeleton, pose):
    """``pose`` (lying on the back) with both legs turned 90 degrees at the hips to point
    up, so that no sole touches the floor."""
    pose = pose.copy()
    up = np.eye(4)
    up[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    for side in "LR":
        leg = [i for i, name in enumerate(skeleton.names)
               if name.split(".")[0] in ("thigh", "shin", "foot", "toe") and name.endswith(side)]
        hip = pose[leg[0], :3, 3].copy()
        turn = up.copy()
        turn[:3, 3] = hip - up[:3, :3] @ hip
        pose[leg] = turn @ pose[leg]
    return pose


def lying_log():
    """TrackingLog of the limp test humanoid (no pin, no joint springs) dropped on its back
    from 10 cm above the floor and left to lie for FRAMES frames."""
    config = RagdollConfig(pin_strength=0.0, kp=0.0)
    skeleton = make_skeleton()
    ragdoll = build_model(plan_bodies(skeleton, config.total_mass_kg), config, FPS)
    simulation = Simulation(ragdoll, config)
    target = target_from_world(ragdoll, lying_pose(skeleton))
    simulation.reset(1, target)
    log = TrackingLog(simulation, np.arange(2, FRAMES + 2))
    for _ in range(FRAMES):
        simulation.step_frame(target, target)
        log.record()
    return simulation, log


def test_a_body_lying_on_the_floor_is_carried_by_the_ground():
    simulation, log = lying_log()
    weight = simulation.model.body_mass[simulation.ragdoll.body_ids].sum() * GRAVITY_MS2
    settled = log.ground_force_n[-24:] / weight
    assert settled.mean() == pytest.approx(1.0, abs=0.05)
    assert not log.sole_contact[-24:].all(axis=1).any(), "it lies, it does not stand"


def test_a_body_lying_on_the_floor_is_touching_so_the_pin_keeps_only_the_assist():
    """The pin takes over (LOST_CONTACT_ASSIST) only while nothing of the body touches the
    ground: a crawl or a get-up rests on its hands, knees or back, not on its soles."""
    config = RagdollConfig()
    skeleton = make_skeleton()
    ragdoll = build_model(plan_bodies(skeleton, config.total_mass_kg), config, FPS)
    simulation = Simulation(ragdoll, config)
    target = target_from_world(ragdoll, legs_up(skeleton, lying_pose(skeleton)))
    simulation.reset(1, target)
    for _ in range(FRAMES):
        simulation.step_frame(target, target)
    assert not simulation.support.stance.any(), "no sole touches"
    assert simulation.support.touching
    assert simulation._root_assist == pytest.approx(config.assist)


def floating_run(shift_per_frame_m):
    """(assist per frame, touching per frame, times s) of the test humanoid animated standing
    30 cm above the floor, moved by ``shift_per_frame_m`` (3,) each frame, for 2 s."""
    config = RagdollConfig()
    simulation, rest = standing_simulation(config)
    lift = np.array([0.0, 0.0, 0.3])

    def floating(frame):
        move = lift + frame * np.asarray(shift_per_frame_m)
        return TargetPose(rest.joint_quat.copy(), rest.root_pos + move, rest.root_quat.copy(),
                          rest.com_pos + move)

    simulation.reset(1, floating(0))
    held, touched = [], []
    for frame in range(2 * FPS):
        simulation.step_frame(floating(frame), floating(frame + 1))
        held.append(simulation._root_assist)
        touched.append(simulation.support.touching)
    return held, touched, np.arange(1, len(held) + 1) / FPS, config


def test_a_body_in_an_animated_flight_is_held_by_the_pin_for_a_flights_length():
    """An animation that floats 30 cm above the floor, moving on at 1 m/s (its feet move, as in
    a run's flight): the pin takes over while nothing touches, for as long as a flight lasts
    (LONGEST_FLIGHT_S), then lets go, and the body comes down onto the floor with the pin back
    at the assist. Measured: down at 0.46 s; held at LOST_CONTACT_ASSIST it sank 1 cm per
    frame and touched at 1.04 s."""
    held, touched, times, config = floating_run([1.0 / FPS, 0.0, 0.0])
    assert max(held) == pytest.approx(LOST_CONTACT_ASSIST), "the pin takes over at first"
    assert not any(touched[:int(LONGEST_FLIGHT_S * FPS)]), "in the air"
    assert any(touched), "it comes down"
    assert times[touched.index(True)] < LONGEST_FLIGHT_S + FLIGHT_FADE_S + 0.25
    assert all(touched[-FPS // 2:]), "and stays down"
    assert held[-1] == pytest.approx(config.assist)


def test_a_body_whose_animation_stands_still_in_the_air_is_held_less():
    """The same animation standing still: its feet do not move, so the body is off the ground
    in no flight of the animation's (a bounce, a foot that has not come down yet), and the pin
    takes over only BOUNCE_TAKE_OVER of its share: the body comes down sooner than in the
    flight above. Measured: down at 0.33 s (0.46 in the animated flight; free fall 0.25)."""
    assert ANIMATED_STILL_STEP_M == PLANTED_SPEED_M_PER_FRAME, "still as a planted foot"
    held, touched, times, config = floating_run([0.0, 0.0, 0.0])
    assert max(held) == pytest.approx(BOUNCE_TAKE_OVER * LOST_CONTACT_ASSIST)
    _, flying, flight_times, _ = floating_run([1.0 / FPS, 0.0, 0.0])
    assert times[touched.index(True)] < flight_times[flying.index(True)], "down sooner"
    assert all(touched[-FPS // 2:]), "and stays down"
    assert held[-1] == pytest.approx(config.assist)
