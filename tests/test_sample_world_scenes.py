"""The sample world scenes: stairs.blend, terrain.blend and ball_hit.blend.

The stairs are checked against the walk itself: the stance footfalls are found here by
evaluating the animation (independently of the builder's own search), and every one from
the first step on must stand on one tread, well clear of its edges.
"""

import importlib.util
import os

import bpy
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(REPO, "sample_scenes")
MARGIN = 0.08          # footprint to tread edge, metres


def _open(name):
    path = os.path.join(SCENES, f"{name}.blend")
    assert os.path.isfile(path), f"{path} missing: run python sample_scenes/world_scenes.py"
    bpy.ops.wm.open_mainfile(filepath=path)
    return bpy.context.scene


def _world_verts(obj):
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    m = np.array(obj.matrix_world)
    return co @ m[:3, :3].T + m[:3, 3]


def _steps():
    steps = sorted((o for o in bpy.data.objects if o.name.startswith("Step.")),
                   key=lambda o: o.name)
    out = []
    for o in steps:
        v = _world_verts(o)
        lo, hi = v.min(axis=0), v.max(axis=0)
        out.append(dict(obj=o, name=o.name, lo=lo, hi=hi, verts=v))
    return out


def _footprints(arm):
    """Planted feet of the animation: (side, frame, heel_y, toe_y, x, ball_z) per stance.

    Planted: the foot bone is level (heel on the ground) and its tail (the ball) has not
    moved since the previous frame.  The initial standing stance is left out.
    """
    scene = bpy.context.scene
    mw = np.array(arm.matrix_world)

    def world(p):
        return mw[:3, :3] @ np.array(p) + mw[:3, 3]

    prev = {}
    planted = {"L": False, "R": False}
    out = []
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        for s in "LR":
            foot = arm.pose.bones[f"foot.{s}"]
            heel, ball = world(foot.head), world(foot.tail)
            toe = world(arm.pose.bones[f"toe.{s}"].tail)
            still = s in prev and np.linalg.norm(ball - prev[s]) < 1e-5
            now = still and abs(heel[2] - ball[2]) < 1e-4
            if now and not planted[s] and f > scene.frame_start + 1:
                out.append((s, f - 1, heel[1], toe[1], ball[0], ball[2]))
            planted[s] = now or (f == scene.frame_start)
            prev[s] = ball
    return out


@pytest.fixture(scope="module")
def stairs():
    scene = _open("stairs")
    arm = bpy.data.objects["Humanoid"]
    return scene, arm, _steps(), _footprints(arm)


def test_stairs_steps_are_solid_boxes(stairs):
    _, _, steps, _ = stairs
    assert len(steps) >= 7
    assert steps[0]["obj"].name == "Step.001"
    prev_top = 0.0
    for st in steps:
        o = st["obj"]
        assert o.type == "MESH" and o.ragdoll_collider
        assert len(o.data.vertices) == 8 and len(o.data.polygons) == 6
        v, lo, hi = st["verts"], st["lo"], st["hi"]
        # an axis-aligned cuboid: every vertex is a corner of its bounding box
        corner = (np.isclose(v, lo, atol=1e-5) | np.isclose(v, hi, atol=1e-5)).all(axis=1)
        assert corner.all(), o.name
        assert len({tuple(np.round(p, 5)) for p in v}) == 8
        assert abs(lo[2]) < 1e-5, f"{o.name} does not stand on z = 0"
        assert 0.15 <= hi[2] - prev_top <= 0.18, f"{o.name} rise {hi[2] - prev_top:.3f}"
        assert hi[0] - lo[0] >= 1.2 and lo[0] < -0.3 and hi[0] > 0.3
        prev_top = hi[2]
    # a straight flight along -Y: each step begins where the previous one ends
    for a, b in zip(steps, steps[1:]):
        assert abs(b["hi"][1] - a["lo"][1]) < 1e-4
    assert bpy.data.objects["Ground"].ragdoll_collider


def test_stairs_footfalls_centred_on_treads(stairs):
    _, _, steps, feet = stairs
    first_riser = steps[0]["hi"][1]
    on_steps = []
    for side, frame, heel_y, toe_y, x, ball_z in feet:
        # the animation itself stays the flat walk: the feet are not lifted
        assert abs(ball_z - feet[0][5]) < 1e-4
        if heel_y > first_riser:   # before the stairs: clear of the first riser
            assert toe_y > first_riser + MARGIN, (side, frame, toe_y, first_riser)
            continue
        # the top surface under the footprint: the highest box containing it
        under = [k for k, st in enumerate(steps)
                 if st["lo"][0] <= x <= st["hi"][0] and st["lo"][1] <= toe_y
                 and heel_y <= st["hi"][1]]
        assert len(under) == 1, (side, frame, heel_y, toe_y, under)
        st = steps[under[0]]
        assert st["lo"][0] + MARGIN <= x <= st["hi"][0] - MARGIN
        assert heel_y <= st["hi"][1] - MARGIN, (side, frame, heel_y, st["hi"][1])
        assert toe_y >= st["lo"][1] + MARGIN, (side, frame, toe_y, st["lo"][1])
        on_steps.append((under[0], side))
    assert len(on_steps) >= len(steps)
    # one step per footfall, feet alternating, up to the top (the landing takes the rest)
    idx = [k for k, _ in on_steps]
    assert idx[:len(steps)] == list(range(len(steps)))
    assert all(k == len(steps) - 1 for k in idx[len(steps):])
    sides = [s for _, s in on_steps]
    assert all(a != b for a, b in zip(sides, sides[1:]))
    # tread depth = the distance between successive footfalls (~0.66 m)
    depths = [st["hi"][1] - st["lo"][1] for st in steps[:-1]]
    assert np.allclose(depths, depths[0], atol=1e-3) and 0.6 < depths[0] < 0.72


def _load_world_scenes():
    name = "active_ragdoll_sample_world_scenes"
    spec = importlib.util.spec_from_file_location(name, os.path.join(SCENES, "world_scenes.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_stairs_blend_matches_builder(stairs, empty_scene):
    """The saved file is what the builder makes now (the walk has not drifted)."""
    saved = [(s["name"], s["lo"].copy(), s["hi"].copy()) for s in stairs[2]]
    _load_world_scenes().build_stairs_scene()
    now = [(s["name"], s["lo"], s["hi"]) for s in _steps()]
    assert [n for n, _, _ in now] == [n for n, _, _ in saved]
    for (_, lo0, hi0), (_, lo1, hi1) in zip(saved, now):
        assert np.allclose(lo0, lo1, atol=1e-5) and np.allclose(hi0, hi1, atol=1e-5)


def test_terrain():
    scene = _open("terrain")
    terrain = bpy.data.objects["Terrain"]
    ground = bpy.data.objects["Ground"]
    assert terrain.type == "MESH" and terrain.ragdoll_collider and ground.ragdoll_collider
    v = _world_verts(terrain)
    z = v[:, 2]
    assert np.abs(z).max() <= 0.05
    lo, hi = v.min(axis=0), v.max(axis=0)
    # the edges blend to z = 0
    edge = ((np.isclose(v[:, 0], lo[0]) | np.isclose(v[:, 0], hi[0])
             | np.isclose(v[:, 1], lo[1]) | np.isclose(v[:, 1], hi[1])))
    assert np.abs(z[edge]).max() < 1e-4
    # the flat ground does not poke through the dips
    assert ground.matrix_world.translation.z < z.min() - 0.005
    # bumpy along the walking path, which the patch covers from start to end
    arm = bpy.data.objects["Humanoid"]
    scene.frame_set(scene.frame_end)
    y_end = (arm.matrix_world @ arm.pose.bones["hips"].head).y
    scene.frame_set(1)
    assert lo[0] <= -1.0 and hi[0] >= 1.0 and lo[1] < y_end - 0.3 and hi[1] > 0.3
    path = (np.abs(v[:, 0]) < 0.3) & (v[:, 1] < 0.0) & (v[:, 1] > y_end)
    assert z[path].max() - z[path].min() > 0.03
    # the start, where the character stands still, is flat
    start = (np.abs(v[:, 0]) < 0.3) & (np.abs(v[:, 1]) < 0.25)
    assert np.abs(z[start]).max() < 2e-3
    # resolution fine enough for the feet (~5 cm)
    assert len(terrain.data.vertices) > 5000


def test_ball_hit():
    _open("ball_hit")
    arm = bpy.data.objects["Humanoid"]
    ball = arm.active_ragdoll.ball
    assert ball.enabled
    assert ball.ball_mass_kg == pytest.approx(0.5)
    assert ball.ball_radius_m == pytest.approx(0.1)
    assert ball.ball_speed_ms == pytest.approx(8.0)
    assert ball.ball_launch_frame == 48
    assert ball.target_bone == "chest" and ball.target_bone in arm.data.bones
    assert ball.ball_distance_m == pytest.approx(2.0)
    assert bpy.data.objects["Ground"].ragdoll_collider
    scene = bpy.context.scene
    assert scene.frame_start <= ball.ball_launch_frame <= scene.frame_end
