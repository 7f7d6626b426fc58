"""Colliders are built from their faces (issue 26, item 12): a loose edge of a small box
beside the walk path reached into it, the convex hull took it in, and the walker was held
2.8 m off its animation by a wall nobody could see."""

import bmesh
import bpy
import numpy as np

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.environment.io import read_collider

LOOSE_TIP = (-0.5, -2.5, 0.6)


def box_with_loose_edge(scene):
    """A 0.3 m cube collider 1 m to the side of the sample walk (which walks along -y),
    with one loose edge from a corner across the path to LOOSE_TIP."""
    mesh = bpy.data.meshes.new("Box")
    edit = bmesh.new()
    bmesh.ops.create_cube(edit, size=0.3)
    corner = min(edit.verts, key=lambda vertex: vertex.co.x)
    tip = edit.verts.new(np.subtract(LOOSE_TIP, (1.0, -2.5, 0.15)))
    edit.edges.new((corner, tip))
    edit.to_mesh(mesh)
    edit.free()
    box = bpy.data.objects.new("Box", mesh)
    box.location = (1.0, -2.5, 0.15)
    scene.collection.objects.link(box)
    box.ragdoll_collider = True
    bpy.context.view_layer.update()
    return box


def test_a_loose_edge_is_left_out_of_the_collider_and_named(walk_scene):
    box = box_with_loose_edge(walk_scene)
    warnings = []
    spec = read_collider(box, warnings)
    assert spec.kind == "box"
    np.testing.assert_allclose(spec.half_extents_m, 0.15, atol=1e-6)
    np.testing.assert_allclose(spec.pose_world[:3, 3], (1.0, -2.5, 0.15), atol=1e-6)
    (said,) = warnings
    assert "'Box'" in said and "1 vertices that no face uses" in said


def test_the_walk_passes_a_box_with_a_loose_edge(walk_scene):
    box_with_loose_edge(walk_scene)
    report = bake(bpy.data.objects["Humanoid"], walk_scene, 1, 96)
    assert report["tracking"]["max_root_position_error_m"] < 0.3
    assert any("'Box'" in warning and "no face uses" in warning
               for warning in report["warnings"])
