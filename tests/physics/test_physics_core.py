"""The physics core on its own: layout, masses, control, and physical facts."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from active_ragdoll.physics import RagdollConfig, RagdollError, plan_bodies
from active_ragdoll.physics.config import parse_setting
from active_ragdoll.physics.model_builder import substeps_per_frame
from active_ragdoll.physics.segments import bone_role, bone_side
from humanoid_data import HUMANOID_BONES, make_skeleton
from physics_helpers import (arm_swing_targets, body_index, body_position, run_frames,
                             standing_simulation)


def test_physics_imports_without_bpy():
    code = ("import sys; sys.modules['bpy'] = None; sys.modules['mathutils'] = None\n"
            "import active_ragdoll.physics, active_ragdoll.physics.tracking\n"
            "print('ok')")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


@pytest.mark.parametrize("name, role, side", [
    ("hips", "pelvis", ""), ("spine", "spine", ""), ("chest", "chest", ""),
    ("upper_arm.L", "upper_arm", "L"), ("forearm_r", "forearm", "R"),
    ("LeftHand", "hand", "L"), ("RightUpLeg", "thigh", "R"), ("shin.R", "shin", "R"),
    ("mixamorig:LeftFoot", "foot", "L"), ("toe.L", "toe", "L"), ("thumb.01.L", "finger", "L"),
    ("eye.L", "face", "L"), ("neck", "neck", ""), ("head", "head", ""),
    ("tail.003", "generic", ""),
])
def test_bone_roles(name, role, side):
    assert bone_role(name) == role
    assert bone_side(name) == side


def test_masses_follow_de_leva():
    layout = plan_bodies(make_skeleton(), 80.0)
    assert layout.humanoid
    masses = dict(zip(layout.names, layout.masses_kg))
    assert math.isclose(sum(masses.values()), 80.0, rel_tol=1e-9)
    assert masses["thigh.L"] == pytest.approx(0.1416 * 80.0, rel=1e-6)
    assert masses["shin.R"] == pytest.approx(0.0433 * 80.0, rel=1e-6)
    assert masses["hand.L"] == pytest.approx(0.0061 * 80.0, rel=1e-6)
    head_neck = masses["head"] + masses["neck"]
    assert head_neck == pytest.approx(0.0694 * 80.0, rel=1e-6)


def test_generic_chain_uses_volume():
    bones = {f"tail.{i:03d}": (f"tail.{i - 1:03d}" if i else None, (0, 0.1 * i, 1),
                               (0, 0.1 * i + 0.1 - 0.005 * i, 1)) for i in range(10)}
    layout = plan_bodies(make_skeleton(bones, "Tail"), 5.0)
    assert not layout.humanoid
    assert layout.masses_kg.sum() == pytest.approx(5.0)
    assert np.all(np.diff(layout.masses_kg) < 0), "shorter capsules weigh less"


def test_short_and_finger_bones_are_not_simulated():
    bones = dict(HUMANOID_BONES)
    bones["thumb.L"] = ("hand.L", (0.27, -0.02, 0.70), (0.27, -0.06, 0.66))
    bones["twist.L"] = ("forearm.L", (0.26, -0.02, 0.88), (0.26, -0.02, 0.8799))
    layout = plan_bodies(make_skeleton(bones), 70.0)
    assert "thumb.L" not in layout.names and "twist.L" not in layout.names
    assert len(layout.names) == len(HUMANOID_BONES)


def test_substeps_fill_the_frame_exactly():
    for fps in (24.0, 25.0, 30.0, 60.0, 24000 / 1001):
        substeps = substeps_per_frame(600.0, fps)
        simulation, _ = standing_simulation(fps=fps)
        assert simulation.ragdoll.substeps == substeps
        assert simulation.model.opt.timestep * substeps == pytest.approx(1.0 / fps, rel=1e-12)


def test_settings_are_validated():
    with pytest.raises(RagdollError, match="kp"):
        RagdollConfig(kp=-1.0)
    with pytest.raises(RagdollError, match="finite"):
        RagdollConfig(kd=float("nan"))
    with pytest.raises(RagdollError, match="Unknown setting 'stiffness'"):
        parse_setting("stiffness", "3")
    with pytest.raises(RagdollError, match="must be a number"):
        parse_setting("kp", "strong")
    with pytest.raises(RagdollError, match="gain multiplier"):
        RagdollConfig(bone_gain={"hips": -2.0})


def test_controlled_ragdoll_stands():
    """It stands as posed, its legs carrying it; only the feet's joints give to the ground
    (the leg joints keep a fifth of their stiffness, physics.support): the toes lie 0.14 rad
    flatter than posed, the ankles 0.04."""
    simulation, target = standing_simulation()
    rest_height = target.root_pos[2]
    log = run_frames(simulation, [target] * 72)
    summary = log.summary()
    assert summary["root_height_m"]["min"] > 0.95 * rest_height
    errors = {name: bone["mean_error_rad"] for name, bone in summary["bones"].items()}
    assert max(error for name, error in errors.items()
               if not name.startswith(("foot", "toe"))) < 0.01
    assert max(errors.values()) < 0.2
    assert not summary["fell"]


def test_passive_ragdoll_collapses():
    config = RagdollConfig(kp=0.0, kd=0.0, max_torque_nm=0.0, pin_strength=0.0)
    simulation, target = standing_simulation(config)
    log = run_frames(simulation, [target] * 48)
    assert log.root_height_m[-1] < 0.4 * target.root_pos[2]
    assert log.summary()["fell"]


def test_push_displaces_and_recovers():
    simulation, target = standing_simulation()
    run_frames(simulation, [target] * 24)
    chest = body_index(simulation, "chest")
    before = body_position(simulation, "chest")
    simulation.apply_impulse(chest, [0.0, 30.0, 0.0])
    displacement = []
    for _ in range(48):
        simulation.step_frame(target, target)
        displacement.append(np.linalg.norm(body_position(simulation, "chest") - before))
    assert max(displacement) > 0.01, "a 30 N*s push must move the chest measurably"
    assert displacement[-1] < 0.01, "and the ragdoll must return within 2 s"
    assert not any(np.isnan(displacement))


def test_heavier_character_needs_more_torque():
    torques = []
    for mass in (50.0, 100.0):
        targets = arm_swing_targets(48, mass=mass)
        simulation, _ = standing_simulation(RagdollConfig(total_mass_kg=mass))
        simulation.reset(1, targets[0])
        run = run_frames(simulation, targets)
        torques.append(np.mean(run.log.joint_torque_nm()))
    assert torques[1] > 1.5 * torques[0]


def test_arm_swing_tracks_and_is_deterministic():
    targets = arm_swing_targets(48)
    runs = []
    for _ in range(2):
        simulation, _ = standing_simulation()
        simulation.reset(1, targets[0])
        log = run_frames(simulation, targets)
        runs.append(simulation.data.qpos.copy())
    assert log.summary()["tracking"]["mean_joint_error_rad"] < 0.03
    assert np.array_equal(runs[0], runs[1])


def test_instability_raises_instead_of_nan():
    config = RagdollConfig(kp=1e5, kd=0.0, max_torque_nm=1e6, physics_hz=60.0)
    simulation, _ = standing_simulation(config)
    targets = arm_swing_targets(48, amplitude_deg=170.0)
    simulation.reset(1, targets[0])
    with pytest.raises(RagdollError, match="unstable"):
        run_frames(simulation, targets)


def test_mujoco_warning_callback_is_put_back_when_the_last_world_is_freed(tmp_path):
    # A fresh process: no world of another test is alive in it.
    script = tmp_path / "worlds.py"
    script.write_text("""
import gc, sys
import mujoco
sys.path.insert(0, sys.argv[1])
from physics_helpers import standing_simulation


def theirs(message):
    pass


mujoco.set_mju_user_warning(theirs)
first, _ = standing_simulation()
second, _ = standing_simulation()
states = [mujoco.get_mju_user_warning() is theirs]
del first
gc.collect()
states.append(mujoco.get_mju_user_warning() is theirs)
del second
gc.collect()
states.append(mujoco.get_mju_user_warning() is theirs)
print(states)
""")
    tests = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # physics_helpers
    result = subprocess.run([sys.executable, str(script), tests], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("[False, False, True]"), result.stdout
