"""The get-up on real rigs: a generated Rigify rig and BVH imports (CMU names in centimetres,
Mixamo, Unreal names turned 90 degrees), knocked down by a heavy ball, fall, lie still, get
up through the built-in motions (no artist clip) and end standing. Measured on the baked
physics rig's bones, frame by frame."""


import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from bvh_rigs import FPS
from test_real_rigs import bvh_rig

TOTAL_MASS_KG = 70.0
BALL_MASS_KG, BALL_SPEED_MS = 10.0, 10.0
MAX_RISE_MS = 1.5
MAX_BODY_SPEED_MS = 8.0
STANDING_FRACTION = 0.9


def knocked_down(obj, scene, chest, fps, seconds=12.5, launch_s=1.0):
    """Bake ``obj`` (standing in its first pose) hit at the ``chest`` bone by a 10 kg ball at
    10 m/s, as ball_hit's heavy ball; returns (report, physics rig, per-frame simulated bone
    heads (F, n, 3) over the whole bake)."""
    scene.render.fps, scene.render.fps_base = int(fps), 1.0
    settings = obj.active_ragdoll
    settings.total_mass_kg = TOTAL_MASS_KG
    settings.bake_to = "PHYSICS"
    ball = settings.ball
    ball.enabled, ball.target_bone = True, chest
    ball.ball_mass_kg, ball.ball_speed_ms = BALL_MASS_KG, BALL_SPEED_MS
    ball.ball_launch_frame = 1 + int(round(launch_s * fps))
    report = bake(obj, scene, 1, 1 + int(round(seconds * fps)))
    rig = bpy.data.objects[report["physics_rig"]]
    frames = np.arange(report["frame_start"], report["frame_end"] + 1)
    bones = [rig.pose.bones[name] for name in report["simulated_bones"]]
    heads = []
    for frame in frames:
        scene.frame_set(int(frame))
        heads.append([np.array(rig.matrix_world @ bone.head) for bone in bones])
    return report, rig, np.array(heads)


def get_up_figures(report, heads):
    """{figure: value} of the report's get-up and the baked bones during it (the pelvis
    is the first simulated bone)."""
    fps = float(report["fps"])
    first = report["frame_start"]
    figures = {"fell": report["fell"], "fall_frame": report["fall_frame"],
               "lowest_pelvis_m": float(heads[:, 0, 2].min()),
               "standing_pelvis_m": report["root_rest_height_m"],
               "end_pelvis_m": float(heads[-1, 0, 2]), "events": report["get_up"]}
    if report["get_up"]:
        event = report["get_up"][0]
        end = event["standing_frame"] or report["frame_end"]
        span = heads[event["start_frame"] - 1 - first:end - first + 1]
        figures["max_rise_ms"] = float((np.diff(span[:, 0, 2]) * fps).max())
        figures["max_body_speed_ms"] = float(
            (np.linalg.norm(np.diff(span, axis=0), axis=-1) * fps).max())
    return figures


def assert_gets_up(report, heads):
    figures = get_up_figures(report, heads)
    print(figures)
    standing = report["root_rest_height_m"]
    assert report["fell"] and figures["lowest_pelvis_m"] < 0.3 * standing, "it fell"
    (event,) = report["get_up"]
    assert event["source"] == "built-in" and not event["failed"]
    assert event["rest_frame"] is not None, "it lay still"
    assert event["standing_frame"] is not None, "it stood up"
    assert figures["max_rise_ms"] <= MAX_RISE_MS, "the pelvis never rises faster than 1.5 m/s"
    assert figures["max_body_speed_ms"] <= MAX_BODY_SPEED_MS, "no body part faster than 8 m/s"
    tail = heads[-int(round(report["fps"])):, 0, 2]
    assert tail.min() >= STANDING_FRACTION * standing, "and ends standing"
    return figures


def generated_rigify_rig():
    """A generated Rigify rig (its DEF bones simulated), standing in its rest pose."""
    bpy.ops.object.armature_human_metarig_add()
    bpy.ops.pose.rigify_generate()
    rig = bpy.context.active_object
    assert rig.name == "rig"
    return rig


@pytest.mark.slow
def test_a_generated_rigify_rig_knocked_down_gets_up_and_stands(rigify):
    """Measured: the ball thrown at frame 25 breaks its balance at frame 29; at rest on its
    back from frame 53, it gets up from frame 72 and stands at frame 146 (3.9 s from rest);
    the pelvis rises at most 1.41 m/s, no body faster than 4.6 m/s. Without the leg pull its
    pelvis rose at 1.53 m/s in the turn from sitting onto hands and knees (the hips came off
    the floor onto the knees with the trunk still upright before it tipped onto its hands);
    the test humanoid's peak there is 1.34 m/s."""
    rig = generated_rigify_rig()
    report, _, heads = knocked_down(rig, rigify, "DEF-spine.003", 24.0)
    assert report["simulated_bones"][0] == "DEF-spine"
    assert_gets_up(report, heads)


# case: (chest bone the ball is aimed at, marks). The CMU chest (Spine1) has no length:
# its body is Spine's.
BVH_GET_UPS = {
    "cmu_centimetres": ("Spine", ()),
    "mixamo": ("mixamorig:Spine2", ()),
    "unreal_rotated": ("spine_03", ()),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", [pytest.param(case, marks=marks)
                                  for case, (_, marks) in BVH_GET_UPS.items()])
def test_a_bvh_rig_knocked_down_gets_up_and_stands(bvh_importer, tmp_path, case):
    """Measured (30 fps; the ball thrown at frame 31 breaks the balance at frame 36), each
    getting up from its back with the pin's force at 0.23-0.24 of the weight on average:
    cmu_centimetres at rest from frame 122, up from 144, standing at 237 (3.8 s from rest),
    the pelvis rising at most 1.49 m/s, no body faster than 3.8 m/s; mixamo at rest from
    103, up from 125, standing at 218, 1.38 m/s and 3.7 m/s; unreal_rotated (its thighs
    measured to the mean of two children's heads, 0.315 m instead of 0.42) at rest from 123,
    up from 145, standing at 238, 1.40 m/s and 3.2 m/s."""
    obj = bvh_rig(case, tmp_path)
    report, _, heads = knocked_down(obj, bvh_importer, BVH_GET_UPS[case][0], FPS)
    assert_gets_up(report, heads)


def test_the_fallen_report_of_a_cmu_rig_says_it_lies_on_its_back(bvh_importer, tmp_path):
    obj = bvh_rig("cmu_centimetres", tmp_path)
    report, _, _ = knocked_down(obj, bvh_importer, "Spine", FPS, seconds=6.0)
    assert report["get_up"][0]["lying"] == "back"
    assert report["fallen"]["lying"] == "back", (
        "its chest (Spine1) has no length and is merged: the trunk is the spine body farthest "
        "from the pelvis, not LowerBack, which starts at the pelvis itself")


@pytest.mark.slow
def test_a_bvh_rig_recovers_only_once_it_stands_again(bvh_importer, tmp_path):
    """Lying straight, a rig whose animation ends in a near-rest pose matches its joints
    within 0.1 rad; it has not recovered until it stands."""
    obj = bvh_rig("mixamo", tmp_path)
    report, _, _ = knocked_down(obj, bvh_importer, "mixamorig:Spine2", FPS)
    (event,) = report["get_up"]
    assert report["recovered_frame"] is not None
    assert report["recovered_frame"] >= event["standing_frame"]
