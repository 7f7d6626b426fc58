"""Bake onto a control rig: the physics keyed on the controls, the deform bones following
through the rig's own constraints (a generated Rigify rig; Bake To overrides elsewhere)."""

import math

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.source_bake import TRACK, show_animation
from active_ragdoll.addon.summary import summary_line
from blender_rigs import action_keys as key_coordinates
from blender_rigs import scene_sharing_objects
from key_hashes import action_fingerprint
from test_bake_to_source import rotation_angle

END = 16
CHECKED = (1, 6, 11, 16)
MAX_POSITION_M = 0.01
MAX_ROTATION_RAD = 0.02
MECHANISM = ("DEF-", "MCH-", "ORG-")


def world_matrices(obj, scene, names, frames):
    """(F, m, 4, 4) world matrices of pose bones ``names``, evaluated at each frame."""
    result = []
    for frame in frames:
        scene.frame_set(frame)
        result.append([np.array(obj.matrix_world @ obj.pose.bones[name].matrix)
                       for name in names])
    return np.array(result)


def key_rotations(obj, keys, name):
    """An action keying quaternion rotations {bone: [(frame, (axis xyz in the bone's frame,
    degrees))]} on ``obj``, assigned as its active action."""
    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    bag = action.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    for bone, frames in keys.items():
        obj.pose.bones[bone].rotation_mode = "QUATERNION"
        values = []
        for frame, (axis, degrees) in frames:
            half = math.radians(degrees) / 2
            axis = np.array(axis) / np.linalg.norm(axis)
            values.append((frame, (math.cos(half), *(axis * math.sin(half)))))
        for index in range(4):
            curve = bag.fcurves.new(f'pose.bones["{bone}"].rotation_quaternion', index=index)
            curve.keyframe_points.add(len(values))
            curve.keyframe_points.foreach_set(
                "co", [v for frame, q in values for v in (frame, q[index])])
            curve.update()
    obj.animation_data_create()
    obj.animation_data.action = action
    obj.animation_data.action_slot = slot
    return action


def action_keys(action):
    """{data path} keyed by ``action`` (every layer, strip and slot)."""
    return {curve.data_path for layer in action.layers for strip in layer.strips
            for bag in strip.channelbags for curve in bag.fcurves}


@pytest.fixture
def generated_rig(rigify):
    """A Rigify rig generated from the human metarig, its arms in FK (swinging), its legs in
    IK (standing), the chest turning: an action on its controls, frames 1-16 at 24 fps."""
    bpy.ops.object.armature_human_metarig_add()
    bpy.ops.pose.rigify_generate()
    rig = bpy.context.active_object
    scene = rigify
    scene.render.fps, scene.render.fps_base = 24, 1.0
    for side in "LR":
        rig.pose.bones[f"upper_arm_parent.{side}"]["IK_FK"] = 1.0
    swing = [(1, ((1, 0, 0), 0.0)), (8, ((1, 0, 0), 35.0)), (16, ((1, 0, 0), -20.0))]
    bend = [(1, ((1, 0, 0), 10.0)), (16, ((1, 0, 0), 50.0))]
    action = key_rotations(rig, {"upper_arm_fk.L": swing, "upper_arm_fk.R": swing[::-1],
                                 "forearm_fk.L": bend, "chest": [(1, ((0, 1, 0), 0.0)),
                                                                 (16, ((0, 1, 0), 15.0))]},
                           "rig_controls")
    return rig, scene, action


@pytest.mark.slow
def test_rigify_bake_keys_the_controls_and_the_deform_bones_follow(generated_rig):
    """Every simulated DEF bone, through the rig's constraints, lands on the simulated pose
    (1 cm, 0.02 rad) that leaves the animation by more; only controls and IK/FK switches
    (at FK) are keyed; the source's actions are unchanged; a re-bake reads the animation."""
    rig, scene, action = generated_rig
    before = {a.name: action_fingerprint(a) for a in bpy.data.actions}
    deform = [bone.name for bone in rig.data.bones if bone.name.startswith("DEF-")]
    animated = world_matrices(rig, scene, deform, CHECKED)
    told = []
    report = bake(rig, scene, 1, END, progress=lambda fraction, text: told.append(
        (fraction, text)))
    controls = report["control_rig"]
    keying = [fraction for fraction, text in told if text == "keying the controls"]
    assert len(keying) == END and keying == sorted(keying) and keying[-1] == 1.0
    simulated = report["simulated_bones"]

    physics = world_matrices(bpy.data.objects["rig_ragdoll"], scene, simulated, CHECKED)
    shown = world_matrices(rig, scene, simulated, CHECKED)
    away = animated[:, [deform.index(name) for name in simulated]]
    assert np.linalg.norm(away[..., :3, 3] - physics[..., :3, 3], axis=-1).max() > \
        2 * MAX_POSITION_M, "the physics leaves the animation: matching it means something"
    assert rotation_angle(away, physics).max() > MAX_ROTATION_RAD
    moved = np.linalg.norm(shown[..., :3, 3] - physics[..., :3, 3], axis=-1)
    turned = rotation_angle(shown, physics)
    worst = np.unravel_index(np.argmax(moved), moved.shape)
    print(f"worst {moved.max() * 100:.3f} cm ({simulated[worst[1]]}, frame "
          f"{CHECKED[worst[0]]}), {turned.max():.4f} rad")
    assert moved.max() < MAX_POSITION_M
    assert turned.max() < MAX_ROTATION_RAD
    assert controls["max_position_error_m"] < MAX_POSITION_M
    assert controls["max_rotation_error_rad"] < MAX_ROTATION_RAD
    assert set(controls["bone_errors"]) == set(simulated)
    assert not [w for w in report["warnings"] if "from the physics pose" in w]

    track = rig.animation_data.nla_tracks[TRACK]
    keyed = action_keys(track.strips[0].action)
    bones = {path.split('"')[1] for path in keyed}
    assert not [bone for bone in bones if bone.startswith(MECHANISM)]
    for control in ("upper_arm_fk.L", "forearm_fk.L", "hand_fk.R", "thigh_fk.L", "shin_fk.R",
                    "foot_fk.L", "shoulder.L", "spine_fk", "spine_fk.001", "spine_fk.002",
                    "spine_fk.003",
                    "neck", "head"):
        assert f'pose.bones["{control}"].location' in keyed, control
    assert not bones & {"torso", "hips", "chest"}, "the FK spine carries the trunk"
    for limb in ("upper_arm_parent.L", "upper_arm_parent.R", "thigh_parent.L",
                 "thigh_parent.R"):
        path = f'pose.bones["{limb}"]["IK_FK"]'
        assert path in keyed, limb
        assert controls["switches"][f"{limb}[IK_FK]"] == 1.0
    assert not controls["unmatched"]
    assert f"on its {len(controls['controls'])} controls" in summary_line(report)

    after = {a.name: action_fingerprint(a) for a in bpy.data.actions}
    assert {name: after[name] for name in before} == before
    first = {key: co[1::2] for key, co in key_coordinates(track.strips[0].action).items()}
    bake(rig, scene, 1, END)
    again = {key: co[1::2] for key, co in key_coordinates(
        rig.animation_data.nla_tracks[TRACK].strips[0].action).items()}
    assert again.keys() == first.keys()
    assert max(np.abs(again[key] - first[key]).max() for key in first) < 1e-4, \
        "a re-bake reads the animation (legs in IK), not the first bake's keys"
    show_animation(rig)
    scene.frame_set(END)
    assert rig.pose.bones["thigh_parent.L"]["IK_FK"] == 0.0, "the animation's legs are IK"
    assert rig.pose.bones["upper_arm_parent.L"]["IK_FK"] == 1.0


def add_bone_like(obj, name, like, parent):
    """Add bone ``name`` to ``obj`` with the rest pose of bone ``like``, under ``parent``."""
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bones = obj.data.edit_bones
    bone = bones.new(name)
    bone.head, bone.tail, bone.roll = bones[like].head, bones[like].tail, bones[like].roll
    bone.parent = bones[parent]
    bpy.ops.object.mode_set(mode="OBJECT")


def test_bake_to_overrides_are_honoured_and_unmatched_bones_named(walk_scene):
    """The sample walker with a control for its left forearm (the forearm copies it), a hand
    turned by a constraint and a Bake To naming no bone: the forearm's physics goes onto its
    control, the other two are named in one warning and not keyed."""
    source = bpy.data.objects["Humanoid"]
    add_bone_like(source, "forearm_ctrl.L", "forearm.L", "upper_arm.L")
    bones = source.pose.bones
    bones["forearm_ctrl.L"].active_ragdoll.role = "none"
    copy = bones["forearm.L"].constraints.new("COPY_TRANSFORMS")
    copy.target, copy.subtarget = source, "forearm_ctrl.L"
    bones["forearm.L"].active_ragdoll.bake_to_bone = "forearm_ctrl.L"
    turn = bones["hand.L"].constraints.new("COPY_ROTATION")
    turn.target, turn.subtarget = source, "forearm_ctrl.L"
    bones["shin.R"].active_ragdoll.bake_to_bone = "no_such_bone"

    report = bake(source, walk_scene, 1, 30)
    unmatched = [w for w in report["warnings"] if "no control to bake to" in w]
    assert len(unmatched) == 1
    assert "hand.L" in unmatched[0] and "shin.R" in unmatched[0] and "no_such_bone" in unmatched[0]
    assert report["control_rig"]["unmatched"] == ["hand.L", "shin.R"]
    keyed = {path.split('"')[1] for path in
             action_keys(source.animation_data.nla_tracks[TRACK].strips[0].action)}
    assert "forearm_ctrl.L" in keyed and "thigh.L" in keyed
    assert not keyed & {"forearm.L", "hand.L", "shin.R"}

    rig = bpy.data.objects["Humanoid_ragdoll"]
    names = ["forearm.L", "upper_arm.L", "thigh.L"]
    shown, physics = (world_matrices(obj, walk_scene, names, (1, 15, 30)) for obj in (source, rig))
    assert np.abs(shown[..., :3, 3] - physics[..., :3, 3]).max() < 1e-4
    assert rotation_angle(shown, physics).max() < 1e-3
    assert report["control_rig"]["max_rotation_error_rad"] < 1e-3, "the foot under the " \
        "unkeyed shin.R is where the animation's shin puts it, turned as the physics"


def test_an_excluded_control_rig_is_solved_and_put_back(walk_scene):
    """An armature in a collection excluded from the view layer is not evaluated by
    Blender: the solve includes it as the bake's reading does, and puts it back."""
    source = bpy.data.objects["Humanoid"]
    source.pose.bones["thigh.L"].active_ragdoll.bake_to_bone = "thigh.L"
    collection = bpy.data.collections.new("Excluded")
    walk_scene.collection.children.link(collection)
    walk_scene.collection.objects.unlink(source)
    collection.objects.link(source)
    layer = bpy.context.view_layer.layer_collection.children["Excluded"]
    layer.exclude = True
    report = bake(source, walk_scene, 1, 20)
    assert layer.exclude and [c.name for c in source.users_collection] == ["Excluded"]
    assert report["control_rig"]["max_position_error_m"] < 1e-4
    assert report["control_rig"]["max_rotation_error_rad"] < 1e-3


def test_bake_to_and_skip_locked_save_with_the_blend(walk_scene, tmp_path):
    source = bpy.data.objects["Humanoid"]
    source.pose.bones["forearm.L"].active_ragdoll.bake_to_bone = "hand.L"
    source.active_ragdoll.skip_locked_channels = True
    path = str(tmp_path / "controls.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    source = bpy.data.objects["Humanoid"]
    assert source.pose.bones["forearm.L"].active_ragdoll.bake_to_bone == "hand.L"
    assert source.active_ragdoll.skip_locked_channels


def test_a_control_that_cannot_move_its_bone_is_reported(walk_scene):
    """Bake To naming a child (the right hand for the right forearm): the hand is solved for
    the forearm, which it cannot move, and is left far from its own physics pose; the
    warning says how far and names it."""
    source = bpy.data.objects["Humanoid"]
    source.pose.bones["forearm.R"].active_ragdoll.bake_to_bone = "hand.R"
    report = bake(source, walk_scene, 1, 40)
    controls = report["control_rig"]
    assert controls["followers"] == {"hand.R": "hand.R"}
    assert controls["bone_errors"]["hand.R"][1] > 0.02
    assert controls["bone_errors"]["thigh.L"][1] < 1e-4
    far = [w for w in report["warnings"] if "from the physics pose" in w]
    assert len(far) == 1 and "worst: hand.R" in far[0]


@pytest.mark.slow
def test_a_switch_that_cannot_reach_fk_is_named(generated_rig):
    """A right-leg IK/FK driver made constant: no value of its switch turns the IK off, and
    the warning names the switch."""
    rig, scene, _ = generated_rig
    driver = rig.animation_data.drivers.find(
        'pose.bones["ORG-thigh.R"].constraints["Copy Transforms.001"].influence')
    driver.modifiers.remove(driver.modifiers[0])
    driver.driver.type = "SCRIPTED"
    driver.driver.expression = "1.0"
    report = bake(rig, scene, 1, 4)
    stuck = [w for w in report["warnings"] if "IK/FK switches" in w]
    assert len(stuck) == 1 and "thigh_parent.R['IK_FK']" in stuck[0]
    assert "thigh_parent.L[IK_FK]" in report["control_rig"]["switches"]


@pytest.mark.slow
def test_a_control_rig_bake_of_a_scene_that_is_not_the_context_s(generated_rig):
    """The controls are solved through the given scene's view layer: the same keys as when
    that scene is the context's, while the context's scene shows another frame."""
    rig, scene, _ = generated_rig
    report = bake(rig, scene, 1, 8)
    expected = key_coordinates(bpy.data.actions[report["output_action"]])
    other = scene_sharing_objects(scene)
    scene.frame_set(12)
    assert bpy.context.scene is not other
    report = bake(rig, other, 1, 8)
    keys = key_coordinates(bpy.data.actions[report["output_action"]])
    assert keys.keys() == expected.keys()
    assert all(np.allclose(keys[key], expected[key], atol=1e-6) for key in expected)
    assert scene.frame_current == 12
