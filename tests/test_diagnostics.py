"""What a bake shows in Blender: measure curves on the physics rig, per-bone error, bone colours."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.diagnostics import BONE_PROPERTY, CURVES, HIGHLIGHT_PALETTE
from test_load import _carry_scene

FRAMES = (1, 48)


def _curves(rig):
    animation = rig.animation_data
    bag = animation.action.layers[0].strips[0].channelbag(animation.action_slot)
    return {curve.data_path: curve for curve in bag.fcurves}


def _keys(curve):
    coords = np.empty(2 * len(curve.keyframe_points), dtype=np.float32)
    curve.keyframe_points.foreach_get("co", coords)
    return coords.reshape(-1, 2)


def _report_series(report, section, key):
    return np.array([0.0 if v is None else v for v in report[section][key]])


def test_bake_keys_each_measure_once_per_frame_as_in_the_report(walk_scene):
    source = bpy.data.objects["Humanoid"]
    report = bake(source, walk_scene, *FRAMES)
    rig = bpy.data.objects[report["physics_rig"]]
    curves = _curves(rig)
    frames = np.arange(FRAMES[0], FRAMES[1] + 1)
    assert report["diagnostics"]["curves"] == [name for name, *_ in CURVES]
    for name, (section, key), _, _ in CURVES:
        keys = _keys(curves[f'["{name}"]'])
        assert np.array_equal(keys[:, 0], frames), name
        expected = _report_series(report, section, key)
        assert len(expected) == len(frames)
        assert keys[:, 1] == pytest.approx(expected, rel=1e-6, abs=1e-6), name
    assert np.ptp(_keys(curves['["ragdoll_joint_error_rad"]'])[:, 1]) > 0, "a real curve"
    walk_scene.frame_set(30)
    for name, (section, key), _, _ in CURVES:
        assert rig[name] == pytest.approx(_report_series(report, section, key)[29], rel=1e-6,
                                         abs=1e-6)
    assert not any(BONE_PROPERTY in path for path in curves), "per-bone error is off by default"
    assert not any(name.startswith("ragdoll_") for name in source.keys()), "source untouched"


def test_report_has_every_series_and_a_summary_per_bone(walk_scene):
    report = bake(bpy.data.objects["Humanoid"], walk_scene, *FRAMES)
    frames = report["frames"]
    for key, values in report["per_frame"].items():
        assert len(values) == frames, key
    per_frame = report["per_frame"]
    assert per_frame["root_height_m"][0] == pytest.approx(per_frame["animated_root_height_m"][0])
    assert max(per_frame["root_position_error_m"]) == pytest.approx(
        report["tracking"]["max_root_position_error_m"], abs=1e-6)
    assert min(per_frame["root_height_m"]) == pytest.approx(report["root_height_m"]["min"],
                                                            abs=1e-6)
    assert 0.0 <= min(per_frame["trunk_lean_rad"]) < max(per_frame["trunk_lean_rad"]) < 0.5
    assert np.mean(per_frame["joint_torque_nm"]) == pytest.approx(
        report["mean_joint_torque_nm"], rel=1e-4)
    bones = report["bones"]
    assert list(bones) == report["simulated_bones"][1:], "every bone with a joint"
    for name, summary in bones.items():
        assert 0.0 <= summary["mean_error_rad"] <= summary["max_error_rad"], name
        assert summary["mean_torque_nm"] >= 0.0
    assert max(s["max_error_rad"] for s in bones.values()) == pytest.approx(
        report["tracking"]["max_joint_error_rad"])


def test_per_bone_error_curves_and_worst_bones_coloured(walk_scene):
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll_diagnostics.per_bone = True
    source.active_ragdoll_diagnostics.highlight_count = 2
    report = bake(source, walk_scene, *FRAMES)
    rig = bpy.data.objects[report["physics_rig"]]
    curves = _curves(rig)
    for name, summary in report["bones"].items():
        keys = _keys(curves[f'pose.bones["{name}"]["{BONE_PROPERTY}"]'])
        assert len(keys) == report["frames"]
        assert keys[:, 1].mean() == pytest.approx(summary["mean_error_rad"], abs=1e-6)
        assert keys[:, 1].max() == pytest.approx(summary["max_error_rad"], abs=1e-6)
    ranked = sorted(report["bones"], key=lambda n: report["bones"][n]["mean_error_rad"])
    worst = report["diagnostics"]["highlighted_bones"]
    assert worst == ranked[::-1][:2]
    coloured = {b.name for b in rig.pose.bones if b.color.palette == HIGHLIGHT_PALETTE}
    assert coloured == set(worst)

    source.active_ragdoll_diagnostics.per_bone = False
    source.active_ragdoll_diagnostics.highlight_count = 0
    report = bake(source, walk_scene, *FRAMES)
    assert not any(BONE_PROPERTY in path for path in _curves(rig))
    assert not any(BONE_PROPERTY in bone for bone in rig.pose.bones), "stale values removed"
    assert all(b.color.palette == "DEFAULT" for b in rig.pose.bones)
    assert report["diagnostics"]["highlighted_bones"] == []


def test_carry_series_match_the_load_measures(empty_scene):
    source, _ = _carry_scene(empty_scene, mass=10.0)
    report = bake(source, empty_scene)
    load, per_frame = report["load"], report["per_frame"]
    assert not load["dropped"] and load["held_frames"] >= 45
    held = np.array(per_frame["com_support_distance_m"][-load["held_frames"]:], dtype=float)
    assert held.mean() == pytest.approx(load["com_support_distance_m"]["mean"], abs=1e-6)
    assert held.max() == pytest.approx(load["com_support_distance_m"]["max"], abs=1e-6)
    curve = _keys(_curves(bpy.data.objects[report["physics_rig"]])['["ragdoll_com_support_m"]'])
    assert curve[-load["held_frames"]:, 1] == pytest.approx(held, abs=1e-6)


def test_support_distance_for_all_frames_matches_the_per_frame_posture_measure():
    from active_ragdoll.physics.load.posture import convex_hull, distance_outside
    from active_ragdoll.physics.tracking import _distance_outside_hulls

    rng = np.random.default_rng(7)
    frames = 400
    points = rng.uniform(-0.3, 0.3, (frames, 8, 2))
    points[:50, :, 1] = 0.1  # collinear feet
    points[50:100] = points[50:100, :1]  # all at one spot
    valid = rng.random((frames, 8)) < 0.6
    valid[:150, 0] = True
    query = rng.uniform(-0.5, 0.5, (frames, 2))
    got = _distance_outside_hulls(points, valid, query)
    for frame in range(frames):
        if not valid[frame].any():
            assert got[frame] == np.inf
            continue
        hull = convex_hull(points[frame, valid[frame]])
        assert got[frame] == pytest.approx(distance_outside(hull, query[frame]), abs=1e-9)
    assert 0 < np.mean(got == 0.0) < 0.9, "both inside and outside cases were tried"
