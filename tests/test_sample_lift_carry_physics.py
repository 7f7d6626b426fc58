"""The lift-and-carry sample: the box is lifted and carried, and the posture follows its mass."""

import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.physics.load.posture import DEFAULT_POSTURE
from conftest import REPO

# Slow (make test-all): seven bakes of the whole lift-and-carry sample.
pytestmark = pytest.mark.slow

LIFT_BLEND = os.path.join(REPO, "sample_scenes", "lift_carry.blend")


@pytest.fixture
def lift_scene():
    bpy.ops.wm.open_mainfile(filepath=LIFT_BLEND)
    return bpy.context.scene


def _bake(scene, mass_kg, posture=DEFAULT_POSTURE):
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll.load.load_mass_kg = mass_kg
    source.active_ragdoll.load.posture = posture
    return bake(source, scene)


@pytest.mark.parametrize("mass_kg", [10.0, 30.0])
def test_the_box_is_lifted_and_carried_to_the_end(lift_scene, mass_kg):
    report = _bake(lift_scene, mass_kg)
    load = report["load"]
    assert not report["fell"] and not load["dropped"]
    first_grab = load["grab_frames"][0]
    assert load["held_frames"] >= (report["frame_end"] - first_grab) - 12
    box = bpy.data.objects["Box_physics"]
    lift_scene.frame_set(report["frame_end"])
    assert box.matrix_world.translation.z > 0.5, "the box left the ground"
    assert np.isfinite(report["tracking"]["mean_joint_error_rad"])


def test_lean_grows_with_mass_and_whole_body_balances_better(lift_scene):
    leans = [0.0]
    for mass in (5.0, 15.0, 30.0):
        report = _bake(lift_scene, mass)
        leans.append(report["load"]["mean_trunk_lean_rad"])
        if mass == 15.0:
            whole_body = report["load"]["com_in_support_fraction"]
    assert all(a < b for a, b in zip(leans, leans[1:])), leans
    thesis = _bake(lift_scene, 15.0, posture="hip_offset")["load"]["com_in_support_fraction"]
    assert whole_body >= 0.95
    assert thesis < whole_body


def test_two_hundred_kilos_break_the_hold_or_topple_cleanly(lift_scene):
    report = _bake(lift_scene, 200.0)
    assert report["load"]["dropped"] or report["fell"]
    assert np.isfinite(report["root_height_m"]["min"])
    assert report["load"]["events"], "the report says what happened"
