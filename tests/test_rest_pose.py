"""Any rest pose (issue 17): the ragdoll is built in a standing neutral pose, with bodies along
the chains, so rigs whose bones' local axes are turned at random, whose rest pose lies on its
back or is a tangle of bones along their parent's X axis give the same roles, bodies, masses
and bake as the same motion on a rig that rests standing."""

import json
import math
from dataclasses import replace

import bpy
import mathutils
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.session import RagdollSession
from active_ragdoll.physics.neutral_pose import CHAIN_MAX_ANGLE_DEG, chain_frames, stand_up
from active_ragdoll.physics.recognition import recognise
from active_ragdoll.addon.neutral_io import keys_are_the_pose, neutral_pose
from blender_rigs import action_keys, key_action, make_armature
from bvh_rigs import FPS, import_bvh, mixamo_skeleton, write_bvh
from humanoid_data import HUMANOID_BONES, make_skeleton
from test_panels import _context, _labels, _select, draw_panels
from rest_pose_rigs import (along_parent_x_rest, lying_rest, rig_with_rest, rotated_rest,
                            rotation, sampled_poses, world_bone_frames)

FRAMES = np.arange(1, 121)
BVH_FRAMES = np.arange(1, 49)  # 1.6 s of the march: a step of each leg
MAX_POSITION_M = 0.01
MAX_ANGLE_RAD = 0.02
CASES = 5  # random cases per kind of rest pose


def _angle(a, b):
    """(...,) rotation angle (rad) between the rotation parts of matrices a and b (..., 4, 4)."""
    relative = np.swapaxes(a[..., :3, :3], -1, -2) @ b[..., :3, :3]
    return np.arccos(np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))


def _baked(obj, scene, frames=FRAMES):
    """(report, (F, n, 4, 4) world frames of the physics rig's bones at ``frames``), baked
    with the default settings onto the physics rig only (the armature keeps its animation)."""
    obj.active_ragdoll.bake_to = "PHYSICS"
    report = bake(obj, scene, int(frames[0]), int(frames[-1]))
    _, world = world_bone_frames(bpy.data.objects[report["physics_rig"]], scene, frames)
    return report, world


def _structure(obj):
    """(roles and sides per bone name, body names, masses (nb,)) of the armature's ragdoll."""
    layout = RagdollSession(obj, bpy.context.scene, fps=24.0).layout
    roles = layout.bone_roles
    named = dict(zip(layout.skeleton.names, zip(roles.roles, roles.sides)))
    return named, layout.names, np.asarray(layout.masses_kg)


def test_bodies_follow_the_chain_whatever_way_the_bone_points():
    assert chain_frames(make_skeleton())[1] is None, "a standing humanoid keeps its frames"
    bones = dict(HUMANOID_BONES)
    parent, head, tail = bones["shin.L"]
    bones["shin.L"] = (parent, head, tuple(np.add(head, (0.3, 0.0, 0.2))))
    wrist = np.array(bones["hand.L"][1])
    bones["palm.L"] = ("hand.L", tuple(wrist + (0.0, -0.04, 0.0)),
                       tuple(wrist + (0.0, -0.04, -0.08)))
    skeleton, offsets = chain_frames(make_skeleton(bones))
    shin, foot = skeleton.names.index("shin.L"), skeleton.names.index("foot.L")
    span = skeleton.rest_world[foot, :3, 3] - skeleton.rest_world[shin, :3, 3]
    assert skeleton.lengths_m[shin] == pytest.approx(np.linalg.norm(span))
    np.testing.assert_allclose(skeleton.rest_world[shin, :3, 1], span / np.linalg.norm(span),
                               atol=1e-12)
    original = make_skeleton(bones).rest_world[shin, :3, :3]
    np.testing.assert_allclose(original @ offsets[shin], skeleton.rest_world[shin, :3, :3],
                               atol=1e-12)
    turned = [i for i in range(len(offsets)) if not np.allclose(offsets[i], np.eye(3))]
    assert turned == [shin], "a hand whose palm bones start at the wrist keeps its frame"


def test_body_axes_and_lengths_do_not_depend_on_the_bones_local_axes():
    """A property test: each bone with children turned at random about its head (its tail
    moves; its children's heads do not) gives every body the same axis and length."""
    skeleton = make_skeleton()
    expected, _ = chain_frames(skeleton)
    has_children = np.isin(np.arange(len(skeleton.names)), skeleton.parents)
    rng = np.random.default_rng(170)
    for _ in range(300):
        quats = rng.normal(size=(len(has_children), 4))
        turns = np.array([np.array(mathutils.Quaternion(q / np.linalg.norm(q)).to_matrix())
                          for q in quats])
        rest = skeleton.rest_world.copy()
        rest[has_children, :3, :3] = rest[has_children, :3, :3] @ turns[has_children]
        got, _ = chain_frames(replace(skeleton, rest_world=rest))
        cosines = np.sum(got.rest_world[:, :3, 1] * expected.rest_world[:, :3, 1], axis=-1)
        assert cosines[has_children].min() >= np.cos(np.radians(CHAIN_MAX_ANGLE_DEG)) - 1e-9
        np.testing.assert_allclose(got.lengths_m, expected.lengths_m, rtol=1e-12)
        np.testing.assert_allclose(got.rest_world[:, :3, 3], skeleton.rest_world[:, :3, 3])


def _turned_below(skeleton, bone, turn):
    """Skeleton with ``bone`` and everything below it turned by ``turn`` (3, 3) about the
    bone's head."""
    rest = skeleton.rest_world.copy()
    pivot = rest[bone, :3, 3].copy()
    below = {bone}
    for index, parent in enumerate(skeleton.parents):
        if parent in below:
            below.add(index)
    for index in below:
        rest[index, :3, :3] = turn @ rest[index, :3, :3]
        rest[index, :3, 3] = pivot + turn @ (rest[index, :3, 3] - pivot)
    return replace(skeleton, rest_world=rest)


def _about_x(degrees):
    """(3, 3) rotation about X, in float64 (mathutils' are float32: orthonormal to 1e-7)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _bends_deg(skeleton):
    """(n,) angle (degrees) between each bone's +Y and its parent's (0 for a root)."""
    axes = skeleton.rest_world[:, :3, 1]
    parents = np.maximum(skeleton.parents, 0)
    cosines = np.where(skeleton.parents >= 0, np.sum(axes * axes[parents], axis=-1), 1.0)
    return np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))


def test_a_bent_pose_is_stood_up_by_its_chains_whatever_its_orientation():
    skeleton = make_skeleton()
    assert stand_up(skeleton, recognise(skeleton)) is None, "a pose standing like a rest"
    names = skeleton.names
    bent = _turned_below(skeleton, names.index("shin.L"), _about_x(50.0))
    bent = _turned_below(bent, names.index("foot.L"), _about_x(-30.0))
    bent = _turned_below(bent, names.index("forearm.R"), _about_x(70.0))
    rng = np.random.default_rng(4)
    results = []
    for _ in range(5):
        turn = np.eye(4)
        turn[:3, :3], _ = np.linalg.qr(rng.normal(size=(3, 3)))
        turn[:3, :3] *= np.linalg.det(turn[:3, :3])
        turn[:3, 3] = rng.normal(size=3)
        posed = replace(bent, rest_world=turn @ bent.rest_world)
        stood = stand_up(posed, recognise(posed))
        results.append(np.linalg.inv(turn) @ stood)
    for stood in results[1:]:
        np.testing.assert_allclose(stood, results[0], atol=1e-9)
    stood = replace(bent, rest_world=results[0])
    bends = _bends_deg(stood)
    for name in ("shin.L", "forearm.L", "forearm.R", "hand.L", "hand.R"):
        assert bends[names.index(name)] < 1e-5, name
    # Back to the rest pose, turned as a whole onto the bent pose's axis, but for the arms
    # below the elbow (the rest bends the elbows 5.4 degrees, stood up they are straight)
    # and the feet: both point forward at the slope to that axis of the right foot (on the
    # ground), and the toes keep their bend.
    kept = [i for i, name in enumerate(names) if not name.startswith(
        ("forearm", "hand", "foot", "toe"))]
    whole = stood.rest_world[0] @ np.linalg.inv(skeleton.rest_world[0])
    expected = whole @ skeleton.rest_world
    for column in (1, 3):  # each bone's axis and head (not its roll)
        np.testing.assert_allclose(stood.rest_world[kept, :3, column],
                                   expected[kept, :3, column], atol=1e-9)
    roles = np.array(recognise(bent).roles)
    axes = bent.rest_world[:, :3, 1]
    up = (axes[np.isin(roles, ("spine", "chest", "neck"))].mean(axis=0)
          - axes[np.isin(roles, ("thigh", "shin"))].mean(axis=0))
    up /= np.linalg.norm(up)
    feet = stood.rest_world[[names.index("foot.L"), names.index("foot.R")], :3, 1]
    np.testing.assert_allclose(feet[0], feet[1], atol=1e-9)
    assert feet[0] @ up == pytest.approx(axes[names.index("foot.R")] @ up, abs=1e-9)
    assert feet[0] @ expected[0, :3, 1] < 0.0 < feet[0] @ (0.0, -1.0, 0.0), "forward"
    lengths = [np.linalg.norm(stood.rest_world[i, :3, 3] - stood.rest_world[p, :3, 3])
               for i, p in enumerate(stood.parents) if p >= 0]
    expected = [np.linalg.norm(skeleton.rest_world[i, :3, 3] - skeleton.rest_world[p, :3, 3])
                for i, p in enumerate(skeleton.parents) if p >= 0]
    np.testing.assert_allclose(lengths, expected, atol=1e-9)
    assert recognise(stood).roles == recognise(skeleton).roles


def _heels(session):
    """(2, 3) heel sphere centres of a session's ragdoll in the feet's frames, m."""
    model = session.ragdoll.model
    return np.array([model.geom_pos[model.geom(f"{foot}_heel").id]
                     for foot in ("foot.L", "foot.R")])


def test_a_mid_stride_neutral_frame_is_stood_up(walk_scene):
    """The tangle keyed from frame 25 on has no standing frame: its most upright one is
    mid-stride (a knee bent 51 degrees). Stood up, its ragdoll has the standing rig's
    joint frames, heels and inertia, and its bake does not fall."""
    source = walk_scene.objects["Humanoid"]
    frames = FRAMES[24:]
    bridge, poses = sampled_poses(source, walk_scene, frames)
    tangle = rig_with_rest(source, bridge, along_parent_x_rest(bridge, np.zeros(len(poses[0]))),
                           poses, frames, "Tangle")
    standing = RagdollSession(source, walk_scene, fps=24.0)
    session = RagdollSession(tangle, walk_scene, fps=24.0)
    assert isinstance(session.neutral.label, int) and session.neutral.fitted
    assert session.layout.names == standing.layout.names
    np.testing.assert_allclose(session.layout.masses_kg, standing.layout.masses_kg, rtol=1e-9)
    # The sample rig rests with its knees bent 5.1 degrees, elbows 5.4 and wrists 5.8, the
    # stood-up frame has them straight; its toes keep the frame's bend (5.3 more on one).
    bends = _bends_deg(session.layout.skeleton)
    rest_bends = _bends_deg(standing.layout.skeleton)
    assert np.abs(bends - rest_bends).max() < 6.0, np.abs(bends - rest_bends).max()
    assert np.abs(_heels(session) - _heels(standing)).max() < 0.003
    assert session.ragdoll.root_inertia_kgm2 == pytest.approx(
        standing.ragdoll.root_inertia_kgm2, rel=0.005)
    report = bake(tangle, walk_scene, int(frames[0]), int(frames[-1]))
    assert report["neutral_pose"] == session.neutral.label
    assert report["neutral_pose_fitted"] and not report["fell"]
    assert bake(source, walk_scene, 1, 24)["neutral_pose_fitted"] is False


@pytest.mark.slow
def test_walk_on_rigs_of_any_rest_pose_bakes_as_on_the_standing_rig(walk_scene):
    """Default settings (the legs carrying the body). Bones turned at random about their
    heads, the animation keyed so every segment moves as before (a leaf only about its own
    axis: its tail is all that says where its segment lies, so turning it otherwise moves
    the segment), the whole rest lying on its back, or every bone along its parent's X
    axis: the same roles, bodies and masses, and bones within 1 cm and 0.02 rad of the
    standing rig's bake at every frame."""
    source = walk_scene.objects["Humanoid"]
    bridge, poses = sampled_poses(source, walk_scene, FRAMES)
    reference, expected = _baked(source, walk_scene)
    assert reference["neutral_pose"] == "rest"
    roles, bodies, masses = _structure(source)
    rng = np.random.default_rng(17)
    same = np.tile(np.eye(4), (len(bridge.names), 1, 1))
    variants = [("turned", *rotated_rest(bridge, rng)) for _ in range(CASES)]
    variants += [("lying", lying_rest(bridge, rng.uniform(0.0, 360.0)), same)
                 for _ in range(CASES)]
    variants += [("along_x", along_parent_x_rest(bridge, rng.uniform(-180, 180, len(same))),
                  same) for _ in range(CASES)]
    for case, (kind, rest, turns) in enumerate(variants):
        obj = rig_with_rest(source, bridge, rest, poses @ turns, FRAMES, f"{kind}_{case}")
        _, animated = world_bone_frames(obj, walk_scene, FRAMES)
        segments = animated @ np.linalg.inv(turns)
        assert np.abs(segments - np.array(source.matrix_world) @ poses).max() < 1e-4
        got_roles, got_bodies, got_masses = _structure(obj)
        assert got_roles == roles, kind
        assert got_bodies == bodies, kind
        np.testing.assert_allclose(got_masses, masses, rtol=1e-9)
        report, world = _baked(obj, walk_scene)
        world = world @ np.linalg.inv(turns)
        assert not report["fell"], kind
        assert report["total_mass_kg"] == pytest.approx(reference["total_mass_kg"])
        if kind in ("turned", "lying"):
            assert report["neutral_pose"] == "rest"
        else:
            assert isinstance(report["neutral_pose"], int), kind
        distance = np.linalg.norm(world[..., :3, 3] - expected[..., :3, 3], axis=-1)
        assert distance.max() < MAX_POSITION_M, (kind, distance.max())
        assert _angle(world, expected).max() < MAX_ANGLE_RAD, kind
        for done in (obj, bpy.data.objects[report["physics_rig"]]):
            bpy.data.objects.remove(done)


def _bvh_turns(kind, joints):
    """{joint: (3, 3) rest turn} of a BVH rest pose: legs resting forward, the whole body
    lying on its back, or every joint turned at random (a tangle); none for along_x."""
    if kind == "along_x":
        return None
    if kind == "legs_forward":
        return {name: rotation("X", -90.0)[:3, :3] for name, *_ in joints
                if any(part in name for part in ("UpLeg", "Leg", "Foot", "Toe"))}
    if kind == "lying":
        return {name: rotation("X", 90.0)[:3, :3] for name, *_ in joints}
    rng = np.random.default_rng(11)
    return {name: rotation(rng.normal(size=3), rng.uniform(-120.0, 120.0))[:3, :3]
            for name, *_ in joints}


@pytest.mark.parametrize("kind", ["legs_forward", "lying", "tangle", "along_x"])
def test_bvh_whose_rest_pose_does_not_stand_bakes_as_the_standing_one(bvh_importer, tmp_path,
                                                                      kind):
    joints, ends = mixamo_skeleton()
    results = {}
    for name, turns in (("standing", None), (kind, _bvh_turns(kind, joints))):
        path = tmp_path / f"{name}.bvh"
        write_bvh(path, joints, ends, rest_turns=turns, along_x=name == "along_x")
        obj = import_bvh(path, 0.01)
        obj.name = name
        bvh_importer.render.fps, bvh_importer.render.fps_base = FPS, 1.0
        results[name] = (obj, *_structure(obj), *_baked(obj, bvh_importer, BVH_FRAMES))
    standing, turned = results["standing"], results[kind]
    if kind == "legs_forward":
        rest_feet = [turned[0].data.bones[f"mixamorig:{side}Foot"].head_local
                     for side in ("Left", "Right")]
        assert min(abs(foot.y) for foot in rest_feet) > 0.3, "the feet rest in front"
    if kind == "along_x":
        rest_heads = np.array([bone.head_local for bone in turned[0].data.bones])
        assert np.ptp(rest_heads[:, 1:], axis=0).max() < 1e-6, "the rest is one line along X"
    assert turned[1] == standing[1]
    assert turned[2] == standing[2]
    np.testing.assert_allclose(turned[3], standing[3], rtol=1e-6)
    report = turned[4]
    assert standing[4]["neutral_pose"] == "rest"
    if kind == "lying":
        assert report["neutral_pose"] == "rest"
    else:
        assert isinstance(report["neutral_pose"], int)
    assert report["humanoid"] and not report["fell"]
    heads = np.linalg.norm(turned[5][..., :3, 3] - standing[5][..., :3, 3], axis=-1)
    assert heads.max() < MAX_POSITION_M, heads.max()
    # The importer gives each bone its own local axes from the rest pose, so the same joint's
    # bone frame differs between the files by a constant turn: measured on the animated rigs
    # (where it must be the same at every frame), then the bakes must agree per bone.
    _, source_standing = world_bone_frames(standing[0], bvh_importer, BVH_FRAMES)
    _, source_turned = world_bone_frames(turned[0], bvh_importer, BVH_FRAMES)
    turn = np.linalg.inv(source_standing[0]) @ source_turned[0]
    turn[:, :3, 3] = 0.0
    # (1.5 mrad apart: the file's text rounds offsets and angles)
    assert _angle(source_turned @ np.linalg.inv(turn), source_standing).max() < 5e-3
    angles = _angle(turned[5] @ np.linalg.inv(turn), standing[5])
    assert angles.max() < MAX_ANGLE_RAD, angles.max()


def _random_tree(rng, count=12):
    """{name: (parent, head, tail)} of bones joined at random, in random directions (m)."""
    bones = {}
    for index in range(count):
        parent = f"b{rng.integers(index)}" if index else None
        head = (np.array(bones[parent][2]) if parent else np.array([0.0, 0.0, 1.0]))
        direction = rng.normal(size=3)
        tail = head + 0.15 * direction / np.linalg.norm(direction)
        bones[f"b{index}"] = (parent, tuple(head), tuple(tail))
    return bones


def test_a_skeleton_that_cannot_stand_builds_the_generic_ragdoll_with_a_warning(empty_scene):
    rng = np.random.default_rng(3)
    obj = make_armature("Tree", _random_tree(rng))
    key_action(obj, {"b1": [(1, (1, 0, 0, 0)),
                            (24, (math.cos(0.4), math.sin(0.4), 0.0, 0.0))]})
    empty_scene.frame_start, empty_scene.frame_end = 1, 24
    report = bake(obj, empty_scene, 1, 24)
    assert not report["humanoid"]
    assert report["neutral_pose"] == "rest"
    assert any("could not be stood up" in warning for warning in report["warnings"])
    assert any("generic ragdoll" in warning for warning in report["warnings"])
    assert json.loads(json.dumps(report))["neutral_pose"] == "rest"


def test_the_artist_picks_the_neutral_frame(walk_scene):
    source = walk_scene.objects["Humanoid"]
    settings = source.active_ragdoll
    settings.use_neutral_frame, settings.neutral_frame = True, 30
    session = RagdollSession(source, bpy.context.scene, fps=24.0)
    assert session.neutral.label == 30
    walk_scene.frame_set(30)
    bridge, poses = sampled_poses(source, walk_scene, [30])
    hand = bridge.names.index("forearm.L")
    np.testing.assert_allclose(session.skeleton.rest_world[hand, :3, 3],
                               (np.array(source.matrix_world) @ poses[0, hand])[:3, 3],
                               atol=1e-5)
    assert session.layout.humanoid and not session.warnings


def _roles_panel_labels(obj):
    _select(obj)
    return _labels(draw_panels(_context())["VIEW3D_PT_active_ragdoll_roles"])


def test_the_bone_roles_panel_names_the_neutral_pose(walk_scene):
    source = walk_scene.objects["Humanoid"]
    bridge, poses = sampled_poses(source, walk_scene, FRAMES[:24])
    rest = along_parent_x_rest(bridge, np.zeros(len(bridge.names)))
    tangle = rig_with_rest(source, bridge, rest, poses, FRAMES[:24], "Tangle")
    assert "Neutral pose: rest pose" in _roles_panel_labels(source)
    labels = _roles_panel_labels(tangle)
    assert any(label.startswith("Neutral pose: frame ") for label in labels), labels
    assert "Humanoid: 21 bodies" in labels
    tangle.active_ragdoll.use_neutral_frame, tangle.active_ragdoll.neutral_frame = True, 12
    assert "Neutral pose: frame 12" in _roles_panel_labels(tangle)


LAYERED_SHIFT = 100  # frames the walk's NLA strip is moved on in the scene


def _layered_tangle(source, scene):
    """(rig, scene frame minus walk frame): the tangle keyed with the walk's first second,
    its standing frames only in the NLA: a base strip holding every bone at the tangle's
    rest from frame 1 to LAYERED_SHIFT + 24, and the walk in a strip above it from frame
    LAYERED_SHIFT + 1, replacing it at full influence. The F-curves read first (the base's)
    never stand."""
    bridge, poses = sampled_poses(source, scene, FRAMES[:24])
    rest = along_parent_x_rest(bridge, np.zeros(len(bridge.names)))
    obj = rig_with_rest(source, bridge, rest, poses, FRAMES[:24], "Layered")
    animation = obj.animation_data
    walk, walk_slot = animation.action, animation.action_slot
    held = bpy.data.actions.new("Layered_held")
    slot = held.slots.new(id_type="OBJECT", name=obj.name)
    bag = held.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    for name in bridge.names:
        for channel, values in (("location", (0.0,) * 3), ("rotation_quaternion",
                                                            (1.0, 0.0, 0.0, 0.0)),
                                ("scale", (1.0,) * 3)):
            for axis, value in enumerate(values):
                curve = bag.fcurves.new(f'pose.bones["{name}"].{channel}', index=axis)
                curve.keyframe_points.add(2)
                curve.keyframe_points.foreach_set("co", [1.0, value, LAYERED_SHIFT + 24.0,
                                                         value])
                curve.update()
    animation.action = None
    for action, action_slot, start in ((held, slot, 1), (walk, walk_slot, LAYERED_SHIFT + 1)):
        strip = animation.nla_tracks.new().strips.new(action.name, start, action)
        strip.action_slot = action_slot
    return obj, LAYERED_SHIFT


def _retargeted_tangle(source, scene):
    """(rig, 0): the tangle holding its rest pose in its own action, every bone following the same bone
    of another tangle keyed with the walk through a Copy Transforms constraint (a retarget
    set-up): the walk only exists through the constraints."""
    bridge, poses = sampled_poses(source, scene, FRAMES[:24])
    rest = along_parent_x_rest(bridge, np.zeros(len(bridge.names)))
    target = rig_with_rest(source, bridge, rest, poses, FRAMES[:24], "Walker")
    still = np.repeat(rest[None], 2, axis=0)
    obj = rig_with_rest(source, bridge, rest, still, FRAMES[[0, 23]], "Follower")
    for name in bridge.names:
        constraint = obj.pose.bones[name].constraints.new("COPY_TRANSFORMS")
        constraint.target, constraint.subtarget = target, name
    return obj, 0


def _snapshot(obj, scene):
    """What a neutral pose must leave as it was: the scene's frame, the file's scenes and
    objects, the armature's pose channels, NLA and the keys of every action."""
    animation = obj.animation_data
    return (scene.frame_current, scene.frame_subframe, len(bpy.data.scenes),
            len(bpy.data.objects), len(bpy.data.actions),
            [tuple(np.array(bone.matrix_basis).ravel()) for bone in obj.pose.bones],
            animation.action, [(track.name, track.mute, [(strip.name, strip.action.name,
                                                          strip.influence, strip.frame_start)
                                                         for strip in track.strips])
                               for track in animation.nla_tracks],
            {action.name: sorted((key, co.tobytes()) for key, co in action_keys(action).items())
             for action in bpy.data.actions})


@pytest.mark.parametrize("rig", [_layered_tangle, _retargeted_tangle])
def test_the_neutral_frame_is_the_pose_blender_shows(walk_scene, rig):
    """A frame is evaluated with its NLA blending and constraints, on a copy: the scene's
    frame, the armature and its actions are left as they were."""
    source = walk_scene.objects["Humanoid"]
    roles, _, _ = _structure(source)
    obj, shift = rig(source, walk_scene)
    assert not keys_are_the_pose(obj)
    walk_scene.frame_set(17)
    before = _snapshot(obj, walk_scene)
    neutral = neutral_pose(obj)
    assert _snapshot(obj, walk_scene) == before
    assert isinstance(neutral.label, int) and neutral.stands and not neutral.fitted
    bridge, poses = sampled_poses(source, walk_scene, [neutral.label - shift])
    walk_scene.frame_set(17)
    heads = (np.array(source.matrix_world) @ poses[0])[:, :3, 3]
    np.testing.assert_allclose(neutral.skeleton.rest_world[:, :3, 3], heads, atol=1e-5)
    got_roles, _, _ = _structure(obj)
    assert got_roles == roles
    assert _roles_panel_labels(obj)[:2] == ["Humanoid: 21 bodies",
                                            f"Neutral pose: frame {neutral.label}"]
    assert _snapshot(obj, walk_scene) == before


def test_a_driver_reading_the_armature_itself_is_evaluated_at_the_neutral_frame(walk_scene):
    """A driver whose variable reads a property of the armature itself (keyed, so it changes
    from frame to frame) is evaluated on the copy at the candidate frame, from the copy's
    own property, not from the armature at the scene's frame: the neutral pose is the pose
    Blender shows at that frame."""
    source = walk_scene.objects["Humanoid"]
    bridge, poses = sampled_poses(source, walk_scene, FRAMES[:24])
    rest = along_parent_x_rest(bridge, np.zeros(len(bridge.names)))
    obj = rig_with_rest(source, bridge, rest, poses, FRAMES[:24], "Driven")
    obj["lift"] = 0.0
    for frame in FRAMES[:24]:
        obj["lift"] = float(frame)
        obj.keyframe_insert('["lift"]', frame=int(frame))
    path = 'pose.bones["toe.L"].location'
    bag = obj.animation_data.action.layers[0].strips[0].channelbag(obj.animation_data.action_slot)
    bag.fcurves.remove(next(curve for curve in bag.fcurves
                            if curve.data_path == path and curve.array_index == 0))
    driver = obj.driver_add(path, 0).driver
    variable = driver.variables.new()
    variable.name, variable.type = "lift", "SINGLE_PROP"
    variable.targets[0].id_type, variable.targets[0].id = "OBJECT", obj
    variable.targets[0].data_path = '["lift"]'
    driver.expression = "lift * 0.002"
    assert not keys_are_the_pose(obj)
    walk_scene.frame_set(17)
    neutral = neutral_pose(obj)
    assert isinstance(neutral.label, int) and neutral.label != 17 and neutral.stands
    assert walk_scene.frame_current == 17
    _, shown = world_bone_frames(obj, walk_scene, [neutral.label, 17])
    np.testing.assert_allclose(neutral.skeleton.rest_world[:, :3, 3], shown[0, :, :3, 3],
                               atol=1e-5)
    toe = bridge.names.index("toe.L")
    assert np.linalg.norm(shown[0, toe, :3, 3] - shown[1, toe, :3, 3]) > 0.02, (
        "the driver moves the toe between the two frames")


def test_the_roles_panel_works_out_a_neutral_pose_refused_while_drawing_from_a_timer(
        walk_scene, monkeypatch):
    """A neutral frame that needs the animation evaluated on a copy cannot be worked out
    while the panel draws (Blender refuses new scenes there; the bpy module's panels are
    drawn by the test, where nothing refuses, so the refusal is what pose_at_frames turns it
    into): the panel says it is evaluating, a timer is registered with Blender once, and
    when it runs (as Blender's event loop runs it) the panel names the frame."""
    from active_ragdoll.addon import bone_roles, neutral_io

    source = walk_scene.objects["Humanoid"]
    obj, _ = _layered_tangle(source, walk_scene)
    evaluate, drawing = neutral_io.pose_at_frames, [False]

    def pose_at_frames(*args):
        if drawing[0]:
            raise neutral_io.EvaluationRefused("Writing to ID classes in this context is not "
                                               "allowed")
        return evaluate(*args)

    def draw():
        drawing[0] = True
        try:
            return _roles_panel_labels(obj)
        finally:
            drawing[0] = False

    monkeypatch.setattr(neutral_io, "pose_at_frames", pose_at_frames)
    assert draw() == ["Neutral pose: evaluating the animation..."]
    run = bone_roles._pending[obj.name]
    assert bpy.app.timers.is_registered(run)
    assert draw() == ["Neutral pose: evaluating the animation..."]
    assert bone_roles._pending[obj.name] is run, "one timer however often the panel draws"
    bpy.app.timers.unregister(run)
    run()
    assert obj.name not in bone_roles._pending
    labels = draw()
    assert labels[0] == "Humanoid: 21 bodies"
    assert labels[1] == f"Neutral pose: frame {neutral_pose(obj).label}"


def test_the_roles_panel_follows_the_animation_its_neutral_frame_comes_from(walk_scene):
    """The panel's summary, and a live session, are kept while the rig and its animation
    stay as they are; muting the NLA track that holds the walk leaves only the tangle's held
    rest, which does not stand: the panel says so and the session no longer fits (the
    panel's cache once kept the walk's frame)."""
    source = walk_scene.objects["Humanoid"]
    obj, _ = _layered_tangle(source, walk_scene)
    labels = _roles_panel_labels(obj)
    assert labels[1].startswith("Neutral pose: frame ")
    assert _roles_panel_labels(obj) == labels
    session = RagdollSession(obj, walk_scene, fps=24.0)
    assert session.matches(obj, 24.0, session.config)
    obj.animation_data.nla_tracks[1].mute = True
    assert _roles_panel_labels(obj)[:2] != labels[:2]
    assert not session.matches(obj, 24.0, session.config)
