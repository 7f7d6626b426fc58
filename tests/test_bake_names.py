"""A bake makes its own data-blocks and finds them again by the tag it wrote on them: a
name that something else already holds is never taken over (issue 26, item 3)."""

import os

import bpy
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.physics_rig import SOURCE_KEY, find_physics_rig
from active_ragdoll.addon.source_bake import ragdoll_track
from conftest import REPO
from id_snapshot import diff, snapshot
from key_hashes import action_fingerprint


def open_sample(name):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", f"{name}.blend"))
    return bpy.context.scene, bpy.data.objects["Humanoid"]


def animate(obj, action_name, path="location"):
    """Key ``obj``'s ``path`` at frames 1 and 20 on an action named ``action_name``."""
    obj.keyframe_insert(path, frame=1)
    getattr(obj, path)[0] += 1.0
    obj.keyframe_insert(path, frame=20)
    action = obj.animation_data.action
    action.name = action_name
    assert action.name == action_name
    return action, action_fingerprint(action)


def test_an_action_named_like_the_output_stays_the_cameras():
    scene, source = open_sample("walk")
    camera = bpy.data.objects["Camera"]
    action, keys = animate(camera, "Humanoid_physics")
    reports = [bake(source, scene, 1, 20) for _ in range(2)]
    assert camera.animation_data.action == action and action_fingerprint(action) == keys
    rig = find_physics_rig(source)
    assert rig.animation_data.action != action
    assert [report["output_action"] for report in reports] == ["Humanoid_physics.001"] * 2
    assert sorted(a.name for a in bpy.data.actions if a.name.startswith("Humanoid_physics")) \
        == ["Humanoid_physics", "Humanoid_physics.001", "Humanoid_physics_source"]


def test_an_object_named_like_the_ball_is_not_the_ball():
    scene, source = open_sample("ball_hit")
    stranger = bpy.data.objects.new("Humanoid_ball", None)
    scene.collection.objects.link(stranger)
    action, keys = animate(stranger, "Spin")
    before = snapshot()["objects/Humanoid_ball"]
    bake(source, scene, 1, 60)
    assert stranger.animation_data.action == action and action_fingerprint(action) == keys
    assert snapshot()["objects/Humanoid_ball"] == before
    balls = [obj for obj in bpy.data.objects if obj.get("active_ragdoll_projectile")]
    assert [ball.name for ball in balls] == ["Humanoid_ball.001"]
    assert balls[0].animation_data.action.name == "Humanoid_ball.001_physics"
    bake(source, scene, 1, 60)
    assert [obj.name for obj in bpy.data.objects if obj.get("active_ragdoll_projectile")] \
        == ["Humanoid_ball.001"]


def test_an_object_named_like_the_rig_is_left_alone_and_one_rig_is_made():
    scene, source = open_sample("walk")
    stranger = bpy.data.objects.new("Humanoid_ragdoll", bpy.data.meshes.new("Stranger"))
    scene.collection.objects.link(stranger)
    for _ in range(2):
        report = bake(source, scene, 1, 20)
    rigs = [obj for obj in bpy.data.objects if obj.get(SOURCE_KEY) == "Humanoid"]
    assert [rig.name for rig in rigs] == ["Humanoid_ragdoll.001"]
    assert report["physics_rig"] == "Humanoid_ragdoll.001"
    assert stranger.type == "MESH" and SOURCE_KEY not in stranger


def test_a_users_ragdoll_track_is_left_alone():
    """A track the user named "Ragdoll" is not the bake's: it stays, with its action, and the
    bake's own track is "Ragdoll.001" on top."""
    scene, source = open_sample("walk")
    animation = source.animation_data
    wave = bpy.data.actions.new("Wave")
    walk = animation.nla_tracks["Walk"].strips[0]
    user_track = animation.nla_tracks.new(prev=animation.nla_tracks[0])
    user_track.name = "Ragdoll"
    user_track.mute = True
    user_track.strips.new("Wave", 1, wave)
    keys = action_fingerprint(wave)
    for _ in range(2):
        bake(source, scene, 1, 20)
    assert [(track.name, [strip.action.name for strip in track.strips])
            for track in animation.nla_tracks] == [
        ("Walk", [walk.action.name]), ("Ragdoll", ["Wave"]),
        ("Ragdoll.001", ["Humanoid_physics_source"])]
    assert ragdoll_track(source).name == "Ragdoll.001"
    assert action_fingerprint(wave) == keys


def test_an_action_named_like_the_load_copys_stays():
    scene, source = open_sample("lift_carry")
    camera = bpy.data.objects["Camera"]
    action, keys = animate(camera, "Box_physics")
    report = bake(source, scene, 1, 30)
    assert camera.animation_data.action == action and action_fingerprint(action) == keys
    copy = bpy.data.objects["Box_physics"]
    assert copy.animation_data.action.name == report["load"]["output_action"] \
        == "Box_physics.001"


def test_a_successful_bake_changes_only_its_own_data():
    """Every ID is as it was but the bake's new ones and the armature's animation (its
    Ragdoll track), pose (the physics it shows) and custom properties (the static
    channels)."""
    scene, source = open_sample("ball_hit")
    animate(bpy.data.objects["Camera"], "CameraMove")
    before = snapshot()
    bake(source, scene, 1, 60)
    assert diff(before, snapshot()) == [
        "added actions/Humanoid_ball_physics",
        "added actions/Humanoid_physics",
        "added actions/Humanoid_physics_source",
        "added armatures/Humanoid_ragdoll",
        "added meshes/Humanoid_ball",
        "added objects/Humanoid_ball",
        "added objects/Humanoid_ragdoll",
        "changed objects/Humanoid: animation, pose, props",
        "changed scenes/Scene: members"]
    rebaked = snapshot()
    bake(source, scene, 1, 60)
    changed = diff(rebaked, snapshot())
    assert all(line.split(" ", 1)[1].startswith(("actions/Humanoid_", "objects/Humanoid"))
               for line in changed), changed
    assert "removed" not in " ".join(changed) and "added" not in " ".join(changed), changed


@pytest.mark.parametrize("bake_to", ["SOURCE", "PHYSICS"])
def test_rebakes_reuse_the_same_data_blocks(bake_to):
    scene, source = open_sample("lift_carry")
    source.active_ragdoll.bake_to = bake_to
    bake(source, scene, 1, 20)
    names = sorted(bpy.data.objects.keys()), sorted(bpy.data.actions.keys())
    bake(source, scene, 1, 20)
    assert (sorted(bpy.data.objects.keys()), sorted(bpy.data.actions.keys())) == names


def test_a_sweeps_merge_takes_only_the_baked_actions(tmp_path):
    """The sweep's one-file merge picks the actions the bake tagged, not every action named
    ``*_physics``: the Camera's stays its own."""
    from active_ragdoll.addon.cli.sweep_merge import merge_variants

    scene, source = open_sample("walk")
    camera = bpy.data.objects["Camera"]
    animate(camera, "Humanoid_physics")
    files = []
    for end in (20, 25):
        bake(source, scene, 1, end)
        files.append(str(tmp_path / f"variant_{end}.blend"))
        bpy.ops.wm.save_as_mainfile(filepath=files[-1], copy=True)
    bpy.ops.wm.open_mainfile(filepath=files[0])
    camera = bpy.data.objects["Camera"]
    keys = action_fingerprint(camera.animation_data.action)
    renamed = merge_variants(files, ["a", "b"])
    assert renamed == {"Humanoid_physics.001": {0: "Humanoid_physics.001 a",
                                                1: "Humanoid_physics.001 b"}}
    assert camera.animation_data.action.name == "Humanoid_physics"
    assert action_fingerprint(camera.animation_data.action) == keys
    assert not camera.animation_data.nla_tracks
    rig = find_physics_rig(bpy.data.objects["Humanoid"])
    assert [track.name for track in rig.animation_data.nla_tracks] == ["a", "b"]
