"""Anatomical ranges per axis (issue 17): flexion, abduction and twist about the limb's own
axes in the neutral pose, as MuJoCo compiled them, holding against a torque, and the same
whatever the bones' rest axes. The cones alone let a knee bend 140 degrees backward or
sideways; these tests push joints the ways a body does not bend."""

from dataclasses import replace

import bpy
import mujoco
import numpy as np
import pytest

from active_ragdoll.addon.export import export_mjcf
from active_ragdoll.addon.session import build_sessions
from active_ragdoll.physics import RagdollConfig, build_model, plan_bodies
from active_ragdoll.physics.anthropometry import JOINT_RANGE_DEG
from active_ragdoll.physics.joint_ranges import AXIS_NAMES, joint_ranges
from active_ragdoll.physics.neutral_pose import chain_frames
from humanoid_data import make_skeleton
from physics_helpers import body_index, standing_simulation
from rest_pose_rigs import random_rotation, rotation

PASSIVE = RagdollConfig(kp=0.0, kd=0.0, max_torque_nm=0.0, pin_strength=0.0)


def _compiled_bounds(ragdoll, bone):
    """{(axis name, 'min' or 'max'): (bound in degrees, gear axis (3,))} of ``bone``'s range
    springs, read back from the compiled model: bound = biasprm[0] / -biasprm[1]."""
    model = ragdoll.model
    found = {}
    for actuator in ragdoll.range_actuators:
        name = model.actuator(actuator).name
        prefix = ragdoll.named(f"{bone}_range_")
        if not name.startswith(prefix):
            continue
        axis, side = name[len(prefix):].split("_")
        bias = model.actuator_biasprm[actuator]
        assert bias[1] < 0.0 and bias[2] < 0.0, f"{name}: a spring and a damper"
        # model.actuator_gear has a row per transmission dof in MuJoCo 4 (an orientation
        # servo has three): read an actuator's gear through its accessor.
        found[axis, side] = (np.rad2deg(bias[0] / -bias[1]), model.actuator(actuator).gear[:3])
    return found


def _world_axis(ragdoll, bone, gear):
    """(3,) a joint-frame axis of ``bone`` in the world, in the neutral pose."""
    body = ragdoll.layout.names.index(bone)
    return ragdoll.layout.skeleton.rest_world[ragdoll.layout.bones[body], :3, :3] @ gear


def test_knee_gets_its_ranges_in_radians_about_the_legs_own_axes(walk_scene):
    ragdoll = build_sessions([bpy.data.objects["Humanoid"]], walk_scene)[0].ragdoll
    knee = _compiled_bounds(ragdoll, "shin.L")
    assert set(knee) == {("flexion", "min"), ("abduction", "min"), ("abduction", "max"),
                         ("twist", "min"), ("twist", "max")}, (
        "140 degrees of flexion is the cone's; every other bound is a spring")
    flexion, extension, abduction, adduction, twist = JOINT_RANGE_DEG["shin"]
    assert knee["flexion", "min"][0] == pytest.approx(-extension)
    assert knee["abduction", "max"][0] == pytest.approx(abduction)
    assert knee["abduction", "min"][0] == pytest.approx(-adduction)
    assert knee["twist", "max"][0] == pytest.approx(twist)
    assert knee["twist", "min"][0] == pytest.approx(-twist)
    flexion_axis = _world_axis(ragdoll, "shin.L", knee["flexion", "min"][1])
    assert abs(flexion_axis[0]) > 0.99, "the knee bends about the character's left-right axis"
    shin = ragdoll.layout.skeleton.rest_world[ragdoll.layout.bones[
        ragdoll.layout.names.index("shin.L")], :3, 1]
    assert np.cross(flexion_axis, shin)[1] > 0.9, (
        "flexing turns the shin backward: the sample faces -Y")
    twist_axis = _world_axis(ragdoll, "shin.L", knee["twist", "max"][1])
    np.testing.assert_allclose(twist_axis, shin, atol=1e-9)
    outward = np.cross(_world_axis(ragdoll, "shin.L", knee["abduction", "max"][1]), shin)
    assert outward[0] > 0.99, "abduction turns the left shin out to the left (+X)"
    right = _compiled_bounds(ragdoll, "shin.R")
    outward = np.cross(_world_axis(ragdoll, "shin.R", right["abduction", "max"][1]),
                       ragdoll.layout.skeleton.rest_world[ragdoll.layout.bones[
                           ragdoll.layout.names.index("shin.R")], :3, 1])
    assert outward[0] < -0.99, "and the right shin to the right"


def test_exported_mjcf_carries_the_range_springs(walk_scene, tmp_path):
    source = bpy.data.objects["Humanoid"]
    ragdoll = build_sessions([source], walk_scene)[0].ragdoll
    loaded = mujoco.MjModel.from_xml_path(export_mjcf([source], walk_scene,
                                                      str(tmp_path / "walk.xml")))
    assert len(ragdoll.range_actuators) > 40
    for actuator in ragdoll.range_actuators:
        name = ragdoll.model.actuator(actuator).name
        np.testing.assert_allclose(loaded.actuator(name).biasprm[:3],
                                   ragdoll.model.actuator_biasprm[actuator, :3], rtol=1e-5,
                                   err_msg=name)
        np.testing.assert_allclose(loaded.actuator(name).gear[:3],
                                   ragdoll.model.actuator(actuator).gear[:3], atol=1e-6)


def _push(bone, axis, torque_nm, seconds=1.5):
    """(nb, 3) largest signed angles (degrees) about each axis of ``bone``'s joint (0 flexion,
    1 abduction, 2 twist), the most negative and the most positive, that a passive floating
    ragdoll's joint reaches under a constant torque about ``axis``, and its JointRanges."""
    simulation, _ = standing_simulation(PASSIVE)
    model, data = simulation.model, simulation.data
    model.opt.gravity[:] = 0.0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    body = body_index(simulation, bone)
    axes = simulation.ragdoll.joint_ranges.axes[body]
    qpos = simulation.ragdoll.joint_qpos_adr[body - 1]
    dof = simulation.ragdoll.joint_dof_adr[body - 1]
    data.qfrc_applied[dof:dof + 3] = torque_nm * axes[axis]
    lowest, highest = np.zeros(3), np.zeros(3)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        rotation_vector = np.zeros(3)
        mujoco.mju_quat2Vel(rotation_vector, data.qpos[qpos:qpos + 4], 1.0)
        angles = axes @ rotation_vector
        lowest, highest = np.minimum(lowest, angles), np.maximum(highest, angles)
    ranges = simulation.ragdoll.joint_ranges
    return (np.rad2deg(lowest), np.rad2deg(highest),
            np.rad2deg(ranges.lower_rad[body]), np.rad2deg(ranges.upper_rad[body]))


@pytest.mark.parametrize("bone, axis, sign, limit_deg", [
    ("shin.L", 0, -1, 10.0),   # hyperextension
    ("shin.R", 1, 1, 10.0),    # a knee bent sideways
    ("shin.L", 2, 1, 30.0),    # a knee twisted
    ("thigh.L", 0, -1, 30.0),  # hip extension
    ("forearm.R", 0, -1, 10.0),
    ("foot.L", 1, -1, 30.0),
])
def test_a_joint_pushed_the_way_it_does_not_bend_stops_at_its_range(bone, axis, sign, limit_deg):
    """A torque of 60 N*m (a strong push: a knee's twisting strength is about half that) for
    1.5 s stops within 5 degrees past the bound, and no axis of the joint leaves its range
    by more; the cone alone (90-140 degrees) would have let it through."""
    lowest, highest, lower, upper = _push(bone, axis, sign * 60.0)
    reached = highest[axis] if sign > 0 else -lowest[axis]
    assert limit_deg - 2.0 <= reached <= limit_deg + 5.0, (
        f"{bone} {AXIS_NAMES[axis]} reached {reached:.1f} degrees (range {limit_deg:g})")
    assert np.all(np.nan_to_num(lowest - lower, nan=1.0) >= -5.0), (lowest, lower)
    assert np.all(np.nan_to_num(upper - highest, nan=1.0) >= -5.0), (highest, upper)


@pytest.mark.parametrize("bone, axis", [("shin.L", 0), ("thigh.R", 0), ("forearm.L", 0)])
def test_a_joint_pushed_the_way_it_bends_goes_far(bone, axis):
    _, highest, _, _ = _push(bone, axis, 30.0, seconds=0.6)
    assert highest[axis] > 80.0, f"{bone} flexed only {highest[axis]:.1f} degrees"


def _world_ranges(skeleton):
    """(world axes (nb, 3, 3), lower (nb, 3), upper (nb, 3), body names) of a skeleton's
    joint ranges, built in its chain frames as the add-on builds them."""
    framed, _ = chain_frames(skeleton)
    layout = plan_bodies(framed, 70.0)
    ranges = joint_ranges(layout)
    rest = layout.skeleton.rest_world[layout.bones, :3, :3]
    return (np.einsum("bij,bkj->bki", rest, ranges.axes), ranges.lower_rad, ranges.upper_rad,
            layout.names)


def test_ranges_do_not_depend_on_the_bones_rest_axes_or_the_poses_orientation():
    """A property test: bones with children turned at random about their heads and leaves
    rolled about their own axes, the whole skeleton lying on its back or turned: the same
    bounds about the same world axes (turned with the skeleton)."""
    skeleton = make_skeleton()
    axes, lower, upper, names = _world_ranges(skeleton)
    assert np.isfinite(lower).sum() > 30
    has_children = np.isin(np.arange(len(skeleton.names)), skeleton.parents)
    rng = np.random.default_rng(171)
    for case in range(40):
        turns = np.array([random_rotation(rng) for _ in skeleton.names])
        rolls = np.array([rotation("Y", rng.uniform(-180.0, 180.0))[:3, :3]
                          for _ in skeleton.names])
        turns[~has_children] = rolls[~has_children]
        whole = random_rotation(rng) if case % 2 else rotation("X", -90.0)[:3, :3]
        rest = skeleton.rest_world.copy()
        rest[:, :3, :3] = rest[:, :3, :3] @ turns
        rest[:, :3, :] = np.einsum("ij,bjk->bik", whole, rest[:, :3, :])
        got_axes, got_lower, got_upper, got_names = _world_ranges(replace(skeleton,
                                                                          rest_world=rest))
        assert got_names == names
        np.testing.assert_allclose(got_lower, lower, atol=1e-12)
        np.testing.assert_allclose(got_upper, upper, atol=1e-12)
        finite = np.isfinite(lower) | np.isfinite(upper)
        np.testing.assert_allclose(got_axes[finite], np.einsum("ij,bj->bi", whole,
                                                               axes[finite]), atol=1e-6)


def test_a_skeleton_that_is_not_a_humanoid_keeps_its_cones_only():
    bones = {f"tail.{i:03d}": (f"tail.{i - 1:03d}" if i else None, (0, 0.1 * i, 1),
                               (0, 0.1 * i + 0.1, 1)) for i in range(10)}
    layout = plan_bodies(make_skeleton(bones, "Tail"), 5.0)
    assert not layout.humanoid
    ragdoll = build_model(layout, RagdollConfig(), 24)
    assert len(ragdoll.range_actuators) == 0
    assert not joint_ranges(layout).bounds()


@pytest.mark.parametrize("bone, axis, sign", [("shin.L", 0, -1), ("thigh.R", 0, -1),
                                             ("forearm.L", 1, 1)])
def test_an_animation_keyed_far_outside_a_range_is_held_at_the_range(bone, axis, sign):
    """The standing ragdoll, reset into a pose 40 degrees past a joint's range and tracking
    that pose for 2 s, with the default gains, gravity and the floor: the range spring (at
    most twice the joint's strength, the servo's at most once) brings the joint back toward
    its bound (as fast as the legs' heavy damping lets it) and holds it there, the
    simulation stays stable (step_frame raises otherwise) and nothing spins up."""
    simulation, target = standing_simulation()
    index = body_index(simulation, bone)
    ranges = simulation.ragdoll.joint_ranges
    bound = (ranges.upper_rad if sign > 0 else ranges.lower_rad)[index, axis]
    angle = bound + sign * np.deg2rad(40.0)
    target.joint_quat[index - 1] = np.concatenate(
        [[np.cos(angle / 2)], np.sin(angle / 2) * ranges.axes[index, axis]])
    simulation.reset(1, target)
    qpos = simulation.ragdoll.joint_qpos_adr[index - 1]
    fastest, angles = 0.0, []
    for _ in range(48):
        simulation.step_frame(target, target)
        fastest = max(fastest, float(np.abs(simulation.data.qvel).max()))
        rotation_vector = np.zeros(3)
        mujoco.mju_quat2Vel(rotation_vector, simulation.data.qpos[qpos:qpos + 4], 1.0)
        angles.append(np.rad2deg(sign * (ranges.axes[index, axis] @ rotation_vector - bound)))
    assert fastest < 30.0, f"a joint spun at {fastest:.0f} rad/s"
    assert np.all(np.diff(angles[:24]) < 0.5), f"{bone} did not head back: {angles[:24]}"
    assert max(angles[-12:]) < 12.0, f"{bone} stayed {max(angles[-12:]):.1f} degrees past"


def test_a_bent_neutral_pose_moves_the_ranges_by_its_bend():
    """A neutral pose with the left knee bent 50 degrees (an artist's mid-stride frame):
    the knee's ranges are about the stood-up leg, so it still straightens to 10 degrees of
    hyperextension and bends to 140 in all. Centred on the bent knee, it could not have
    straightened past 40 degrees: the walk baked from frame 53 as its neutral ran 8-18 cm
    from the same walk with the rest pose as neutral (1.4-6.3 cm now, as with cones only)."""
    from test_rest_pose import _turned_below

    skeleton = make_skeleton()
    knee = skeleton.names.index("shin.L")
    bent = _turned_below(skeleton, knee, rotation("X", 50.0)[:3, :3])
    _, standing_lower, standing_upper, names = _world_ranges(skeleton)
    _, lower, upper, bent_names = _world_ranges(bent)
    assert bent_names == names
    shin = names.index("shin.L")
    assert np.rad2deg(lower[shin, 0]) == pytest.approx(-60.0, abs=0.5)
    assert np.rad2deg(upper[shin, 0]) == pytest.approx(90.0, abs=0.5)
    others = [body for body in range(len(names)) if names[body] != "shin.L"]
    np.testing.assert_allclose(lower[others], standing_lower[others], atol=1e-6)
    np.testing.assert_allclose(upper[others], standing_upper[others], atol=1e-6)
