"""A terrain collider is sampled by Blender's ray casts in batches, with progress (issue 26,
item 13): a 1M-face terrain took 33 s of one Python ray cast per 5 cm, without a word."""

import bpy
import numpy as np

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.environment import heights
from active_ragdoll.addon.environment.io import HEIGHTFIELD_CELL_M, read_collider


def bumpy_terrain(scene, faces_per_side=60, size_m=6.0, location=(0.0, 0.0, 0.0)):
    """A collider grid of bumps up to 5 cm whose vertices do not fall on the 5 cm samples."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=faces_per_side,
                                    y_subdivisions=faces_per_side, size=size_m,
                                    location=location)
    terrain = bpy.context.active_object
    co = np.empty(len(terrain.data.vertices) * 3)
    terrain.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.05 * np.sin(co[:, 0] * 2.1) * np.cos(co[:, 1] * 1.7)
    terrain.data.vertices.foreach_set("co", co.ravel())
    terrain.data.update()
    terrain.ragdoll_collider = True
    return terrain


def ray_cast_heights(obj, spec):
    """The height field as one Object.ray_cast per point samples it (the earlier way)."""
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    low, high = co.reshape(-1, 3).min(axis=0), co.reshape(-1, 3).max(axis=0)
    rows, cols = spec.heights_m.shape
    expected = np.full((rows, cols), low[2])
    for row, y in enumerate(np.linspace(low[1], high[1], rows)):
        for col, x in enumerate(np.linspace(low[0], high[0], cols)):
            hit, location, _, _ = obj.ray_cast((x, y, high[2] + 1.0), (0.0, 0.0, -1.0))
            if hit:
                expected[row, col] = location[2]
    return expected - 0.5 * (low[2] + high[2])


def test_batched_rays_hit_where_single_ray_casts_do(empty_scene, monkeypatch):
    monkeypatch.setattr(heights, "RAYS_PER_BATCH", 5000)
    terrain = bumpy_terrain(empty_scene)
    spec = read_collider(terrain, [])
    assert spec.kind == "heightfield"
    assert spec.heights_m.shape == (int(round(6.0 / HEIGHTFIELD_CELL_M)) + 1,) * 2
    assert np.array_equal(spec.heights_m, ray_cast_heights(terrain, spec))


def test_sampling_leaves_nothing_behind(empty_scene):
    terrain = bumpy_terrain(empty_scene)
    before = {(type(block).__name__, block.name) for block in bpy.data.user_map()}
    read_collider(terrain, [])
    after = {(type(block).__name__, block.name) for block in bpy.data.user_map()}
    assert after == before
    assert list(empty_scene.collection.objects) == [terrain]


def test_a_bake_shows_how_the_terrain_sampling_goes(empty_scene, monkeypatch):
    from blender_rigs import make_armature

    monkeypatch.setattr(heights, "RAYS_PER_BATCH", 5000)
    source = make_armature()
    bumpy_terrain(empty_scene, location=(0.0, 0.0, -0.05))
    empty_scene.frame_start, empty_scene.frame_end = 1, 4
    shown = []
    bake(source, empty_scene, progress=lambda fraction, text: shown.append(text))
    sampling = [text for text in shown if text.startswith("terrain 'Grid'")]
    assert len(sampling) == 3 and sampling[-1] == "terrain 'Grid' 100%"


def test_live_preview_samples_the_terrain_inside_its_frame_handler():
    """The live preview builds its world in frame_change_post: sampling there works too and
    leaves nothing behind."""
    import os

    from active_ragdoll.addon import live
    from conftest import REPO

    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "sample_scenes", "terrain.blend"))
    scene, source = bpy.context.scene, bpy.data.objects["Humanoid"]
    before = {(type(block).__name__, block.name) for block in bpy.data.user_map()}
    scene.frame_set(1)
    bpy.ops.ragdoll.live(armature=source.name)
    for frame in range(2, 24):
        scene.frame_set(frame)
    session = live.live_session(source.name)
    assert any(collider.kind == "heightfield" for collider in session.colliders)
    assert session.simulation.frame == 23
    added = {(type(block).__name__, block.name)
             for block in bpy.data.user_map()} - before
    assert not any(name.startswith(heights._TEMPORARY) for _, name in added)
    bpy.ops.ragdoll.live(armature=source.name)
