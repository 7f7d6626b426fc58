"""Bad input a bake must not get silently wrong (issue 12, items 3-6): armatures Blender does
not evaluate, animations that do not move over the range, non-finite keys, rigs too small or
too simple, huge ranges, settings at the ends of their ranges, and balls too fast to hit."""

import json
import math
import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon import live
from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.compat import new_fcurve
from active_ragdoll.addon.settings_io import config_from_object, write_setting
from active_ragdoll.addon.report_json import strict_json
from active_ragdoll.addon.summary import summary_line
from active_ragdoll.physics import RagdollConfig, RagdollError
from active_ragdoll.physics.config import SETTINGS
from active_ragdoll.physics.setting_tables import ALL_SETTINGS
from active_ragdoll.physics.tracking import TrackingLog
from blender_rigs import action_keys, axis_angle, key_action, make_armature
from conftest import REPO, WALK_BLEND
from physics_helpers import standing_simulation
from test_cli import run_cli

ARM_DEG = 80.0


def _refuse_constant(token):
    raise ValueError(f"not strict JSON: {token}")


def arm_raiser(scene):
    """The test humanoid raising its left arm forward ARM_DEG degrees over frames 1-24 (the
    rig's upper arm flexes about its -X; about +X it would swing back past the shoulder's
    60 degrees of extension)."""
    obj = make_armature()
    key_action(obj, {"upper_arm.L": [(1, (1, 0, 0, 0)), (24, axis_angle((1, 0, 0), -ARM_DEG))]})
    scene.frame_start, scene.frame_end = 1, 24
    return obj


def baked_angle_deg(report, bone, frame):
    """Rotation angle of ``bone`` in the baked action at ``frame``, read from its keys."""
    keys = action_keys(bpy.data.actions[report["output_action"]])
    w = keys[(f'pose.bones["{bone}"].rotation_quaternion', 0)].reshape(-1, 2)
    value = w[w[:, 0] == frame, 1][0]
    return math.degrees(2 * math.acos(min(1.0, abs(value))))


def _hide(scene, source, how):
    """Make ``source`` something Blender does not evaluate; returns a check it is put back."""
    if how == "hide_viewport":
        source.hide_viewport = True
        return lambda: source.hide_viewport and scene.collection.objects.get(source.name)
    if how == "excluded":
        collection = bpy.data.collections.new("Excluded")
        scene.collection.children.link(collection)
        scene.collection.objects.unlink(source)
        collection.objects.link(source)
        layer = bpy.context.view_layer.layer_collection.children["Excluded"]
        layer.exclude = True
        return lambda: (layer.exclude and [c.name for c in source.users_collection]
                        == ["Excluded"])
    if how == "collection_disabled":
        collection = bpy.data.collections.new("Disabled")
        scene.collection.children.link(collection)
        scene.collection.objects.unlink(source)
        collection.objects.link(source)
        collection.hide_viewport = True
        return lambda: (collection.hide_viewport and [c.name for c in source.users_collection]
                        == ["Disabled"])
    scene.collection.objects.unlink(source)
    return lambda: not source.users_collection and source.name not in scene.objects


@pytest.mark.parametrize("how", ["hide_viewport", "excluded", "collection_disabled",
                                 "not_in_scene"])
def test_unevaluated_armature_bakes_its_animation_and_is_put_back(empty_scene, how):
    source = arm_raiser(empty_scene)
    rest = np.array([tuple(b.rotation_quaternion) for b in source.pose.bones])
    put_back = _hide(empty_scene, source, how)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    assert not source.evaluated_get(depsgraph).is_evaluated, "Blender would bake its rest pose"
    report = bake(source, empty_scene, 1, 24)
    assert baked_angle_deg(report, "upper_arm.L", 24) > 0.9 * ARM_DEG, "the animation, not rest"
    assert any("where Blender does not evaluate" in w for w in report["warnings"])
    assert put_back(), "links and flags are as they were"
    after = np.array([tuple(b.rotation_quaternion) for b in source.pose.bones])
    assert np.array_equal(after, rest), "the source's channels are as they were"


def test_cli_armature_of_another_scene_bakes_its_animation(tmp_path):
    """``bake --armature NAME`` where the character (the armature and its mesh, which would
    pull it into the active scene's depsgraph) is only in another scene of the file: the
    walk, not its rest pose, and a warning on the summary line."""
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    active = bpy.context.scene
    source = bpy.data.objects["Humanoid"]
    elsewhere = bpy.data.scenes.new("Elsewhere")
    for obj in [source, *source.children]:
        elsewhere.collection.objects.link(obj)
        for collection in [c for c in obj.users_collection if c != elsewhere.collection]:
            collection.objects.unlink(obj)
    assert source.name not in active.objects
    scene_path, out, report_path = (tmp_path / "two_scenes.blend", tmp_path / "baked.blend",
                                    tmp_path / "report.json")
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_path), copy=True)
    result = run_cli("bake", str(scene_path), "--armature", "Humanoid", "--start", "1",
                     "--end", "48", "--out", str(out), "--report", str(report_path))
    assert result.returncode == 0, result.stderr
    assert f"not in scene '{active.name}'" in result.stdout
    report = json.loads(report_path.read_text(), parse_constant=_refuse_constant)
    root = report["per_frame"]["root_position_error_m"]
    assert report["tracking"]["mean_joint_error_rad"] < 0.05 and max(root) < 0.1
    bpy.ops.wm.open_mainfile(filepath=str(out))
    keys = action_keys(bpy.data.actions[report["output_action"]])
    moved = max(np.ptp(keys[('pose.bones["hips"].location', axis)].reshape(-1, 2)[:, 1])
                for axis in range(3))
    assert moved > 0.5, "the baked hips walk, not stand at rest"


def _no_animation(source):
    source.animation_data_clear()


def _muted_nla(source):
    animation = source.animation_data
    action, slot = animation.action, animation.action_slot
    animation.action = None
    track = animation.nla_tracks.new()
    strip = track.strips.new("Raise", 1, action)
    strip.action_slot = slot
    track.mute = True


@pytest.mark.parametrize("change, frames, words", [
    (_no_animation, (1, 24), "has no animation"),
    (_muted_nla, (1, 24), "is muted"),
    (None, (100, 110), "lie outside the animation"),
])
def test_still_animation_is_warned_in_report_and_summary(empty_scene, change, frames, words):
    source = arm_raiser(empty_scene)
    if change is not None:
        change(source)
    report = bake(source, empty_scene, *frames)
    assert any(words in w for w in report["warnings"]), report["warnings"]
    assert words in summary_line(report)


def test_moving_animation_gets_no_animation_warning(empty_scene):
    source = arm_raiser(empty_scene)
    report = bake(source, empty_scene, 1, 24)
    assert report["warnings"] == [] and "warning" not in summary_line(report)


def _key_curve(source, path, index):
    """The F-curve of ``path[index]`` in the armature's action, made with keys at 1 and 12."""
    bag = source.animation_data.action.layers[0].strips[0].channelbag(
        source.animation_data.action_slot)
    curve = bag.fcurves.find(path, index=index)
    if curve is None:
        curve = new_fcurve(bag, path, index, path.split('"')[1])
        curve.keyframe_points.add(2)
        curve.keyframe_points.foreach_set("co", [1, 0.0, 12, 0.0])
    return curve


@pytest.mark.parametrize("path, index, value, bone, frame", [
    ('pose.bones["upper_arm.L"].rotation_quaternion', 1, float("nan"), "upper_arm.L", 24),
    ('pose.bones["hips"].location', 0, float("inf"), "hips", 12),
])
def test_non_finite_keys_are_refused_with_bone_and_frame(empty_scene, path, index, value,
                                                         bone, frame):
    source = arm_raiser(empty_scene)
    curve = _key_curve(source, path, index)
    curve.keyframe_points[1].co[1] = value
    curve.update()
    with pytest.raises(RagdollError, match=rf"non-finite.*keys: bone '{bone}'.*at frame {frame}"):
        bake(source, empty_scene, 1, 24)
    assert "Humanoid_physics" not in bpy.data.actions, "nothing is written"


def test_non_finite_pose_without_keys_is_refused_with_bones_and_frames(empty_scene):
    source = arm_raiser(empty_scene)
    source.pose.bones["upper_arm.L"].scale = (float("nan"), 1.0, 1.0)
    with pytest.raises(RagdollError, match=r"non-finite.*transforms in bones 'upper_arm.L', "
                                           r"'forearm.L', 'hand.L' at frames 1-24"):
        bake(source, empty_scene, 1, 24)
    assert "Humanoid_physics" not in bpy.data.actions


def test_report_json_is_strict(empty_scene):
    text = strict_json({"a": float("nan"), "b": [1.0, float("inf"), -float("inf")],
                        "c": (np.float64("nan"), 2)})
    assert json.loads(text, parse_constant=_refuse_constant) == {
        "a": None, "b": [1.0, None, None], "c": [None, 2]}
    source = make_armature("Stick", {"stick": (None, (0, 0, 1), (0, 0, 1.5))})
    key_action(source, {"stick": [(1, (1, 0, 0, 0)), (24, axis_angle((1, 0, 0), 30))]})
    report = bake(source, empty_scene, 1, 24)
    parsed = json.loads(strict_json(report), parse_constant=_refuse_constant)
    assert parsed["per_frame"]["com_support_distance_m"][0] is None, "no feet: null, not NaN"


def test_single_bone_rig_bakes_as_one_body(empty_scene):
    source = make_armature("Stick", {"stick": (None, (0, 0, 1), (0, 0, 1.5))})
    key_action(source, {"stick": [(1, (1, 0, 0, 0)), (12, axis_angle((1, 0, 0), 30)),
                                  (24, axis_angle((1, 0, 0), 30))]})
    report = bake(source, empty_scene, 1, 24)
    assert report["bodies"] == 1 and report["dofs"] == 6
    assert 20.0 < baked_angle_deg(report, "stick", 24) < 40.0, "the pin follows the animation"


def test_single_bone_rig_runs_in_live_preview(empty_scene):
    source = make_armature("Stick", {"stick": (None, (0, 0, 1), (0, 0, 1.5))})
    key_action(source, {"stick": [(1, (1, 0, 0, 0)), (12, axis_angle((1, 0, 0), 30))]})
    empty_scene.frame_start, empty_scene.frame_end = 1, 24
    empty_scene.frame_set(1)
    assert bpy.ops.ragdoll.live(armature=source.name) == {"FINISHED"}
    for frame in range(2, 13):
        empty_scene.frame_set(frame)
    settings = source.active_ragdoll
    assert settings.live and not settings.live_error
    rig = bpy.data.objects["Stick_ragdoll"].pose.bones["stick"]
    turned = (rig.bone.matrix_local.to_quaternion().inverted()
              @ rig.matrix.to_quaternion()).angle
    assert 20.0 < math.degrees(turned) < 40.0, "the live rig follows the 30 degree turn"
    settings.live = False


def test_two_centimetre_character_is_refused(empty_scene):
    source = make_armature(scale=(0.02 / 1.75,) * 3)
    with pytest.raises(RagdollError, match=r"1\.97 cm across.*real size"):
        bake(source, empty_scene, 1, 24)


def test_huge_frame_range_is_refused_by_bake_operator_and_cli(empty_scene, tmp_path):
    source = arm_raiser(empty_scene)
    with pytest.raises(RagdollError, match=r"about [\d.]+ GiB .* above the limit of [\d.]+ GiB"):
        bake(source, empty_scene, 1, 100_000_000)
    with pytest.raises(RuntimeError, match="GiB for the bake's frame arrays"):
        bpy.ops.ragdoll.bake(armature=source.name, frame_start=1, frame_end=100_000_000)
    assert "Humanoid_physics" not in bpy.data.actions
    out = tmp_path / "baked.blend"
    result = run_cli("bake", WALK_BLEND, "--end", "100000000", "--out", str(out))
    assert result.returncode == 1
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: Frames 1-100000000") and "GiB" in last
    assert not out.exists()


def test_live_preview_turns_off_and_says_why(empty_scene, capfd):
    tiny = make_armature("Tiny", scale=(0.02 / 1.75,) * 3)
    with pytest.raises(RagdollError, match="real size"):
        live.start(tiny, empty_scene)
    assert not tiny.active_ragdoll.live and "real size" in tiny.active_ragdoll.live_error

    source = arm_raiser(empty_scene)
    empty_scene.frame_set(1)
    assert bpy.ops.ragdoll.live(armature=source.name) == {"FINISHED"}
    empty_scene.frame_set(2)
    capfd.readouterr()
    source.scale = (0.02 / 1.75,) * 3
    empty_scene.frame_set(3)
    settings = source.active_ragdoll
    assert not settings.live, "the button is back to Live Preview"
    assert "real size" in settings.live_error
    for frame in (4, 5, 6):
        empty_scene.frame_set(frame)
    assert not settings.live
    err = capfd.readouterr().err
    assert "Traceback" not in err, "the handler's exception is not printed at each frame"
    stopped = [line for line in err.splitlines() if "live preview of 'Humanoid' stopped" in line]
    assert len(stopped) == 1 and "real size" in stopped[0], err
    assert "unexpected ValueError: bad" in live.error_text(ValueError("bad"))


def _walk_bake(**values):
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    source = bpy.data.objects["Humanoid"]
    config = config_from_object(source).with_values(**values)
    return bake(source, bpy.context.scene, 1, 48, config)


def _end_params(ends, slow):
    """pytest params of (setting name, value) ends, those ``slow(name, value)`` says take a
    whole sample's time marked slow."""
    return [pytest.param(name, value, id=f"{name}={value:g}",
                         marks=[pytest.mark.slow] if slow(name, value) else [])
            for name, value in ends]


ENDS = [(setting.name, value) for setting in SETTINGS
        for value in (setting.minimum, setting.maximum)]


# 10000 Hz steps the 48 frames six times as often as the default (about 2 s).
@pytest.mark.parametrize("name, value", _end_params(
    ENDS, lambda name, value: (name, value) == ("physics_hz", 10000)))
def test_every_range_end_stays_with_the_animation(name, value):
    report = _walk_bake(**{name: value})
    assert not report["diverged"], summary_line(report)
    assert report["root_height_m"]["max"] < 1.2, "no launch"
    if not report["fell"]:
        # With no assist nothing pulls the root back: the legs alone may leave the path.
        limit = 0.5 if (name, value) == ("assist", 0.0) else 0.25
        assert report["tracking"]["max_root_position_error_m"] < limit


OTHER_ENDS = [(setting.name, value) for setting in ALL_SETTINGS if setting not in SETTINGS
              for value in (setting.minimum, setting.maximum)]


# The load's settings bake the whole lift_carry sample (1-2 s each).
@pytest.mark.parametrize("name, value", _end_params(
    OTHER_ENDS, lambda name, value: name.startswith("load")))
def test_every_other_range_end_bakes_sanely_says_why_or_is_refused(name, value):
    """The load, balance, world and ball settings at the ends of their ranges, each on the
    sample that uses it: refused with a message, or baked without diverging or launching,
    the root leaving the animation only with a warning, and the report strict JSON."""
    sample = "lift_carry" if name.startswith("load") else (
        "ball_hit" if name.startswith("ball") else "walk")
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", f"{sample}.blend"))
    source = bpy.data.objects["Humanoid"]
    try:
        write_setting(source, name, value)
        # The lift grabs its box after frame 72: its whole range.
        end = bpy.context.scene.frame_end if sample == "lift_carry" else 72
        report = bake(source, bpy.context.scene, 1, end)
    except RagdollError as error:
        assert str(error).strip() and "\n" not in str(error)
        return
    assert not report["diverged"], summary_line(report)
    assert report["root_height_m"]["max"] < 1.5, "no launch"
    if report["tracking"]["max_root_position_error_m"] > report["divergence_limit_m"]:
        assert report["left_animation_frame"] is not None or report["fell"]
    if report["left_animation_frame"] is not None:
        assert any("root left the animation" in w for w in report["warnings"])
    json.loads(strict_json(report), parse_constant=_refuse_constant)


def test_top_damping_is_capped_and_said(walk_scene):
    report = _walk_bake(kd=10000.0)
    assert report["tracking"]["max_root_position_error_m"] < 0.2, "was 20 m up"
    assert any("kd 10000" in w and "physics step" in w for w in report["warnings"])


@pytest.mark.parametrize("axis, diverged", [(2, True), (0, False)])
def test_root_leaving_the_animation_is_reported(axis, diverged):
    """Lifted 5 m: diverged; moved 5 m aside (held back, pushed): left the animation."""
    simulation, target = standing_simulation(RagdollConfig())
    frames = np.arange(1, 13)
    log = TrackingLog(simulation, frames)
    log.record()
    for index in range(1, len(frames)):
        simulation.step_frame(target, target)
        if index == 6:
            simulation.data.qpos[axis] += 5.0
        log.record()
    summary = log.summary(type(target).stack([target] * len(frames)))
    assert summary["diverged"] == diverged and summary["left_animation_frame"] == 7
    assert summary["diverged_frame"] == (7 if diverged else None)
    report = dict(summary, frames=12, armature="Humanoid", output_action="A",
                  timing_s={"total": 0.0}, warnings=[])
    assert ("diverged at frame 7" in summary_line(report)) == diverged


def test_animation_jumping_away_is_warned_in_report_and_summary(empty_scene):
    """The animated root jumps 4 m aside at frame 13 (constant keys): the physics stays put,
    and the bake says so instead of "did not fall" alone."""
    source = arm_raiser(empty_scene)
    curve = _key_curve(source, 'pose.bones["hips"].location', 0)
    curve.keyframe_points.add(1)
    curve.keyframe_points.foreach_set("co", [1, 0.0, 12, 0.0, 13, 4.0])
    for point in curve.keyframe_points:
        point.interpolation = "CONSTANT"
    curve.update()
    report = bake(source, empty_scene, 1, 24)
    assert report["tracking"]["max_root_position_error_m"] > 3.0, "the physics did not jump"
    assert not report["diverged"] and report["left_animation_frame"] == 13
    said = [w for w in report["warnings"] if "root left the animation" in w]
    assert len(said) == 1 and "at frame 13" in said[0]
    assert said[0] in summary_line(report)


@pytest.mark.parametrize("speed_ms, warned", [(100_000.0, True), (8.0, False)])
def test_ball_faster_than_its_radius_per_step_is_warned(empty_scene, speed_ms, warned):
    source = arm_raiser(empty_scene)
    ball = source.active_ragdoll.ball
    ball.enabled, ball.ball_speed_ms, ball.ball_launch_frame = True, speed_ms, 3
    report = bake(source, empty_scene, 1, 6)
    said = [w for w in report["warnings"] if "per physics step" in w]
    assert bool(said) == warned
    assert ("per physics step" in summary_line(report)) == warned
