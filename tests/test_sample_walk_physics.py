"""The product's main promise on the bundled walk: it follows the animation and stays physical."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake


@pytest.fixture
def walk_report(walk_scene):
    source = bpy.data.objects["Humanoid"]
    return bake(source, walk_scene)


def test_walk_tracks_with_default_settings(walk_report):
    report = walk_report
    assert not report["fell"]
    assert report["root_height_m"]["min"] > 0.7 * report["root_rest_height_m"]
    assert report["tracking"]["mean_joint_error_rad"] < 0.05
    assert report["tracking"]["mean_root_position_error_m"] < 0.05
    assert report["lowest_foot_point_m"] > -0.02
    assert report["frames"] >= 4 * report["fps"]


def test_walk_moves_forward_in_the_baked_action(walk_report, walk_scene):
    rig = bpy.data.objects["Humanoid_ragdoll"]
    source = bpy.data.objects["Humanoid"]
    positions = []
    for frame in (walk_scene.frame_start, walk_scene.frame_end):
        walk_scene.frame_set(frame)
        positions.append([np.array(rig.matrix_world @ rig.pose.bones["hips"].head),
                          np.array(source.matrix_world @ source.pose.bones["hips"].head)])
    travelled_ragdoll = np.linalg.norm(positions[1][0][:2] - positions[0][0][:2])
    travelled_target = np.linalg.norm(positions[1][1][:2] - positions[0][1][:2])
    assert travelled_target > 3.0
    assert travelled_ragdoll == pytest.approx(travelled_target, abs=0.1)


def test_walk_without_control_collapses(walk_scene):
    source = bpy.data.objects["Humanoid"]
    from active_ragdoll.addon.settings_io import config_from_object

    config = config_from_object(source).with_values(kp=0.0, kd=0.0, pin_strength=0.0)
    report = bake(source, walk_scene, walk_scene.frame_start, walk_scene.frame_start + 48,
                  config=config)
    assert report["fell"]
    assert report["root_height_m"]["min"] < 0.4 * report["root_rest_height_m"]
