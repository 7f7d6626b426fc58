"""Interaction with the world in Blender: the ball-hit, stairs and terrain samples, colliders,
drag, bad input (the hits on the physics alone: tests/physics/test_ball_hits.py)."""

import json
import os

import bpy
import pytest

from active_ragdoll.addon.bake import bake
from active_ragdoll.physics import RagdollError
from conftest import REPO

SCENES = os.path.join(REPO, "sample_scenes")


def _bake_scene(name, **ball):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SCENES, f"{name}.blend"))
    source = bpy.data.objects["Humanoid"]
    for key, value in ball.items():
        setattr(source.active_ragdoll.ball, key, value)
    return source, bake(source, bpy.context.scene)


def test_ball_hit_sample_is_keyed_and_reported():
    source, report = _bake_scene("ball_hit")
    assert report["impacts"] and report["impacts"][0]["body"] in ("chest", "spine", "neck")
    assert not report["fell"]
    ball = bpy.data.objects["Humanoid_ball"]
    assert ball.animation_data.action.name == "Humanoid_ball_physics"
    json.dumps(report)


def test_ball_inside_the_body_is_refused():
    with pytest.raises(RagdollError, match="inside the character"):
        _bake_scene("ball_hit", ball_distance_m=0.05)


def test_stairs_sample_is_climbed():
    _, report = _bake_scene("stairs")
    steps = [o for o in bpy.data.objects if o.name.startswith("Step")]
    top = max(o.matrix_world.translation.z + o.dimensions.z / 2 for o in steps)
    assert not report["fell"]
    assert report["root_height_m"]["max"] > report["root_rest_height_m"] + 0.9 * top
    assert report["foot_surface_error_m"]["mean"] < 0.02


def test_stairs_toes_do_not_sink_into_the_steps():
    """The heels used to sink 4.7-5.9 cm into the step they left: foot placement raised the
    body's target a whole riser in one frame, and the rear foot was driven into its step."""
    _, report = _bake_scene("stairs")
    assert report["deepest_penetration_m"] < 0.02


def test_terrain_sample_is_walked():
    _, report = _bake_scene("terrain")
    assert not report["fell"]
    assert report["foot_surface_error_m"]["mean"] < 0.03


def test_collider_without_faces_is_skipped_with_a_warning(empty_scene):
    from blender_rigs import make_armature

    obj = make_armature()
    mesh = bpy.data.meshes.new("Points")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
    points = bpy.data.objects.new("Points", mesh)
    empty_scene.collection.objects.link(points)
    points.ragdoll_collider = True
    empty_scene.frame_start, empty_scene.frame_end = 1, 12
    report = bake(obj, empty_scene)
    assert any("Points" in w and "no faces" in w for w in report["warnings"])


def test_live_preview_climbs_the_stairs_too():
    from active_ragdoll.addon import live

    bpy.ops.wm.open_mainfile(filepath=os.path.join(SCENES, "stairs.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    scene.frame_set(1)
    bpy.ops.ragdoll.live(armature=source.name)
    for frame in range(2, 120):
        scene.frame_set(frame)
    root = live.live_session(source.name).simulation.data.qpos[2]
    assert root > 0.95 + 0.3, "the live ragdoll has gone up the steps"
    scene.frame_set(150)
    jumped = live.live_session(source.name).simulation.data.qpos[2]
    assert jumped > 0.95 + 0.6, "after a jump it is reset onto the steps it is over"


def test_moving_platform_pushes_the_character(empty_scene):
    from blender_rigs import make_armature

    obj = make_armature()
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0.0, 1.2, 0.9))
    wall = bpy.context.active_object
    wall.ragdoll_collider = True
    wall.keyframe_insert("location", frame=1)
    wall.location.y = -0.2
    wall.keyframe_insert("location", frame=24)
    bpy.ops.mesh.primitive_plane_add(size=40.0)
    bpy.context.active_object.ragdoll_collider = True
    empty_scene.frame_start, empty_scene.frame_end = 1, 36
    report = bake(obj, empty_scene)
    assert report["impacts"], "the animated collider hit the character"
    assert report["tracking"]["max_root_position_error_m"] > 0.05


def test_strong_drag_unbalances_a_walk():
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SCENES, "walk.blend"))
    source = bpy.data.objects["Humanoid"]
    calm = bake(source, bpy.context.scene)
    source.active_ragdoll.drag.drag_coefficient = 3000.0
    windy = bake(source, bpy.context.scene)
    assert (windy["tracking"]["mean_root_position_error_m"]
            > 2 * calm["tracking"]["mean_root_position_error_m"])


def test_huge_collider_mesh_collides_as_its_hull_and_says_so(empty_scene):
    from blender_rigs import make_armature

    obj = make_armature()
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5, segments=96, ring_count=48,
                                         location=(0.0, -1.5, 0.5))
    rock = bpy.context.active_object
    rock.ragdoll_collider = True
    empty_scene.frame_start, empty_scene.frame_end = 1, 6
    report = bake(obj, empty_scene)
    assert any("Sphere" in w and "convex hull" in w for w in report["warnings"])


def test_throw_operator_stores_the_ball_under_its_setting_names(walk_scene):
    source = bpy.data.objects["Humanoid"]
    walk_scene.frame_set(30)
    assert bpy.ops.ragdoll.throw(armature=source.name, ball_speed_ms=12.0,
                                 target_bone="chest") == {"FINISHED"}
    ball = source.active_ragdoll.ball
    assert ball.enabled and ball.ball_speed_ms == 12.0 and ball.ball_launch_frame == 30
    assert ball.ball_mass_kg == pytest.approx(0.5)
    source.active_ragdoll.ball.enabled = False
    with pytest.raises(RuntimeError, match="ball_speed_ms"):
        bpy.ops.ragdoll.throw(armature=source.name, ball_speed_ms=0.0)
    assert not source.active_ragdoll.ball.enabled, "a refused throw changes nothing"
