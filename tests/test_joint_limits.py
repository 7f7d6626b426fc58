"""Joint limits as MuJoCo compiled them: the anatomical cones, in radians, and they hold.

MjSpec reads angles in degrees unless told otherwise; every ball joint was once limited to
a 0.5-3 degree cone because radians were handed to it as degrees. These tests read back what
MuJoCo got and what the joints then do, not the arrays we hand over.
"""

import bpy
import mujoco
import numpy as np
import pytest

from active_ragdoll.addon.session import build_sessions
from active_ragdoll.addon.export import export_mjcf
from active_ragdoll.physics import RagdollConfig
from active_ragdoll.physics.anthropometry import JOINT_CONE_DEG
from active_ragdoll.physics import target_from_world
from humanoid_data import make_skeleton
from physics_helpers import body_index, standing_simulation

PASSIVE = RagdollConfig(kp=0.0, kd=0.0, max_torque_nm=0.0, pin_strength=0.0)


def _compiled_cones(ragdoll):
    """(nb-1,) upper end of each ball joint's range in the compiled model, radians."""
    model = ragdoll.model
    joints = [model.joint(ragdoll.named(f"{name}_joint")).id for name in ragdoll.layout.names[1:]]
    assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL for j in joints)
    assert all(model.jnt_limited[j] for j in joints)
    assert np.allclose(model.jnt_range[joints, 0], 0.0)
    return model.jnt_range[joints, 1]


def _anatomical_cones(layout):
    generic = JOINT_CONE_DEG["generic"]
    return np.deg2rad([JOINT_CONE_DEG.get(role, generic) for role in layout.roles[1:]])


def test_sample_humanoid_joints_get_their_anatomical_cones_in_radians(walk_scene):
    source = bpy.data.objects["Humanoid"]
    ragdoll = build_sessions([source], walk_scene)[0].ragdoll
    compiled = _compiled_cones(ragdoll)
    np.testing.assert_allclose(compiled, _anatomical_cones(ragdoll.layout), rtol=1e-9)
    roles = ragdoll.layout.roles[1:]
    knee = compiled[roles.index("shin")]
    assert np.isclose(np.rad2deg(knee), 140.0), "a knee bends 140 degrees, not 2.4"


def test_rigify_rig_joints_get_their_anatomical_cones_in_radians(rigify):
    bpy.ops.object.armature_human_metarig_add()
    metarig = bpy.context.active_object
    ragdoll = build_sessions([metarig], rigify)[0].ragdoll
    assert ragdoll.layout.humanoid
    compiled = _compiled_cones(ragdoll)
    np.testing.assert_allclose(compiled, _anatomical_cones(ragdoll.layout), rtol=1e-9)
    assert compiled.min() >= np.deg2rad(30.0) - 1e-9


def test_exported_mjcf_carries_the_same_ranges(walk_scene, tmp_path):
    source = bpy.data.objects["Humanoid"]
    ragdoll = build_sessions([source], walk_scene)[0].ragdoll
    path = export_mjcf([source], walk_scene, str(tmp_path / "walk.xml"))
    loaded = mujoco.MjModel.from_xml_path(path)
    for name in ragdoll.layout.names[1:]:
        joint = f"{name}_joint"
        np.testing.assert_allclose(loaded.joint(joint).range, ragdoll.model.joint(joint).range,
                                   rtol=1e-5, err_msg=joint)
    assert np.rad2deg(loaded.joint("shin.L_joint").range[1]) == pytest.approx(140.0)


def _floating_passive(joint_name):
    """A passive ragdoll in the rest pose, without gravity or contacts; the joint's
    (simulation, qpos address, dof address, cone in radians)."""
    simulation, _ = standing_simulation(PASSIVE)
    model = simulation.model
    model.opt.gravity[:] = 0.0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    body = body_index(simulation, joint_name)
    ragdoll = simulation.ragdoll
    return (simulation, ragdoll.joint_qpos_adr[body - 1], ragdoll.joint_dof_adr[body - 1],
            ragdoll.layout.cone_rad[body])


def _joint_angle(data, qpos_adr):
    w = abs(float(data.qpos[qpos_adr]))
    return 2.0 * np.arccos(min(w, 1.0))


def _flexion(simulation, bone, angle):
    """(4,) joint quaternion of ``bone`` flexed by ``angle`` (rad) about its flexion axis
    (physics.joint_ranges: the direction in which its cone, not a per-axis range, limits it
    for these bones; the spine's flexion range is 45 of its cone's 60 degrees)."""
    axis = simulation.ragdoll.joint_ranges.axes[body_index(simulation, bone), 0]
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


@pytest.mark.parametrize("bone", ["shin.L", "forearm.R", "upper_arm.L", "spine"])
def test_passive_joint_flexed_to_80_percent_of_its_range_stays_there(bone):
    simulation, qpos_adr, _, cone = _floating_passive(bone)
    model, data = simulation.model, simulation.data
    flexion = simulation.ragdoll.joint_ranges.upper_rad[body_index(simulation, bone), 0]
    angle = 0.8 * (cone if np.isnan(flexion) else min(cone, flexion))
    data.qpos[qpos_adr:qpos_adr + 4] = _flexion(simulation, bone, angle)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    for _ in range(600):
        mujoco.mj_step(model, data)
    held = _joint_angle(data, qpos_adr)
    assert held == pytest.approx(angle, abs=np.deg2rad(2.0)), (
        f"{bone} sprang from {np.rad2deg(angle):.1f} to {np.rad2deg(held):.1f} degrees")


@pytest.mark.parametrize("bone", ["shin.L", "forearm.R", "thigh.R", "hand.L"])
def test_joint_driven_past_its_cone_is_stopped_near_it(bone):
    """The default servo drives the joint toward a target flexed 30 degrees past its cone for
    3 s (the legs' servos are heavily damped: they take ~2 s to get there)."""
    simulation, _ = standing_simulation()
    model, data = simulation.model, simulation.data
    model.opt.gravity[:] = 0.0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    body = body_index(simulation, bone)
    qpos_adr = simulation.ragdoll.joint_qpos_adr[body - 1]
    cone = simulation.ragdoll.layout.cone_rad[body]
    target = target_from_world(simulation.ragdoll, make_skeleton().rest_world)
    beyond = min(cone + np.deg2rad(30.0), np.deg2rad(179.0))
    target.joint_quat[body - 1] = _flexion(simulation, bone, beyond)
    angles = []
    for _ in range(72):
        simulation.step_frame(target, target)
        angles.append(_joint_angle(data, qpos_adr))
    reached = np.rad2deg(np.array(angles) - cone)
    assert reached.max() <= 5.0, f"{bone} went {reached.max():.1f} degrees past its cone"
    assert reached[-1] >= -5.0, f"{bone} stopped {-reached[-1]:.1f} degrees short of its cone"
