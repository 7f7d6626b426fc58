"""Rig states a bake or a preview must not be fooled by (issue 26, items 8-10): constraints
that move simulated bones, keyed and zero bone and object scales, and every route that ends
Preview on Character."""

import os
import warnings

import bpy
import numpy as np
import pytest
from bpy.app.handlers import persistent

import active_ragdoll
from active_ragdoll.addon import live
from conftest import REPO, WALK_BLEND

LIFT_BLEND = os.path.join(REPO, "sample_scenes", "lift_carry.blend")

PREVIEW_FRAMES = range(2, 21)


def channels(source):
    """{bone: every pose channel of live.POSE_CHANNELS, one flat array}."""
    return {bone.name: np.concatenate([np.array(getattr(bone, channel), dtype=float)
                                       for channel in live.POSE_CHANNELS])
            for bone in source.pose.bones}


def changed_bones(shown, own):
    """Bones of ``shown`` whose channels are not exactly those of ``own``."""
    return sorted(name for name in own if not np.array_equal(shown[name], own[name]))


@pytest.fixture
def previewing():
    """walk.blend's Humanoid showing the physics on itself at the last preview frame, and its
    own channels there (the animation's, read before the preview)."""
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    scene.frame_set(PREVIEW_FRAMES[-1])
    own = channels(source)
    scene.frame_set(1)
    source.active_ragdoll.live_on_character = True
    live.start(source, scene)
    for frame in PREVIEW_FRAMES:
        scene.frame_set(frame)
    assert changed_bones(channels(source), own), "the preview shows the physics"
    yield scene, source, own
    live.forget()


def test_preview_ends_by_the_toggle_with_the_armatures_own_pose(previewing):
    scene, source, own = previewing
    source.active_ragdoll.live = False
    assert changed_bones(channels(source), own) == []


def test_a_renamed_armature_ends_its_preview_at_the_next_frame(previewing):
    scene, source, own = previewing
    source.name = "Hero"
    scene.frame_set(PREVIEW_FRAMES[-1] + 1)
    assert not source.active_ragdoll.live, "the preview does not freeze with live on"
    assert "'Humanoid' was renamed 'Hero'" in source.active_ragdoll.live_error
    assert live.live_session_names() == []
    scene.frame_set(PREVIEW_FRAMES[-1])
    assert changed_bones(channels(source), own) == []


def test_a_renamed_armature_turned_off_gets_its_own_pose(previewing):
    scene, source, own = previewing
    source.name = "Hero"
    source.active_ragdoll.live = False
    assert changed_bones(channels(source), own) == []


def test_unregister_during_the_preview_saves_the_armatures_own_pose(previewing, tmp_path):
    scene, source, own = previewing
    path = str(tmp_path / "unregistered.blend")
    active_ragdoll.unregister()
    try:
        assert changed_bones(channels(source), own) == []
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    finally:
        active_ragdoll.register()
    bpy.ops.wm.open_mainfile(filepath=path)
    assert changed_bones(channels(bpy.data.objects["Humanoid"]), own) == []


def test_loading_a_file_gives_the_armature_its_own_pose_first(previewing):
    scene, source, own = previewing
    seen = {}

    @persistent
    def record(*_args):
        seen.update(channels(bpy.data.objects["Humanoid"]))

    bpy.app.handlers.load_pre.append(record)
    try:
        bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    finally:
        bpy.app.handlers.load_pre.remove(record)
    assert seen and changed_bones(seen, own) == [], "load_pre handlers see the own pose"


def test_a_deleted_physics_rig_leaves_the_armature_its_own_pose(previewing):
    scene, source, own = previewing
    bpy.data.objects.remove(bpy.data.objects["Humanoid_ragdoll"])
    scene.frame_set(PREVIEW_FRAMES[-1] + 1)
    source.active_ragdoll.live = False
    scene.frame_set(PREVIEW_FRAMES[-1])
    assert changed_bones(channels(source), own) == []


# Item 9: scale.

def walk_curve(source, path, index, points):
    """Key ``path`` [``index``] at (frame, value) ``points`` in the Walk strip's action."""
    strip = source.animation_data.nla_tracks["Walk"].strips[0]
    bag = strip.action.layers[0].strips[0].channelbag(strip.action_slot)
    curve = bag.fcurves.new(path, index=index)
    for frame, value in points:
        curve.keyframe_points.insert(frame, value)


def heads(obj, names):
    """(k, 3) world positions of the heads of pose bones ``names``."""
    return np.array([np.array(obj.matrix_world @ obj.pose.bones[name].head) for name in names])


@pytest.fixture
def walk():
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    return bpy.context.scene, bpy.data.objects["Humanoid"]


def strict_bake(source, scene, start, end):
    """bake() with numpy's RuntimeWarnings turned into errors."""
    from active_ragdoll.addon.bake import bake

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return bake(source, scene, start, end)


def test_a_keyed_bone_scale_is_named_with_its_frames_and_value(walk):
    scene, source = walk
    for axis in range(3):
        walk_curve(source, 'pose.bones["spine"].scale', axis, [(1, 1.0), (30, 1.4)])
    report = strict_bake(source, scene, 1, 30)
    scaled = [w for w in report["warnings"] if "Scaled bones" in w]
    assert len(scaled) == 1, report["warnings"]
    assert "'spine' (1.4 at frame 30; scaled at frames 4-30)" in scaled[0]


def test_a_bone_hidden_by_a_zero_scale_bakes_and_stays_hidden(walk):
    scene, source = walk
    report = strict_bake(source, scene, 1, 30)
    plain = {frame: (scene.frame_set(frame), heads(source, NOT_TOE))[1] for frame in (10, 30)}
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    source.pose.bones["toe.L"].scale = (0.0, 0.0, 0.0)
    report = strict_bake(source, scene, 1, 30)
    assert ("Bones of 'Humanoid' hidden by a scale of 0 ('toe.L' at frames 1-30)"
            in " ".join(report["warnings"]))
    rig = bpy.data.objects["Humanoid_ragdoll"]
    for frame in (10, 30):
        scene.frame_set(frame)
        for shown in (source, rig):
            assert np.abs(np.array(shown.pose.bones["toe.L"].matrix)[:3, :3]).max() < 1e-6
        assert np.abs(heads(source, NOT_TOE) - plain[frame]).max() < 0.05, "the others follow"


NOT_TOE = ("hips", "head", "hand.L", "hand.R", "foot.L", "foot.R", "toe.R")


def test_a_hidden_root_bone_is_refused_naming_it_and_the_frame(walk):
    from active_ragdoll.physics import RagdollError

    scene, source = walk
    source.pose.bones["hips"].scale = (0.0, 0.0, 0.0)
    with pytest.raises(RagdollError, match=r"At frame 1: Root bone 'hips' .* scaled to "
                                           r"\(0, 0, 0\)"):
        strict_bake(source, scene, 1, 10)


def test_a_keyed_object_scale_is_named_with_its_frames_and_values(walk):
    scene, source = walk
    for axis in range(3):
        walk_curve(source, "scale", axis, [(1, 1.0), (30, 1.5)])
    scene.frame_set(1)
    report = strict_bake(source, scene, 1, 30)
    assert ("Armature 'Humanoid' changes its object scale over the bake (1 to 1.5; not 1 at "
            "frames 4-30)" in " ".join(report["warnings"]))


def test_a_keyed_non_uniform_object_scale_is_refused_naming_the_frames(walk):
    from active_ragdoll.physics import RagdollError

    scene, source = walk
    walk_curve(source, "scale", 0, [(1, 1.0), (10, 1.0), (11, 2.0)])
    scene.frame_set(1)
    with pytest.raises(RagdollError, match=r"non-uniform world scale at frames 11-20 \(axis "
                                           r"lengths \(2, 1, 1\) at frame 11\)"):
        strict_bake(source, scene, 1, 20)


def test_a_mirrored_armature_is_refused_showing_its_negative_scale(walk):
    from active_ragdoll.physics import RagdollError

    scene, source = walk
    source.scale = (-1.0, 1.0, 1.0)
    with pytest.raises(RagdollError, match=r"mirrored \(negative\) scale \(-1, 1, 1\)"):
        strict_bake(source, scene, 1, 10)


def test_a_mirrored_loads_copy_is_mirrored_as_the_load():
    bpy.ops.wm.open_mainfile(filepath=LIFT_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    load = source.active_ragdoll.load.object
    load.scale = (-1.0, 1.0, 1.0)
    strict_bake(source, scene, 1, 30)
    copy = bpy.data.objects[f"{load.name}_physics"]
    for frame in (1, 30):
        scene.frame_set(frame)
        assert np.linalg.det(np.array(copy.matrix_world)[:3, :3]) == pytest.approx(-1, abs=1e-4)
    scene.frame_set(1)
    assert np.abs(np.array(copy.matrix_world) - np.array(load.matrix_world)).max() < 1e-3


# Item 8: constraints on baked bones.

BALL_BLEND = os.path.join(REPO, "sample_scenes", "ball_hit.blend")


@pytest.fixture
def ball_hit_with_ik():
    """ball_hit.blend with an IK chain of two on forearm.L, its target where hand.L is at
    frame 1, and a 10 kg ball at 10 m/s (the issue's reproduction)."""
    from active_ragdoll.addon.settings_io import write_setting

    bpy.ops.wm.open_mainfile(filepath=BALL_BLEND)
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    scene.frame_set(1)
    target = bpy.data.objects.new("IK target", None)
    scene.collection.objects.link(target)
    target.location = source.matrix_world @ source.pose.bones["hand.L"].head
    constraint = source.pose.bones["forearm.L"].constraints.new("IK")
    constraint.target, constraint.chain_count = target, 2
    for name, value in (("ball_mass_kg", 10.0), ("ball_speed_ms", 10.0)):
        write_setting(source, name, value)
    return scene, source, constraint


def hand_distances(scene, source, frames):
    """(F,) distance (m) of the source's hand.L from the physics rig's at ``frames``."""
    rig = bpy.data.objects["Humanoid_ragdoll"]
    distances = []
    for frame in frames:
        scene.frame_set(frame)
        distances.append(np.linalg.norm(heads(source, ["hand.L"]) - heads(rig, ["hand.L"])))
    return np.array(distances)


def test_an_ik_chain_on_the_source_is_off_while_the_ragdoll_track_plays(ball_hit_with_ik):
    from active_ragdoll.addon.source_bake import show_animation

    scene, source, constraint = ball_hit_with_ik
    report = strict_bake(source, scene, 1, 80)
    muted = [w for w in report["warnings"] if "Constraints on baked bones" in w]
    assert muted and "forearm.L 'IK' (ik, influence 1)" in muted[0], report["warnings"]
    shown = hand_distances(scene, source, range(1, 81, 4))
    assert shown.max() < 1e-4, "the source shows the physics"
    assert not constraint.mute, "the constraint itself is not edited"
    report = strict_bake(source, scene, 1, 80)
    assert any("forearm.L 'IK' (ik, influence 1)" in w for w in report["warnings"])
    assert hand_distances(scene, source, range(1, 81, 4)).max() < 1e-4, "so is a re-bake"
    assert [track.name for track in source.animation_data.nla_tracks] == [
        "Walk", "Ragdoll Constraints", "Ragdoll"]
    show_animation(source)
    scene.frame_set(1)
    assert constraint.influence == 1.0, "muting the track gives the IK back"
    reached = heads(source, ["hand.L"])[0] - np.array(constraint.target.location)
    assert np.linalg.norm(reached) < 0.01


@pytest.mark.parametrize("by_hand", ["mute", "delete", "delete both"])
def test_the_ik_comes_back_when_the_ragdoll_track_is_muted_or_deleted_by_hand(
        ball_hit_with_ik, by_hand):
    scene, source, constraint = ball_hit_with_ik
    constraint.influence = 0.75
    strict_bake(source, scene, 1, 30)
    scene.frame_set(10)
    assert constraint.influence == 0.0
    tracks = source.animation_data.nla_tracks
    if by_hand == "mute":
        tracks["Ragdoll"].mute = True
    else:
        tracks.remove(tracks["Ragdoll"])
    scene.frame_set(11)
    if by_hand == "delete both":
        tracks.remove(tracks["Ragdoll Constraints"])
        scene.frame_set(12)
    assert constraint.influence == 0.75


def test_skip_locked_channels_keeps_the_constraint_influence_keys(ball_hit_with_ik):
    scene, source, constraint = ball_hit_with_ik
    source.active_ragdoll.skip_locked_channels = True
    source.pose.bones["forearm.L"].lock_location = (True, True, True)
    strict_bake(source, scene, 1, 40)
    assert hand_distances(scene, source, range(1, 41, 4)).max() < 1e-4


@pytest.mark.parametrize("state", ["first bake", "rebake"])
def test_a_failed_bake_with_muted_constraints_leaves_every_id_as_it_was(
        ball_hit_with_ik, monkeypatch, state):
    """The ball is keyed last, after the Ragdoll track and the constraints' track."""
    from active_ragdoll.addon import action_writer
    from active_ragdoll.addon import bake as bake_module
    from active_ragdoll.physics import RagdollError
    from id_snapshot import diff, snapshot

    scene, source, constraint = ball_hit_with_ik
    if state == "rebake":
        strict_bake(source, scene, 1, 30)
    before = snapshot()
    real = action_writer.write_object_action

    def fails(*args, **kwargs):
        real(*args, **kwargs)
        raise RagdollError("failure injected by the test")
    monkeypatch.setattr(action_writer, "write_object_action", fails)
    with pytest.raises(RagdollError, match="injected"):
        bake_module.bake(source, scene, 1, 30)
    assert diff(before, snapshot()) == []
