"""Real rigs: the Rigify metarig, a generated Rigify rig, BVH imports (CMU in centimetres,
Mixamo, Unreal names), and a non-humanoid tail. Roles are checked bone by bone, then a 4 s
bake must not fall, must track, and must weigh what de Leva says."""

import math

import addon_utils
import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.bone_roles import role_summary
from active_ragdoll.addon.session import RagdollSession
from active_ragdoll.physics import plan_bodies
from active_ragdoll.physics.anthropometry import MASS_PERCENT
from active_ragdoll.physics.recognition import feature_availability, recognise
from blender_rigs import key_action, make_armature
from bvh_rigs import (FPS, SECONDS, cmu_skeleton, import_bvh, march_angles, mixamo_skeleton,
                      unreal_skeleton, write_bvh)
from humanoid_data import HUMANOID_BONES, make_skeleton

TOTAL_MASS_KG = 70.0
MAX_MEAN_JOINT_ERROR_RAD = 0.08
LIMB_KEYS = {"thigh": "hip", "shin": "knee", "foot": "ankle", "upper_arm": "shoulder",
             "forearm": "elbow"}


def _expected(table):
    """{bone: (role, side)} from {role-or-(role, side): [bones]} shorthand."""
    out = {}
    for key, bones in table.items():
        role, side = key if isinstance(key, tuple) else (key, "")
        for bone in bones:
            out[bone] = (role, side)
    return out


def _limb_table(pattern, roles=("clavicle", "upper_arm", "forearm", "hand", "thigh", "shin",
                                "foot", "toe")):
    """{(role, side): [bone]} for names like 'thigh.{S}' or '{Side}UpLeg'."""
    table = {}
    for side, word in (("L", "Left"), ("R", "Right")):
        for role in roles:
            if role in pattern:
                table[(role, side)] = [pattern[role].format(S=side, Side=word,
                                                             side=side.lower())]
    return table


def _assert_roles(obj, expected):
    """Every bone of ``expected`` ({bone: (role, side)}) got that role and side."""
    layout = RagdollSession(obj, bpy.context.scene, fps=24.0).layout
    names = layout.skeleton.names
    got = {bone: layout.bone_roles.role_of(names, bone)[:2] for bone in expected}
    wrong = {bone: role for bone, role in got.items() if role != expected[bone]}
    assert not wrong, f"wrong roles (got): {wrong}"


def _assert_bake(obj, scene, fps):
    """Bake SECONDS of motion; check falling, tracking and masses. Returns the report."""
    scene.render.fps, scene.render.fps_base = int(fps), 1.0
    obj.active_ragdoll.total_mass_kg = TOTAL_MASS_KG
    report = bake(obj, scene, 1, 1 + int(round(SECONDS * fps)))
    tracking = report["tracking"]
    print(f"{obj.name}: mean joint error {tracking['mean_joint_error_rad']:.4f} rad, max "
          f"{tracking['max_joint_error_rad']:.3f} rad, bake {report['timing_s']['total']:.2f} s")
    assert not report["fell"], f"fell at frame {report['fall_frame']}"
    assert report["tracking"]["mean_joint_error_rad"] < MAX_MEAN_JOINT_ERROR_RAD
    assert report["total_mass_kg"] == pytest.approx(TOTAL_MASS_KG)
    assert report["humanoid"]
    assert all(state["available"] for state in report["features"].values())
    layout = RagdollSession(obj, bpy.context.scene, fps=fps).layout
    for role, side in (("thigh", "L"), ("thigh", "R"), ("shin", "L"), ("pelvis", "")):
        mass = sum(m for m, r, s in zip(layout.masses_kg, layout.roles, layout.sides)
                   if r == role and s == side)
        assert mass / TOTAL_MASS_KG == pytest.approx(MASS_PERCENT[role] / 100.0, rel=1e-6)
    return report


def _march_keys(obj, bone_of_key, fps, step=2):
    """Key the march on ``obj``: rotations about the armature's X axis, in each bone's frame."""
    keys = {}
    frames = range(1, 2 + int(round(SECONDS * fps)), step)
    for key, bone_name in bone_of_key.items():
        axis = np.array(obj.data.bones[bone_name].matrix_local)[:3, :3].T @ [1.0, 0.0, 0.0]
        keys[bone_name] = []
        for frame in frames:
            angle = march_angles((frame - 1) / fps).get(key, 0.0)
            keys[bone_name].append((frame, (math.cos(angle / 2), *(axis * math.sin(angle / 2)))))
    for pose_bone in obj.pose.bones:
        pose_bone.rotation_mode = "QUATERNION"
    return key_action(obj, keys, name=f"{obj.name}_march")


def _metarig_expected():
    table = {"pelvis": ["spine"], "spine": ["spine.001", "spine.002"], "chest": ["spine.003"],
             "neck": ["spine.004", "spine.005"], "head": ["spine.006"],
             ("helper", "L"): ["pelvis.L", "breast.L", "heel.02.L"],
             ("helper", "R"): ["pelvis.R", "breast.R", "heel.02.R"],
             ("finger", "L"): ["palm.01.L", "f_index.01.L", "thumb.02.L"],
             "face": ["face", "nose", "jaw", "tongue"], ("face", "L"): ["forehead.L", "eye.L"]}
    table.update(_limb_table({"clavicle": "shoulder.{S}", "upper_arm": "upper_arm.{S}",
                              "forearm": "forearm.{S}", "hand": "hand.{S}",
                              "thigh": "thigh.{S}", "shin": "shin.{S}", "foot": "foot.{S}",
                              "toe": "toe.{S}"}))
    return _expected(table)


def test_rigify_metarig_from_nla_strip(rigify):
    bpy.ops.object.armature_human_metarig_add()
    obj = bpy.context.active_object
    assert len(obj.data.bones) > 150
    _assert_roles(obj, _metarig_expected())
    keys = {f"{motion}.{side}": f"{role}.{side}" for role, motion in LIMB_KEYS.items()
            for side in "LR"}
    action = _march_keys(obj, keys, 24.0)
    track = obj.animation_data.nla_tracks.new()
    strip = track.strips.new("march", 1, action)
    strip.action_slot = obj.animation_data.action_slot
    obj.animation_data.action = None
    report = _assert_bake(obj, rigify, 24.0)
    assert len(report["simulated_bones"]) == 23, "fingers and face copy the target"
    rig = bpy.data.objects[report["physics_rig"]]
    rigify.frame_set(8)
    baked = np.array(rig.pose.bones["shin.L"].matrix)[:3, 1]
    animated = np.array(obj.pose.bones["shin.L"].matrix)[:3, 1]
    assert np.degrees(np.arccos(np.clip(baked @ animated, -1, 1))) < 10.0
    assert np.degrees(np.arccos(animated @ np.array(obj.data.bones["shin.L"].matrix_local)[:3, 1])
                      ) > 20.0, "the NLA strip's march lifts the left knee at frame 8"


@pytest.mark.slow
def test_generated_rigify_rig_simulates_deform_bones(rigify):
    bpy.ops.object.armature_human_metarig_add()
    bpy.ops.pose.rigify_generate()
    rig = bpy.context.active_object
    assert rig.name == "rig" and len(rig.data.bones) > 600
    table = {"pelvis": ["DEF-spine"], "spine": ["DEF-spine.001", "DEF-spine.002"],
             "chest": ["DEF-spine.003"], "neck": ["DEF-spine.004", "DEF-spine.005"],
             "head": ["DEF-spine.006"], ("helper", "L"): ["DEF-pelvis.L", "DEF-breast.L"],
             ("finger", "L"): ["DEF-f_index.01.L"], ("face", "L"): ["DEF-forehead.L"],
             "control": ["root", "torso", "ORG-spine", "MCH-spine"],
             ("control", "L"): ["thigh_fk.L", "foot_ik.L", "ORG-thigh.L"]}
    for side in "LR":
        table.update({("clavicle", side): [f"DEF-shoulder.{side}"],
                      ("upper_arm", side): [f"DEF-upper_arm.{side}", f"DEF-upper_arm.{side}.001"],
                      ("forearm", side): [f"DEF-forearm.{side}", f"DEF-forearm.{side}.001"],
                      ("hand", side): [f"DEF-hand.{side}"],
                      ("thigh", side): [f"DEF-thigh.{side}", f"DEF-thigh.{side}.001"],
                      ("shin", side): [f"DEF-shin.{side}", f"DEF-shin.{side}.001"],
                      ("foot", side): [f"DEF-foot.{side}"], ("toe", side): [f"DEF-toe.{side}"]})
    _assert_roles(rig, _expected(table))

    # Step with the IK feet and swing the IK hands: the DEF bones follow through constraints.
    keys = {}
    frames = range(1, 2 + int(round(SECONDS * 24)), 2)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        foot, hand = [], []
        for frame in frames:
            angles = march_angles((frame - 1) / 24.0)
            lift = -angles[f"hip.{side}"] / math.radians(35.0)
            foot.append((frame, (0.0, -0.08 * lift, 0.12 * lift)))
            hand.append((frame, (0.0, 0.3 * angles[f"shoulder.{side}"], 0.0)))
        keys[f"foot_ik.{side}"] = foot
        keys[f"hand_ik.{side}"] = hand
    _key_locations(rig, keys)
    report = _assert_bake(rig, rigify, 24.0)
    simulated = report["simulated_bones"]
    assert all(name.startswith("DEF-") for name in simulated)
    assert simulated[0] == "DEF-spine", "the pelvis is the root body, not the 'root' bone"
    assert len(simulated) == 31


def _key_locations(obj, keys):
    """Key pose-bone locations given as armature-space offsets {bone: [(frame, xyz)]}."""
    action = bpy.data.actions.new(f"{obj.name}_steps")
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    bag = action.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    for bone, frames in keys.items():
        rotation = np.array(obj.data.bones[bone].matrix_local)[:3, :3]
        local = [(frame, rotation.T @ np.array(offset)) for frame, offset in frames]
        for axis in range(3):
            curve = bag.fcurves.new(f'pose.bones["{bone}"].location', index=axis)
            curve.keyframe_points.add(len(local))
            curve.keyframe_points.foreach_set("co", [v for f, o in local for v in (f, o[axis])])
            curve.update()
    obj.animation_data_create()
    obj.animation_data.action = action
    obj.animation_data.action_slot = slot


BVH_CASES = {
    # name: (skeleton, importer scale, object scale, object rotation about Z in degrees)
    "cmu_centimetres": (cmu_skeleton, 1.0, 0.01, 0.0),
    "mixamo": (mixamo_skeleton, 0.01, 1.0, 0.0),
    "unreal_rotated": (unreal_skeleton, 1.0, 0.01, 90.0),
}


def _bvh_expected(case):
    if case == "cmu_centimetres":
        pattern = {"clavicle": "{Side}Shoulder", "upper_arm": "{Side}Arm",
                   "forearm": "{Side}ForeArm", "hand": "{Side}Hand", "thigh": "{Side}UpLeg",
                   "shin": "{Side}Leg", "foot": "{Side}Foot", "toe": "{Side}ToeBase"}
        table = {"pelvis": ["Hips"], "spine": ["LowerBack", "Spine"], "chest": ["Spine1"],
                 "neck": ["Neck", "Neck1"], "head": ["Head"],
                 ("helper", "L"): ["LHipJoint"], ("helper", "R"): ["RHipJoint"],
                 ("finger", "L"): ["LeftFingerBase", "LThumb"]}
    elif case == "mixamo":
        pattern = {"clavicle": "mixamorig:{Side}Shoulder", "upper_arm": "mixamorig:{Side}Arm",
                   "forearm": "mixamorig:{Side}ForeArm", "hand": "mixamorig:{Side}Hand",
                   "thigh": "mixamorig:{Side}UpLeg", "shin": "mixamorig:{Side}Leg",
                   "foot": "mixamorig:{Side}Foot", "toe": "mixamorig:{Side}ToeBase"}
        table = {"pelvis": ["mixamorig:Hips"], "spine": ["mixamorig:Spine", "mixamorig:Spine1"],
                 "chest": ["mixamorig:Spine2"], "neck": ["mixamorig:Neck"],
                 "head": ["mixamorig:Head"], "end": ["mixamorig:HeadTop_End"],
                 ("end", "L"): ["mixamorig:LeftToe_End"],
                 ("finger", "R"): ["mixamorig:RightHandThumb1"]}
    else:
        pattern = {"clavicle": "clavicle_{side}", "upper_arm": "upperarm_{side}",
                   "forearm": "lowerarm_{side}", "hand": "hand_{side}", "thigh": "thigh_{side}",
                   "shin": "calf_{side}", "foot": "foot_{side}", "toe": "ball_{side}"}
        table = {"root": ["root"], "pelvis": ["pelvis"], "spine": ["spine_01", "spine_02"],
                 "chest": ["spine_03"], "neck": ["neck_01"], "head": ["head"],
                 "control": ["ik_foot_root"], ("control", "L"): ["ik_foot_l"],
                 ("helper", "L"): ["thigh_twist_01_l", "upperarm_twist_01_l"],
                 ("finger", "L"): ["index_01_l"]}
    table.update(_limb_table(pattern))
    return _expected(table)


def bvh_rig(case, folder):
    """The BVH of ``case`` marching in place for 4 s, imported with Blender's
    importer, scaled and turned as there; after its last frame it stands in its last pose."""
    skeleton, import_scale, object_scale, turn_deg = BVH_CASES[case]
    joints, ends = skeleton()
    path = folder / f"{case}.bvh"
    write_bvh(path, joints, ends)
    obj = import_bvh(path, import_scale)
    obj.scale = (object_scale,) * 3
    obj.rotation_euler = (0.0, 0.0, math.radians(turn_deg))
    bpy.context.view_layer.update()
    return obj


@pytest.mark.parametrize("case", list(BVH_CASES))
def test_bvh_import_builds_and_tracks(bvh_importer, tmp_path, case):
    obj = bvh_rig(case, tmp_path)
    _assert_roles(obj, _bvh_expected(case))
    report = _assert_bake(obj, bvh_importer, FPS)
    assert report["root_height_m"]["min"] > 0.85, "stands at full height, in metres"


def _tail_bones(count=10, length_m=0.1):
    return {f"tail.{i:03d}": (f"tail.{i - 1:03d}" if i else None, (0.0, length_m * i, 0.5),
                              (0.0, length_m * (i + 1), 0.5)) for i in range(count)}


def test_tail_builds_tracks_and_reports_humanoid_features_unavailable(empty_scene):
    obj = make_armature("Tail", bones=_tail_bones())
    keys = {}
    for index in range(1, 10):
        bone = f"tail.{index:03d}"
        keys[bone] = [(frame, (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))) for frame, a in
                      ((f, math.radians(8.0) * math.sin(2 * math.pi * (f - 1) / 24.0))
                       for f in range(1, 98, 2))]
    key_action(obj, keys)
    empty_scene.render.fps = 24
    report = bake(obj, empty_scene, 1, 97)
    assert not report["humanoid"] and report["bodies"] == 10
    assert report["tracking"]["mean_joint_error_rad"] < MAX_MEAN_JOINT_ERROR_RAD
    assert not report["fell"]
    for feature in ("load_posture", "foot_ik"):
        assert not report["features"][feature]["available"]
        assert "not available" in report["features"][feature]["reason"]
        assert "humanoid" in report["features"][feature]["reason"]
    layout = RagdollSession(obj, bpy.context.scene, fps=24.0).layout
    assert set(layout.roles) == {"generic"}
    assert np.allclose(layout.cone_rad, math.radians(90.0))
    summary = role_summary(obj)
    assert not summary.humanoid and summary.labels["tail.004"] == "generic"


# Blender-free checks of the recognition itself.

def _renamed(prefix):
    names = {name: f"{prefix}{index:02d}" for index, name in enumerate(HUMANOID_BONES)}
    return names, {names[name]: (names[parent] if parent else None, head, tail)
                   for name, (parent, head, tail) in HUMANOID_BONES.items()}


def test_topology_alone_finds_every_role():
    names, bones = _renamed("Knochen")
    reference = recognise(make_skeleton())
    renamed = recognise(make_skeleton(bones))
    assert renamed.humanoid
    for index, name in enumerate(HUMANOID_BONES):
        assert (renamed.roles[index], renamed.sides[index]) == (
            reference.roles[index], reference.sides[index]), name
    assert renamed.sources.count("topology") == len(HUMANOID_BONES)


def test_a_separate_root_bone_is_not_the_pelvis():
    bones = {"root": (None, (0, 0, 0), (0, 0, 0.95))}
    bones.update({name: ("root" if parent is None else parent, head, tail)
                  for name, (parent, head, tail) in HUMANOID_BONES.items()})
    layout = plan_bodies(make_skeleton(bones), TOTAL_MASS_KG)
    assert layout.names[0] == "hips" and "root" not in layout.names
    assert layout.bone_roles.roles[0] == "root"


def test_short_bones_merge_their_mass_into_the_parent_body():
    bones = dict(HUMANOID_BONES)
    bones["hand.L"] = ("forearm.L", (0.26, -0.02, 0.88), (0.26, -0.02, 0.875))
    layout = plan_bodies(make_skeleton(bones), TOTAL_MASS_KG)
    masses = dict(zip(layout.names, layout.masses_kg))
    assert "hand.L" not in masses
    share = (MASS_PERCENT["forearm"] + MASS_PERCENT["hand"]) / 100.0
    assert masses["forearm.L"] == pytest.approx(share * TOTAL_MASS_KG)
    assert masses["forearm.R"] == pytest.approx(MASS_PERCENT["forearm"] / 100 * TOTAL_MASS_KG)
    assert sum(masses.values()) == pytest.approx(TOTAL_MASS_KG)


def test_quadruped_is_generic_even_with_leg_names():
    bones = {"spine": (None, (0, 0.3, 0.6), (0, 0.0, 0.6)),
             "chest": ("spine", (0, 0.0, 0.6), (0, -0.3, 0.6)),
             "head": ("chest", (0, -0.3, 0.6), (0, -0.5, 0.7))}
    for side, x in (("L", 0.1), ("R", -0.1)):
        for end, anchor, y in (("thigh", "spine", 0.3), ("upper_arm", "chest", -0.3)):
            lower = "shin" if end == "thigh" else "forearm"
            bones[f"{end}.{side}"] = (anchor, (x, y, 0.6), (x, y, 0.3))
            bones[f"{lower}.{side}"] = (f"{end}.{side}", (x, y, 0.3), (x, y, 0.02))
    layout = plan_bodies(make_skeleton(bones, "Dog"), 20.0)
    assert not layout.humanoid and set(layout.roles) == {"generic"}
    assert not any(state["available"] for state in feature_availability(layout).values())


def test_overrides_win_and_none_removes_a_body():
    overrides = {"toe.L": "none", "chest": "spine"}
    layout = plan_bodies(make_skeleton(), TOTAL_MASS_KG, role_overrides=overrides)
    assert "toe.L" not in layout.names and "toe.R" in layout.names
    roles = dict(zip(layout.names, layout.roles))
    assert roles["chest"] == "spine"
    index = layout.skeleton.names.index("chest")
    assert layout.bone_roles.sources[index] == "override"


def test_role_override_property_saves_with_the_blend(empty_scene, tmp_path):
    obj = make_armature()
    assert role_summary(obj).labels["toe.L"] == "toe L"
    obj.pose.bones["toe.L"].active_ragdoll.role = "none"
    assert role_summary(obj).labels["toe.L"] == "none L"
    path = str(tmp_path / "roles.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Humanoid"]
    assert obj.pose.bones["toe.L"].active_ragdoll.role == "none"
    assert "toe.L" not in RagdollSession(obj, bpy.context.scene, fps=24.0).layout.names


def test_makehuman_names_with_split_limbs():
    """MakeHuman/MPFB default skeleton: 'root' is the hips, limbs are split in two bones."""
    bones = {"root": (None, (0, 0, 0.95), (0, 0, 1.05)),
             "spine05": ("root", (0, 0, 1.05), (0, 0, 1.15)),
             "spine04": ("spine05", (0, 0, 1.15), (0, 0, 1.25)),
             "spine01": ("spine04", (0, 0, 1.25), (0, 0, 1.45)),
             "neck01": ("spine01", (0, 0, 1.45), (0, 0, 1.55)),
             "head": ("neck01", (0, 0, 1.55), (0, 0, 1.75))}
    for side, x in (("L", 1.0), ("R", -1.0)):
        chain = [("pelvis", "root", (0, 0, 0.95), (0.09, 0, 0.92)),
                 ("upperleg01", None, (0.09, 0, 0.92), (0.09, 0, 0.71)),
                 ("upperleg02", None, (0.09, 0, 0.71), (0.09, 0, 0.50)),
                 ("lowerleg01", None, (0.09, 0, 0.50), (0.09, 0, 0.29)),
                 ("lowerleg02", None, (0.09, 0, 0.29), (0.09, 0, 0.085)),
                 ("foot", None, (0.09, 0, 0.085), (0.09, -0.13, 0.031)),
                 ("toe1-1", None, (0.09, -0.13, 0.031), (0.09, -0.20, 0.0245)),
                 ("clavicle", "spine01", (0.02, 0, 1.42), (0.12, 0, 1.42)),
                 ("shoulder01", None, (0.12, 0, 1.42), (0.18, 0, 1.42)),
                 ("upperarm01", None, (0.18, 0, 1.42), (0.205, 0, 1.275)),
                 ("upperarm02", None, (0.205, 0, 1.275), (0.23, 0, 1.13)),
                 ("lowerarm01", None, (0.23, 0, 1.13), (0.245, -0.01, 1.005)),
                 ("lowerarm02", None, (0.245, -0.01, 1.005), (0.26, -0.02, 0.88)),
                 ("wrist", None, (0.26, -0.02, 0.88), (0.27, -0.02, 0.80)),
                 ("finger3-1", None, (0.27, -0.02, 0.80), (0.27, -0.02, 0.75))]
        previous = None
        for name, parent, head, tail in chain:
            mirrored = [(h[0] * x, h[1], h[2]) for h in (head, tail)]
            bones[f"{name}.{side}"] = (parent or previous, *mirrored)
            previous = f"{name}.{side}"
    roles = recognise(make_skeleton(bones, "MakeHuman"))
    names = tuple(bones)
    expected = {"root": "pelvis", "spine05": "spine", "spine04": "spine", "spine01": "chest",
                "neck01": "neck", "head": "head", "pelvis.L": "helper", "upperleg02.R": "thigh",
                "lowerleg01.L": "shin", "foot.L": "foot", "toe1-1.R": "toe",
                "clavicle.L": "clavicle", "shoulder01.L": "clavicle", "upperarm02.R": "upper_arm",
                "lowerarm01.L": "forearm", "wrist.R": "hand", "finger3-1.L": "finger"}
    assert {bone: roles.role_of(names, bone)[0] for bone in expected} == expected
    layout = plan_bodies(make_skeleton(bones, "MakeHuman"), TOTAL_MASS_KG)
    thigh = sum(m for m, r, s in zip(layout.masses_kg, layout.roles, layout.sides)
                if r == "thigh" and s == "R")
    assert thigh == pytest.approx(MASS_PERCENT["thigh"] / 100 * TOTAL_MASS_KG)
    assert layout.names[0] == "root"
