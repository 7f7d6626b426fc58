"""Foot placement on a step, physics only: the test humanoid's targets placed on a box.

These check the placed targets themselves (no simulation), so each figure is what the
ragdoll is asked to follow: the body eased up a riser, a standing foot left on its own
ground, a swinging foot lifted over the edge without the knee snapping.
"""

import numpy as np

from active_ragdoll.physics import build_model, plan_bodies
from active_ragdoll.physics.config import RagdollConfig
from active_ragdoll.physics.environment import ColliderSpec
from active_ragdoll.physics.feet.foot_placement import (FOOT_SHIFT_SPEED_MS, KNEE_SPEED_DEG_S,
                                                   FootPlacementSettings, FootPlacer)
from active_ragdoll.physics.transforms import rigid
from humanoid_data import make_skeleton

FPS = 24
RISER_M = 0.16
# The step's near edge, along the walking direction (-Y); the humanoid starts at y = 0.
EDGE_Y_M = -0.6


def placer_before_a_step():
    """(FootPlacer, skeleton) of the test humanoid and a box step RISER_M high whose near edge
    is at y = EDGE_Y_M."""
    skeleton = make_skeleton()
    config = RagdollConfig()
    step = ColliderSpec("Step", "box", rigid(np.eye(3), [0.0, EDGE_Y_M - 1.0, RISER_M / 2]),
                        half_extents_m=np.array([1.0, 1.0, RISER_M / 2]))
    floor = ColliderSpec("Floor", "plane", np.eye(4),
                         half_extents_m=np.array([20.0, 20.0, 0.0]))
    ragdoll = build_model(plan_bodies(skeleton, config.total_mass_kg), config, FPS,
                          colliders=[floor, step])
    return FootPlacer(ragdoll, FootPlacementSettings()), skeleton


def glide(skeleton, distance_m, frames, lift_left_m=0.0):
    """(frames, n, 4, 4) the rest pose moved ``distance_m`` along -Y over ``frames`` frames,
    the left leg raised ``lift_left_m`` (the whole leg shifted up, so its bones keep their
    lengths: a swinging foot)."""
    world = np.repeat(skeleton.rest_world[None], frames, axis=0).copy()
    world[:, :, 1, 3] -= np.linspace(0.0, distance_m, frames)[:, None]
    for index, name in enumerate(skeleton.names):
        if name.endswith(".L") and name.split(".")[0] in ("thigh", "shin", "foot", "toe"):
            world[:, index, 2, 3] += lift_left_m
    return world


def body_heights(world):
    return world[:, 0, 2, 3]


def test_the_body_is_eased_up_a_riser_not_lifted_in_one_frame():
    """Walking onto the step, the body's target rises by the riser over several frames (it
    used to rise the whole riser in the frame the lower foot's surface changed)."""
    placer, skeleton = placer_before_a_step()
    before = glide(skeleton, 1.2, 30)
    placed, _ = placer.place(before)
    rise = body_heights(placed) - body_heights(before)
    assert rise[-1] > 0.9 * RISER_M, "the body stands on the step at the end"
    assert np.abs(np.diff(rise)).max() < 0.3 * RISER_M


def test_a_standing_foot_is_not_lifted_over_a_step_it_only_looks_ahead_to():
    """Both feet flat on the floor, their toes 10 cm short of the step's edge: neither is
    raised. (A foot looked 25 cm beyond its toe whatever it did, and was lifted 20 cm
    above the floor it stood on.)"""
    placer, skeleton = placer_before_a_step()
    toe_tip_y = -0.20
    world = glide(skeleton, 0.0, 2)
    world[:, :, 1, 3] += EDGE_Y_M + 0.1 - toe_tip_y
    placed, surfaces = placer.place(world)
    assert np.allclose(surfaces, 0.0)
    assert np.allclose(placed, world)


def test_a_swinging_foot_rises_over_the_edge_with_the_knee_turning_smoothly():
    """The left foot swings 10 cm up while the body glides onto the step: it is lifted over
    the edge and onto the step's height, a little each frame (it used to be lifted by the
    riser and its clearance in one frame), and its knee never turns faster than the
    limit."""
    placer, skeleton = placer_before_a_step()
    world = glide(skeleton, 1.0, 25, lift_left_m=0.1)
    placed, surfaces = placer.place(world)
    assert surfaces[-1, 0] > RISER_M - 1e-6, "the swinging foot is over the step"
    assert surfaces[:, 0].max() > RISER_M + 0.03, "lifted clear of the edge on its way"
    assert np.diff(surfaces[:, 0]).max() <= FOOT_SHIFT_SPEED_MS / FPS + 1e-9
    left = next(leg for leg in placer.legs if skeleton.names[leg["foot"]].endswith(".L"))
    hip, knee, ankle = (placed[:, leg_bone, :3, 3] for leg_bone in
                        (left["thigh"], left["shin"], left["foot"]))
    thigh, shin = knee - hip, ankle - knee
    cosine = np.sum(thigh * shin, axis=-1) / (np.linalg.norm(thigh, axis=-1)
                                              * np.linalg.norm(shin, axis=-1))
    flexion = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    assert np.abs(np.diff(flexion)).max() <= KNEE_SPEED_DEG_S / FPS + 1e-6


def test_a_standing_foot_rests_along_a_slope_not_flat_on_its_highest_point():
    """On ground rising 10 degrees ahead, a standing foot is pitched along it with its ankle
    on the ground's line (it used to stand flat at the height under its toe tip, 3.5 cm up,
    its heel hanging); over a step's edge it stands flat on the higher tread."""
    skeleton = make_skeleton()
    config = RagdollConfig()
    slope = np.radians(10.0)
    turn = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(slope), np.sin(slope)],
                     [0.0, -np.sin(slope), np.cos(slope)]])
    half = np.array([1.0, 2.0, 0.5])
    ramp = ColliderSpec("Ramp", "box", rigid(turn, -turn @ np.array([0.0, 0.0, half[2]])),
                        half_extents_m=half)
    ragdoll = build_model(plan_bodies(skeleton, config.total_mass_kg), config, FPS,
                          colliders=[ramp])
    placer = FootPlacer(ragdoll, FootPlacementSettings())
    world = glide(skeleton, 0.0, 2)
    placed, surfaces = placer.place(world)
    assert np.abs(surfaces).max() < 0.005, "the ankle stays on the ground's line"
    foot = next(leg["foot"] for leg in placer.legs)
    pitch = np.degrees(np.arcsin(placed[0, foot, 2, 1]) - np.arcsin(world[0, foot, 2, 1]))
    assert abs(pitch - 10.0) < 1.0, f"the foot is pitched {pitch:.1f} degrees, not 10"

    placer, skeleton = placer_before_a_step()
    world = glide(skeleton, 0.0, 2)
    world[:, :, 1, 3] += EDGE_Y_M + 0.05
    placed, surfaces = placer.place(world)
    assert np.allclose(surfaces[-1], RISER_M), "straddling the edge, it stands on the tread"


def test_live_preview_places_each_frame_as_the_bake_places_the_range():
    """Live preview places one frame at a time, handing each frame's PlacedFeet to the next;
    a bake places the whole range. Both give the same targets, frame by frame."""
    placer, skeleton = placer_before_a_step()
    world = glide(skeleton, 1.0, 25, lift_left_m=0.1)
    baked, _ = placer.place(world)
    state = None
    for frame in range(len(world)):
        live = world[frame].copy()
        state = placer.place_one(live, state)
        if frame == 0:
            continue
        assert np.allclose(live, baked[frame], atol=1e-9), f"frame {frame}"
