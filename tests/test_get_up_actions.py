"""The artist's own get-up actions: assigned in the Balance panel (saved with the .blend) as
Get Up From Back / From Front, sampled without touching the armature or its actions, used by
the bake; an action for another rig is refused, naming the bones it lacks."""

import json
import os

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.session import RagdollSession
from active_ragdoll.addon.balance.get_up_io import sample_get_up_action
from active_ragdoll.addon.balance.io import balance_settings
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.balance.get_up_motions import GET_UP_MOTIONS, GetUpPoser
from active_ragdoll.physics.transforms import make_sign_continuous, quat_from_matrix
from blender_rigs import action_keys
from conftest import REPO
from test_cli import run_cli

BALL_HIT = os.path.join(REPO, "sample_scenes", "ball_hit.blend")
FPS = 24


def keyed_action(name, slot_name, curves):
    """A new layered action (not assigned to anything) keyed from
    {(data path, index): [(frame, value), ...]}."""
    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type="OBJECT", name=slot_name)
    bag = action.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    for (path, index), keys in curves.items():
        curve = bag.fcurves.new(path, index=index)
        curve.keyframe_points.add(len(keys))
        curve.keyframe_points.foreach_set("co", [v for key in keys for v in key])
        curve.update()
    return action


def built_in_get_up_action(source, scene, motion="back", name="ArtistGetUpBack"):
    """The built-in get-up ``motion`` keyed on ``source``'s bones as an artist would key it:
    one key per key pose (rotation and location of every bone, from the pose the ragdoll's
    bodies take), at the motion's times."""
    session = RagdollSession(source, scene)
    layout, bridge = session.layout, session.bridge
    poser = GetUpPoser(layout, layout.radii_m)
    rest = np.tile(bridge.rest_armature, (1, 1, 1, 1))
    matrix = np.array(source.matrix_world)
    times, quaternions, locations = [], [], []
    for time_s, key, turn in GET_UP_MOTIONS[motion]:
        cosine, sine = np.cos(turn), np.sin(turn)
        frame = np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])
        bodies = poser.pose(key, frame, 0.0, (0.0, 0.0))[None]
        basis = bridge.compose_basis(rest, layout.bones, bodies, matrix)[0]
        times.append(1.0 + round(time_s * FPS))
        quaternions.append(quat_from_matrix(basis[:, :3, :3]))
        locations.append(basis[:, :3, 3])
    quaternions = make_sign_continuous(np.array(quaternions))
    curves = {}
    for bone, bone_name in enumerate(bridge.names):
        path = f'pose.bones["{bone_name}"]'
        for index in range(4):
            curves[(f"{path}.rotation_quaternion", index)] = [
                (at, float(q[bone, index])) for at, q in zip(times, quaternions)]
        for index in range(3):
            curves[(f"{path}.location", index)] = [
                (at, float(loc[bone, index])) for at, loc in zip(times, locations)]
    return keyed_action(name, source.name, curves)


def other_rig_action(name="OtherRigGetUp"):
    """A get-up keyed on bones of another rig (Mixamo names), and one of this rig's."""
    curves = {}
    for bone in ("mixamorig:Hips", "mixamorig:Spine", "mixamorig:LeftUpLeg",
                 "mixamorig:RightUpLeg", "mixamorig:LeftLeg", "mixamorig:RightLeg", "hips"):
        for index in range(4):
            curves[(f'pose.bones["{bone}"].rotation_quaternion', index)] = [
                (1.0, 1.0 if index == 0 else 0.0), (24.0, 0.9 if index == 0 else 0.1)]
    return keyed_action(name, "Humanoid", curves)


def animation_state(source):
    """What of the armature a sampling could change: its action, NLA, channels, matrix."""
    animation = source.animation_data
    channels = np.array([list(pb.location) + list(pb.rotation_quaternion) + list(pb.scale)
                         for pb in source.pose.bones])
    return {"action": animation.action, "slot": animation.action_slot,
            "tracks": [(track.name, [(strip.action.name, strip.frame_start)
                                     for strip in track.strips])
                       for track in animation.nla_tracks],
            "channels": channels, "matrix": np.array(source.matrix_world)}


def data_counts():
    """{bpy.data collection: how many it holds}, for every kind of data."""
    return {prop.identifier: len(getattr(bpy.data, prop.identifier))
            for prop in bpy.data.bl_rna.properties if prop.type == "COLLECTION"}


@pytest.fixture
def ball_hit():
    bpy.ops.wm.open_mainfile(filepath=BALL_HIT)
    return bpy.data.objects["Humanoid"], bpy.context.scene


def test_sampling_reads_the_action_as_the_armature_plays_it_and_touches_nothing(ball_hit):
    source, scene = ball_hit
    scene.frame_set(37)
    action = built_in_get_up_action(source, scene)
    session = RagdollSession(source, scene)
    counts, state, keys = data_counts(), animation_state(source), action_keys(action)
    users, slots = action.users, [(s.identifier, s.target_id_type) for s in action.slots]
    clip = sample_get_up_action(action, source, session.bridge, FPS)
    first, last = action.frame_range
    frames = int(round(last - first)) + 1
    assert clip.name == "ArtistGetUpBack" and clip.bone_world.shape == (frames, 21, 4, 4)
    assert frames == int(round(GET_UP_MOTIONS["back"][-1][0] * FPS)) + 1
    assert data_counts() == counts, "no temporary object or scene is left behind"
    assert scene.frame_current == 37 and action.users == users
    assert [(s.identifier, s.target_id_type) for s in action.slots] == slots
    after = animation_state(source)
    assert [after[name] for name in ("action", "slot", "tracks")] == [
        state[name] for name in ("action", "slot", "tracks")]
    assert np.array_equal(after["channels"], state["channels"])
    assert np.array_equal(after["matrix"], state["matrix"])
    assert all(np.array_equal(value, action_keys(action)[path]) for path, value in keys.items())
    # The same frames, played on the armature itself (its walk muted, its channels at rest).
    animation = source.animation_data
    animation.action, animation.action_slot = action, action.slots[0]
    for track in animation.nla_tracks:
        track.mute = True
    for pose_bone in source.pose.bones:
        pose_bone.location, pose_bone.rotation_quaternion = (0, 0, 0), (1, 0, 0, 0)
    played = []
    for frame in range(int(first), int(first) + frames):
        scene.frame_set(frame)
        evaluated = source.evaluated_get(bpy.context.evaluated_depsgraph_get())
        played.append(session.bridge.world_frames(np.array(evaluated.matrix_world),
                                                  session.bridge.pose_matrices(evaluated)))
    assert np.abs(np.array(played) - clip.bone_world).max() < 1e-5
    pelvis = clip.bone_world[:, 0, 2, 3]
    assert pelvis[0] < 0.2 and pelvis[-1] > 0.9, "the action lies, then stands"


def test_an_artists_get_up_from_the_back_is_used_by_the_heavy_ball_bake(ball_hit):
    source, scene = ball_hit
    action = built_in_get_up_action(source, scene)
    keys, state = action_keys(action), animation_state(source)
    source.active_ragdoll.balance.get_up_back_action = action
    source.active_ragdoll.bake_to = "PHYSICS"
    source.active_ragdoll.ball.ball_mass_kg, source.active_ragdoll.ball.ball_speed_ms = 10.0, 10.0
    report = bake(source, scene, 1, 300)
    (event,) = report["get_up"]
    assert event["lying"] == "back" and event["source"] == "ArtistGetUpBack"
    assert event["standing_frame"] is not None and not event["failed"]
    assert not any("get-up" in warning for warning in report["warnings"])
    assert action_keys(action).keys() == keys.keys()
    assert all(np.array_equal(value, action_keys(action)[path]) for path, value in keys.items())
    after = animation_state(source)
    assert after["action"] is None and after["tracks"] == state["tracks"]
    assert np.array_equal(after["channels"], state["channels"])
    assert source.active_ragdoll.balance.get_up_back_action == action


def test_the_get_up_actions_are_saved_with_the_blend(ball_hit, tmp_path):
    source, scene = ball_hit
    back = built_in_get_up_action(source, scene)
    front = built_in_get_up_action(source, scene, "front", "ArtistGetUpFront")
    world = source.active_ragdoll.balance
    world.get_up_back_action, world.get_up_front_action = back, front
    path = str(tmp_path / "get_up.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    world = bpy.data.objects["Humanoid"].active_ragdoll.balance
    assert world.get_up_back_action.name == "ArtistGetUpBack"
    assert world.get_up_front_action.name == "ArtistGetUpFront"
    assert len(action_keys(world.get_up_front_action)) == 21 * 7


def test_an_action_for_another_rig_is_refused_naming_the_missing_bones(ball_hit):
    source, scene = ball_hit
    world = source.active_ragdoll.balance
    world.get_up_front_action = other_rig_action()
    with pytest.raises(RagdollError) as refused:
        bake(source, scene, 1, 10)
    message = str(refused.value)
    assert "Get Up From Front action 'OtherRigGetUp'" in message
    # Six missing (hips is the armature's own), the first five by name.
    assert ("6 bones the armature does not have (mixamorig:Hips, mixamorig:LeftLeg, "
            "mixamorig:LeftUpLeg, mixamorig:RightLeg, mixamorig:RightUpLeg and 1 more)") in message
    world.get_up_front_action = None
    world.get_up_back_action = keyed_action("ObjectOnly", "Humanoid", {
        ("location", 2): [(1.0, 0.0), (24.0, 1.0)]})
    with pytest.raises(RagdollError, match="Get Up From Back .* animates none of"):
        balance_settings(source, RagdollSession(source, scene).bridge, FPS)
    world.get_up = False
    assert balance_settings(source, None, FPS).get_up.back_clip is None, \
        "not read while the get-up is off"


def test_live_preview_gets_up_with_the_action_and_rebuilds_when_it_changes(ball_hit):
    from active_ragdoll.addon import live

    source, scene = ball_hit
    world = source.active_ragdoll.balance
    world.get_up_back_action = built_in_get_up_action(source, scene)
    scene.frame_set(1)
    assert bpy.ops.ragdoll.live(armature=source.name) == {"FINISHED"}
    counts = data_counts()
    for frame in range(2, 6):
        scene.frame_set(frame)
    session = live.live_session(source.name)
    assert session.specs["balance"].get_up.back_clip.name == "ArtistGetUpBack"
    assert data_counts() == counts and scene.frame_current == 5
    world.get_up_back_action = None
    scene.frame_set(6)
    rebuilt = live.live_session(source.name)
    assert rebuilt is not session and rebuilt.specs["balance"].get_up.back_clip is None
    source.active_ragdoll.live = False


@pytest.fixture
def scene_with_actions(ball_hit, tmp_path):
    """ball_hit saved with a get-up action and another rig's action (kept by fake users)."""
    source, scene = ball_hit
    for action in (built_in_get_up_action(source, scene), other_rig_action()):
        action.use_fake_user = True
    path = str(tmp_path / "actions.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    return path


@pytest.mark.slow
def test_the_command_line_assigns_a_get_up_action_for_the_bake(scene_with_actions, tmp_path):
    out, report_path = tmp_path / "baked.blend", tmp_path / "report.json"
    result = run_cli("bake", scene_with_actions, "--end", "300", "--bake-to", "physics",
                     "--set", "ball_mass_kg=10", "--set", "ball_speed_ms=10",
                     "--get-up-back", "ArtistGetUpBack", "--out", str(out),
                     "--report", str(report_path))
    assert result.returncode == 0, result.stderr
    (event,) = json.loads(report_path.read_text())["get_up"]
    assert event["source"] == "ArtistGetUpBack"
    bpy.ops.wm.open_mainfile(filepath=str(out))
    world = bpy.data.objects["Humanoid"].active_ragdoll.balance
    assert world.get_up_back_action.name == "ArtistGetUpBack", "written into the baked file"
    assert world.get_up_front_action is None


@pytest.mark.slow
def test_the_command_line_refuses_another_rigs_action_and_an_unknown_name(scene_with_actions,
                                                                          tmp_path):
    out = tmp_path / "baked.blend"
    refused = run_cli("bake", scene_with_actions, "--end", "10", "--get-up-front",
                      "OtherRigGetUp", "--out", str(out))
    assert refused.returncode == 1
    lines = refused.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and "mixamorig:Hips" in lines[-1]
    assert sum(line.startswith("error:") for line in lines) == 1
    unknown = run_cli("bake", scene_with_actions, "--end", "10", "--get-up-back", "Cartwheel",
                      "--out", str(out))
    assert unknown.returncode == 2
    assert "no action named 'Cartwheel'" in unknown.stderr
    assert "ArtistGetUpBack" in unknown.stderr and "Walk" in unknown.stderr
    assert not out.exists()
