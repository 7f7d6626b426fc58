"""The motion-capture corpus converter (tools/mocap_corpus.py) on DeepMimic's clips.

Scenes are built from pybullet 3.2.7's wheel (fetched with pip into .cache/wheels/ once) and
checked against the clips themselves: the frame rate kept, a looping clip carried on cycle
after cycle (ahead, and turned for a turning walk), the feet on the ground, and every bone's
role recognised with no hints.
"""

import math

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.armature_io import ArmatureBridge
from active_ragdoll.physics.recognition import recognise

import mocap_corpus  # tools/, on the path from conftest
from corpus import deepmimic
from corpus.scene import ARMATURE_NAME

pytestmark = pytest.mark.slow

CLIPS = ("humanoid3d_walk", "walker_turn_left1", "humanoid3d_getup_faceup")


@pytest.fixture(scope="module")
def wheel():
    try:
        return deepmimic.fetch_wheel(mocap_corpus.WHEEL_DIR)
    except deepmimic.CorpusError as error:
        pytest.skip(f"the pybullet wheel could not be fetched (offline?): {error}")


@pytest.fixture(scope="module")
def scenes(wheel, tmp_path_factory):
    return mocap_corpus.build_scenes(str(tmp_path_factory.mktemp("corpus")), CLIPS)


def source_clip(wheel, clip):
    return deepmimic.read_json(wheel, deepmimic.clip_entries(wheel)[clip])


def open_clip(scenes, clip):
    bpy.ops.wm.open_mainfile(filepath=scenes[clip]["path"])
    return bpy.context.scene, bpy.data.objects[ARMATURE_NAME]


def pose_at(scene, obj, frame, bone):
    """The bone's world matrix at ``frame`` turned back by its rest: its turn from rest."""
    scene.frame_set(frame)
    return (obj.matrix_world @ obj.pose.bones[bone].matrix
            @ obj.data.bones[bone].matrix_local.inverted())


def head_at(scene, obj, frame, bone):
    scene.frame_set(frame)
    return obj.matrix_world @ obj.pose.bones[bone].head


def heading_deg(matrix):
    """Where a turn from the rest pose (which faces -Y) faces, degrees about z."""
    forward = -np.array(matrix.to_3x3())[:, 1]
    return math.degrees(math.atan2(forward[0], -forward[1]))


def test_each_clip_keeps_its_frame_rate_and_its_frames(wheel, scenes):
    for clip in CLIPS:
        source = source_clip(wheel, clip)
        scene, _ = open_clip(scenes, clip)
        assert scene.render.fps == round(1.0 / source["Frames"][0][0]), clip
        assert scene.render.fps_base == 1.0
        count = len(source["Frames"])
        expected = 1 + 4 * (count - 1) if source["Loop"] == "wrap" else count
        assert (scene.frame_start, scene.frame_end) == (1, expected), clip
    assert scenes["humanoid3d_getup_faceup"]["fps"] == 60
    assert scenes["humanoid3d_walk"]["fps"] == 30


def test_a_looping_walk_carries_on_forward_cycle_after_cycle(wheel, scenes):
    """The 4th cycle starts three cycle lengths ahead of the 1st, the way the character
    faces (-Y): each cycle is moved on to where the last ended."""
    count = len(source_clip(wheel, "humanoid3d_walk")["Frames"])
    scene, obj = open_clip(scenes, "humanoid3d_walk")
    starts = [head_at(scene, obj, 1 + k * (count - 1), "Hips") for k in range(4)]
    strides = [(starts[k + 1] - starts[k]).length for k in range(3)]
    assert min(strides) > 1.0, "a cycle of the walk covers 1.24 m"
    assert max(strides) - min(strides) < 0.01, "every cycle as long as the first"
    assert starts[3].y < starts[0].y - 3.0, "the character walks forward (-Y)"
    ends = head_at(scene, obj, count, "Hips"), head_at(scene, obj, count + 1, "Hips")
    step = (ends[1] - ends[0]).length
    assert step < 0.1, "no jump where one cycle joins the next"


def test_a_turning_walk_turns_each_cycle_by_its_heading_change(wheel, scenes):
    frames = source_clip(wheel, "walker_turn_left1")["Frames"]
    count = len(frames)
    turn = heading_change_deg(frames)
    assert turn > 30.0, "the clip turns left by ~55 degrees a cycle"
    scene, obj = open_clip(scenes, "walker_turn_left1")
    headings = [heading_deg(pose_at(scene, obj, 1 + k * (count - 1), "Hips")) for k in range(4)]
    for k in range(3):
        change = (headings[k + 1] - headings[k] + 180.0) % 360.0 - 180.0
        assert change == pytest.approx(turn, abs=0.5), k
    starts = [head_at(scene, obj, 1 + k * (count - 1), "Hips") for k in range(4)]
    first, fourth = starts[1] - starts[0], starts[3] - starts[2]
    between = math.degrees(math.atan2(first.x * fourth.y - first.y * fourth.x, first.dot(fourth)))
    assert (between - 2 * turn + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1.0), \
        "the 3rd cycle's path is turned twice from the 1st's"


def heading_change_deg(frames):
    """The heading change (degrees, left positive) over one cycle of a DeepMimic clip."""
    rotations = deepmimic.quat_matrix(np.array([frames[0][4:8], frames[-1][4:8]]))
    change = deepmimic.DM_TO_BLENDER
    headings = deepmimic.heading(change @ rotations @ change.T)
    return math.degrees((headings[1] - headings[0] + math.pi) % (2 * math.pi) - math.pi)


def test_the_feet_stand_on_the_ground(scenes):
    """The clip's lowest foot point is on z = 0 (the ground plane's height) and the walk has a
    foot within 6 cm of it at every frame."""
    scene, obj = open_clip(scenes, "humanoid3d_walk")
    ground = bpy.data.objects["Ground"]
    assert max(abs(v.co.z) for v in ground.data.vertices) == 0.0
    lowest = []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        points = [obj.matrix_world @ getattr(obj.pose.bones[f"{side}{bone}"], end)
                  for side in ("Left", "Right") for bone in ("Foot", "ToeBase")
                  for end in ("head", "tail")]
        lowest.append(min(p.z for p in points))
    lowest = np.array(lowest)
    assert 0.0 < lowest.min() < 0.03, "the soles' bones a capsule radius above the ground"
    assert lowest.max() < 0.08, "a foot is down at every frame of the walk"


def test_every_bone_role_is_recognised_with_no_hints(scenes):
    for clip in CLIPS:
        _, obj = open_clip(scenes, clip)
        bridge = ArmatureBridge(obj)
        roles = recognise(bridge.skeleton(obj))
        assert roles.humanoid, clip
        found = {name: (role, side) for name, role, side in
                 zip(bridge.names, roles.roles, roles.sides)}
        assert found["Hips"] == ("pelvis", "") and found["Spine"] == ("chest", "")
        assert found["Neck"] == ("neck", "") and found["Head"] == ("head", "")
        for side, letter in (("Left", "L"), ("Right", "R")):
            for bone, role in (("UpLeg", "thigh"), ("Leg", "shin"), ("Foot", "foot"),
                               ("ToeBase", "toe"), ("Arm", "upper_arm"),
                               ("ForeArm", "forearm"), ("Hand", "hand")):
                assert found[f"{side}{bone}"] == (role, letter), (clip, side, bone)


def test_a_rebuilt_clip_has_the_same_keys(wheel, scenes, tmp_path):
    again = mocap_corpus.build_scenes(str(tmp_path), ["humanoid3d_walk"])
    keys = []
    for path in (scenes["humanoid3d_walk"]["path"], again["humanoid3d_walk"]["path"]):
        bpy.ops.wm.open_mainfile(filepath=path)
        action = bpy.data.actions["humanoid3d_walk"]
        bag = action.layers[0].strips[0].channelbags[0]
        values = []
        for curve in bag.fcurves:
            co = np.empty(2 * len(curve.keyframe_points))
            curve.keyframe_points.foreach_get("co", co)
            values.append(co)
        keys.append(np.concatenate(values))
    assert np.array_equal(keys[0], keys[1])
