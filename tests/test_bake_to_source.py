"""Bake to: Source rig: the physics on the artist's own armature, as a Ragdoll NLA track."""

import bpy
import numpy as np
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.source_bake import SOURCE_ACTION_SUFFIX, TRACK
from active_ragdoll.addon.summary import summary_line
from key_hashes import action_fingerprint

FRAMES = (1, 40, 80)
END = 80


def skinned_mesh(armature, name="Body"):
    """A mesh of one small cube per bone (at its middle, weight 1 to it), deformed by
    ``armature``."""
    verts, faces, groups = [], [], []
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.03
    for bone in armature.data.bones:
        middle = np.array(armature.matrix_world @ ((bone.head_local + bone.tail_local) / 2))
        base = len(verts)
        verts += (middle + corners).tolist()
        faces += [[base + i for i in face] for face in
                  ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
                   (1, 5, 7, 3))]
        groups.append((bone.name, range(base, base + 8)))
    data = bpy.data.meshes.new(name)
    data.from_pydata(verts, [], faces)
    mesh = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(mesh)
    for bone, indices in groups:
        mesh.vertex_groups.new(name=bone).add(list(indices), 1.0, "REPLACE")
    mesh.modifiers.new("Armature", "ARMATURE").object = armature
    return mesh


def vertex_positions(mesh, scene, frame):
    """(V, 3) world positions of ``mesh``'s evaluated vertices at ``frame``."""
    scene.frame_set(frame)
    evaluated = mesh.evaluated_get(bpy.context.evaluated_depsgraph_get())
    data = evaluated.to_mesh()
    co = np.empty(len(data.vertices) * 3)
    data.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    matrix = np.array(mesh.matrix_world)
    return co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]


def animation_state(source):
    """Everything of the source's existing animation a bake must leave unchanged."""
    animation = source.animation_data
    tracks = [(track.name, track.mute, [(strip.name, strip.action.name, strip.frame_start,
                                         strip.frame_end, strip.blend_type, strip.influence)
                                        for strip in track.strips])
              for track in (animation.nla_tracks if animation else ())]
    actions = {action.name: action_fingerprint(action) for action in bpy.data.actions}
    return tracks, actions


@pytest.fixture
def walk_with_body(walk_scene):
    source = bpy.data.objects["Humanoid"]
    return source, skinned_mesh(source), walk_scene


def test_source_bake_deforms_the_mesh_as_the_physics_rig(walk_with_body):
    source, mesh, scene = walk_with_body
    animated = {frame: vertex_positions(mesh, scene, frame) for frame in FRAMES}
    tracks_before, actions_before = animation_state(source)

    source.active_ragdoll.bake_to = "PHYSICS"
    bake(source, scene, 1, END)
    rig = bpy.data.objects["Humanoid_ragdoll"]
    on_rig = skinned_mesh(rig, "BodyOnRig")
    physics = {frame: vertex_positions(on_rig, scene, frame) for frame in FRAMES}
    assert animation_state(source)[0] == tracks_before

    source.active_ragdoll.bake_to = "SOURCE"
    report = bake(source, scene, 1, END)
    assert report["source_action"] == f"Humanoid{SOURCE_ACTION_SUFFIX}"
    assert "track 'Ragdoll' on 'Humanoid'" in summary_line(report)
    track = source.animation_data.nla_tracks[-1]
    assert track.name == TRACK and len(track.strips) == 1
    strip = track.strips[0]
    assert (strip.blend_type, strip.influence, strip.action.name) == (
        "REPLACE", 1.0, report["source_action"])
    for frame in FRAMES:
        shown = vertex_positions(mesh, scene, frame)
        assert np.abs(shown - physics[frame]).max() < 1e-4, frame
    assert max(np.abs(vertex_positions(mesh, scene, f) - animated[f]).max()
               for f in FRAMES) > 1e-3

    tracks_after, actions_after = animation_state(source)
    for name, fingerprint in actions_before.items():
        assert actions_after[name] == fingerprint, name
    pushed = [entry for entry in tracks_after if entry[0] != TRACK]
    assert [t for t in pushed if t in tracks_before] == tracks_before

    track.mute = True
    for frame in FRAMES:
        assert np.array_equal(vertex_positions(mesh, scene, frame), animated[frame]), frame


def world_pose(obj, scene, frames):
    """(F, n, 4, 4) world matrices of every pose bone."""
    result = []
    for frame in frames:
        scene.frame_set(frame)
        result.append([np.array(obj.matrix_world @ bone.matrix) for bone in obj.pose.bones])
    return np.array(result)


def rotation_angle(a, b):
    """(…) angle between the rotation parts of matrices a and b (scale divided out)."""
    ra = a[..., :3, :3] / np.linalg.norm(a[..., :3, :3], axis=-2)[..., None, :]
    rb = b[..., :3, :3] / np.linalg.norm(b[..., :3, :3], axis=-2)[..., None, :]
    cosine = (np.trace(np.swapaxes(ra, -1, -2) @ rb, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(cosine, -1, 1))


@pytest.mark.parametrize("mode", ["XYZ", "ZXY", "AXIS_ANGLE"])
def test_rotation_modes_give_the_physics_rigs_pose(walk_scene, mode):
    """Keys in the bone's own rotation mode; the source's world pose is the physics rig's."""
    source = bpy.data.objects["Humanoid"]
    for pose_bone in source.pose.bones:
        pose_bone.rotation_mode = mode
    source.active_ragdoll.bake_to = "SOURCE"
    bake(source, walk_scene, 1, 40)
    keyed = {curve.data_path.rsplit(".", 1)[-1] for curve in
             source.animation_data.nla_tracks[TRACK].strips[0].action.layers[0].strips[0]
             .channelbags[0].fcurves}
    assert keyed == {"location",
                     "rotation_axis_angle" if mode == "AXIS_ANGLE" else "rotation_euler"}
    rig = bpy.data.objects["Humanoid_ragdoll"]
    got, expected = (world_pose(obj, walk_scene, (1, 20, 40)) for obj in (source, rig))
    assert np.abs(got[..., :3, 3] - expected[..., :3, 3]).max() < 1e-4
    assert rotation_angle(got, expected).max() < 1e-3


def test_centimetre_rig_under_an_animated_empty_lines_up(walk_scene):
    """The armature scaled 0.01 under an empty scaled 100 that moves: the world sizes stay
    the walk's (metres), the object transform and parent are the source's own."""
    source = bpy.data.objects["Humanoid"]
    empty = bpy.data.objects.new("Mover", None)
    walk_scene.collection.objects.link(empty)
    empty.location = (0, 0, 0)
    empty.keyframe_insert("location", frame=1)
    empty.location = (0.5, 0.2, 0)
    empty.keyframe_insert("location", frame=40)
    empty.scale = (100, 100, 100)
    source.parent = empty
    source.scale = (0.01, 0.01, 0.01)
    bpy.context.view_layer.update()
    source.active_ragdoll.bake_to = "SOURCE"
    bake(source, walk_scene, 1, 40)
    rig = bpy.data.objects["Humanoid_ragdoll"]
    got, expected = (world_pose(obj, walk_scene, (1, 20, 40)) for obj in (source, rig))
    assert np.abs(got[..., :3, 3] - expected[..., :3, 3]).max() < 1e-4
    assert rotation_angle(got, expected).max() < 1e-3


def test_linked_armature_bakes_to_the_physics_rig_and_says_why(walk_scene, tmp_path):
    library = str(tmp_path / "character.blend")
    bpy.ops.wm.save_as_mainfile(filepath=library, copy=True)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    with bpy.data.libraries.load(library, link=True) as (data_from, data_to):
        data_to.objects = ["Humanoid"]
    source = data_to.objects[0]
    scene = bpy.context.scene
    scene.collection.objects.link(source)
    scene.frame_start, scene.frame_end = 1, 30
    report = bake(source, scene)
    assert report["source_action"] is None
    assert any("linked from library" in warning for warning in report["warnings"])
    assert bpy.data.objects["Humanoid_ragdoll"].animation_data.action.name == "Humanoid_physics"


def test_driven_and_locked_bones_are_named(walk_scene):
    source = bpy.data.objects["Humanoid"]
    driver = source.pose.bones["head"].driver_add("rotation_quaternion", 1).driver
    driver.expression = "0.1"
    source.pose.bones["forearm.L"].lock_rotation[0] = True
    report = bake(source, walk_scene, 1, 30)
    driven = [w for w in report["warnings"] if "rotation drivers" in w]
    locked = [w for w in report["warnings"] if "Locked channels" in w]
    assert len(driven) == 1 and "head" in driven[0]
    assert len(locked) == 1 and "forearm.L" in locked[0]
    curves = source.animation_data.nla_tracks[TRACK].strips[0].action.layers[0].strips[0] \
        .channelbags[0].fcurves
    assert curves.find('pose.bones["forearm.L"].rotation_quaternion', index=1) is not None


def test_skip_locked_channels_leaves_them_unkeyed(walk_scene):
    source = bpy.data.objects["Humanoid"]
    source.pose.bones["forearm.L"].lock_rotation[0] = True
    source.active_ragdoll.skip_locked_channels = True
    report = bake(source, walk_scene, 1, 20)
    locked = [w for w in report["warnings"] if "Locked channels" in w]
    assert len(locked) == 1 and "not keyed on forearm.L" in locked[0]
    curves = source.animation_data.nla_tracks[TRACK].strips[0].action.layers[0].strips[0] \
        .channelbags[0].fcurves
    path = 'pose.bones["forearm.L"].rotation_quaternion'
    assert curves.find(path, index=1) is None
    assert curves.find(path, index=0) is not None and curves.find(path, index=2) is not None


@pytest.mark.parametrize("keep", [False, True])
def test_rebake_replaces_the_strip_or_keeps_it_muted(walk_scene, keep):
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll.keep_previous_bakes = keep
    bake(source, walk_scene, 1, 20)
    first = source.animation_data.nla_tracks[TRACK].strips[0].action
    first_keys = action_fingerprint(first)
    bake(source, walk_scene, 1, 30)
    tracks = {track.name: track for track in source.animation_data.nla_tracks}
    assert tracks[TRACK].strips[0].action.frame_range[1] == 30
    assert source.animation_data.nla_tracks[-1].name == TRACK
    name = f"Humanoid{SOURCE_ACTION_SUFFIX}"
    if keep:
        kept = tracks[f"{TRACK} 1"]
        assert kept.mute and kept.strips[0].action.name == f"{name}.1"
        assert action_fingerprint(kept.strips[0].action) == first_keys
    else:
        assert set(tracks) == {"Walk", TRACK}
        assert [a.name for a in bpy.data.actions if a.name.startswith(name)] == [name]


def test_an_active_action_is_pushed_down_unchanged(walk_scene):
    """Blender evaluates the active action above every track: the bake moves it to a track
    of its own beneath the Ragdoll track, and the action itself is not changed."""
    source = bpy.data.objects["Humanoid"]
    animation = source.animation_data
    walk = animation.nla_tracks["Walk"].strips[0]
    action, slot = walk.action, walk.action_slot
    animation.nla_tracks.remove(animation.nla_tracks["Walk"])
    animation.action, animation.action_slot = action, slot
    keys = action_fingerprint(action)
    mesh = skinned_mesh(source)
    animated = {frame: vertex_positions(mesh, walk_scene, frame) for frame in FRAMES}
    bake(source, walk_scene, 1, END)
    assert animation.action is None
    assert [track.name for track in animation.nla_tracks] == [action.name, TRACK]
    pushed = animation.nla_tracks[0].strips[0]
    assert (pushed.action, pushed.action_slot) == (action, slot)
    assert action_fingerprint(action) == keys
    animation.nla_tracks[TRACK].mute = True
    for frame in FRAMES:
        assert np.array_equal(vertex_positions(mesh, walk_scene, frame), animated[frame]), frame


@pytest.mark.slow
def test_render_shows_the_character_mesh_in_both_rows(walk_scene, tmp_path):
    """The sample's own body: blue (animation) on top, orange (physics on the source) below;
    without it, capsules (another picture)."""
    import os
    import subprocess
    import sys

    from matplotlib.image import imread

    from conftest import REPO

    source = bpy.data.objects["Humanoid"]
    bake(source, walk_scene, 1, 60)
    sheets = []
    for name in ("with_body", "capsules"):
        baked, out = tmp_path / f"{name}.blend", tmp_path / f"{name}.png"
        bpy.ops.wm.save_as_mainfile(filepath=str(baked))
        run = subprocess.run([sys.executable, "-m", "active_ragdoll", "render", str(baked),
                              "--frames", "1,30,60", "--out", str(out)], capture_output=True,
                             text=True, cwd=REPO, timeout=300,
                             env={**os.environ, "LIBGL_ALWAYS_SOFTWARE": "1"})
        assert run.returncode == 0, run.stderr
        sheets.append(imread(out))
        if name == "with_body":
            bpy.data.objects.remove(bpy.data.objects["Humanoid_body"])
    pixels = sheets[0]
    top, bottom = pixels[:pixels.shape[0] // 2], pixels[pixels.shape[0] // 2:]
    blue = lambda p: int((p[..., 2] > p[..., 0] + 0.15).sum())  # noqa: E731
    orange = lambda p: int((p[..., 0] > p[..., 2] + 0.15).sum())  # noqa: E731
    assert blue(top) > 1000 and orange(top) == 0
    assert orange(bottom) > 1000 and blue(bottom) == 0
    assert abs(orange(bottom) - blue(top)) < 0.2 * blue(top), "the same body in both rows"
    assert np.abs(sheets[0] - sheets[1]).max() > 0.3, "the body, not the capsules"


def test_live_preview_after_a_source_bake_follows_the_animation(walk_scene):
    """Live preview reads the animation, not the baked physics: the Ragdoll track is muted
    and the source's pose at each frame is the animation's again."""
    from active_ragdoll.addon import live

    source = bpy.data.objects["Humanoid"]
    animated = {frame: world_pose(source, walk_scene, (frame,)) for frame in FRAMES}
    bake(source, walk_scene, 1, END)
    walk_scene.frame_set(END)
    assert not np.array_equal(world_pose(source, walk_scene, (END,)), animated[END])
    walk_scene.frame_set(1)
    live.start(source, walk_scene)
    try:
        assert source.animation_data.nla_tracks[TRACK].mute
        for frame in FRAMES:
            assert np.array_equal(world_pose(source, walk_scene, (frame,)), animated[frame])
    finally:
        source.active_ragdoll.live = False


def test_the_ball_hit_shows_on_the_sample_body():
    """ball_hit with a 2 kg ball (thrown at frame 48) moves the sample's own body away from
    the animation, far more than the walk's tracking error in the 17 frames before it: 16
    cm against 5 (the first 30 frames, where the walk starts from standing, reach 8-9 cm;
    the sample's 0.5 kg ball staggers a body that its legs carry by about that much)."""
    import os

    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "ball_hit.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    body = bpy.data.objects["Humanoid_body"]
    source.active_ragdoll.ball.ball_mass_kg = 2.0
    bake(source, scene, 1, 72)
    frames = range(1, 73)
    physics = {frame: vertex_positions(body, scene, frame) for frame in frames}
    source.animation_data.nla_tracks[TRACK].mute = True
    apart = np.array([np.abs(vertex_positions(body, scene, f) - physics[f]).max()
                      for f in frames])
    before, after = apart[30:47].max(), apart[55:].max()
    assert after > 0.025 and after > 2.5 * before, (before, after)


def test_the_ragdoll_strips_influence_is_keyed_and_blends_halfway(walk_scene):
    """The strip's influence is animatable (an F-curve keyed at 1): keying 0.5 puts the pose
    halfway between the animation and the physics, channel by channel."""
    source = bpy.data.objects["Humanoid"]
    source.active_ragdoll.bake_to = "SOURCE"
    bake(source, walk_scene, 1, 40)
    strip = source.animation_data.nla_tracks[TRACK].strips[0]
    curve = strip.fcurves.find("influence")
    assert strip.use_animated_influence and curve is not None
    assert [tuple(key.co) for key in curve.keyframe_points] == [(strip.frame_start, 1.0)]

    def hips_location(frame):
        walk_scene.frame_set(frame)
        return np.array(source.pose.bones["hips"].location)

    physics = hips_location(20)
    source.animation_data.nla_tracks[TRACK].mute = True
    animation = hips_location(20)
    source.animation_data.nla_tracks[TRACK].mute = False
    assert np.abs(physics - animation).max() > 1e-3
    curve.keyframe_points[0].co = (strip.frame_start, 0.5)
    curve.update()
    assert hips_location(20) == pytest.approx(0.5 * (physics + animation), abs=1e-5)
