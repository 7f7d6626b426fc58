"""The physics core's shared world (no Blender): several ragdolls in one MjData."""

from dataclasses import replace

import numpy as np
import pytest

from active_ragdoll.physics import (CharacterSpec, RagdollConfig, RagdollError, build_world,
                                    plan_bodies, simulate_world, target_from_world)
from humanoid_data import make_skeleton
from physics_helpers import FPS, arm_swing_targets, standing_simulation


def _shifted(skeleton, offset_m, name):
    rest = skeleton.rest_world.copy()
    rest[:, :3, 3] += offset_m
    return replace(skeleton, rest_world=rest, name=name)


def _world(offsets_m, config=None):
    """Simulations of one world: a test humanoid at each offset, and each one's rest target."""
    config = config or RagdollConfig()
    skeletons = [_shifted(make_skeleton(), offset, f"H{i}") for i, offset in enumerate(offsets_m)]
    characters = [CharacterSpec(plan_bodies(s, config.total_mass_kg), config, prefix=f"H{i}/")
                  for i, s in enumerate(skeletons)]
    world = build_world(characters, FPS)
    simulations = simulate_world(world, [config] * len(characters))
    targets = [target_from_world(r, s.rest_world) for r, s in zip(world.characters, skeletons)]
    return simulations, targets


def test_every_stepping_path_gives_the_same_trajectory_bitwise():
    targets = arm_swing_targets(30)
    runs = []
    for path in ("python loop", "one frame per rollout", "many frames per rollout"):
        simulation, _ = standing_simulation()
        simulation.reset(1, targets[0])
        rows = simulation.control_rows(targets[0].stack(targets[:-1]),
                                       targets[0].stack(targets[1:]))
        world, states = simulation.world, []

        def record(_index=None):
            states.append(np.concatenate([simulation.data.qpos, simulation.data.qvel,
                                          simulation.data.actuator_force]))
        if path == "many frames per rollout":
            world.step_many(rows[:7], record)
            world.step_many(rows[7:], record)
        else:
            for frame_rows in rows:
                world.step_controls(frame_rows, (lambda: None) if path == "python loop" else None)
                record()
        runs.append(np.array(states))
        assert simulation.frame == 1 + len(targets) - 1
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def test_a_far_character_leaves_the_first_exactly_as_alone():
    alone, alone_targets = _world([(0.0, 0.0, 0.0)])
    pair, pair_targets = _world([(0.0, 0.0, 0.0), (30.0, 0.0, 0.0)])
    for simulations, targets in ((alone, alone_targets), (pair, pair_targets)):
        world = simulations[0].world
        world.reset(1, targets)
        simulations[0].apply_impulse(3, [20.0, 0.0, 0.0])
        for _ in range(24):
            world.step_frame(targets, targets)
    assert np.array_equal(alone[0].body_world(), pair[0].body_world())
    assert not np.array_equal(pair[0].body_world(), pair[1].body_world() - [[0, 0, 0, 30.0]] * 4)


def test_a_character_pushed_into_another_moves_it():
    moved = []
    for impulse in (0.0, 400.0):
        simulations, targets = _world([(0.0, 0.0, 0.0), (0.0, 0.45, 0.0)])
        world = simulations[0].world
        world.reset(1, targets)
        start = simulations[1].body_world()[0, :3, 3].copy()
        simulations[0].apply_impulse(0, [0.0, impulse, 0.0])
        largest = 0.0
        for _ in range(24):
            world.step_frame(targets, targets)
            largest = max(largest, np.linalg.norm(simulations[1].body_world()[0, :3, 3] - start))
        moved.append(largest)
    assert moved[0] < 0.02, "standing side by side, neither pushes the other"
    assert moved[1] > 0.05, "the first, pushed into the second, moves it"


def test_overlapping_characters_and_instability_are_errors():
    simulations, targets = _world([(0.0, 0.0, 0.0), (0.02, 0.0, 0.0)])
    with pytest.raises(RagdollError, match="start inside each other"):
        simulations[0].world.reset(1, targets)
    config = RagdollConfig(kp=1e5, kd=0.0, max_torque_nm=1e6, physics_hz=60.0)
    simulation, _ = standing_simulation(config)
    swing = arm_swing_targets(48, amplitude_deg=170.0)
    simulation.reset(1, swing[0])
    rows = simulation.control_rows(swing[0].stack(swing[:-1]), swing[0].stack(swing[1:]))
    with pytest.raises(RagdollError, match="unstable"):
        simulation.world.step_many(rows)
