"""Sample a mesh's top surface on a grid: a terrain collider's height field.

Every grid point casts a ray straight down at the mesh's evaluated triangles. The rays are
cast by Blender itself, many at once: a Geometry Nodes Raycast on a temporary cloud of ray
origins (the same BVH and ray-triangle test as ``Object.ray_cast``, in C, on every core),
a batch of rays per evaluation so that progress can be shown. The temporary object, mesh
and node group are removed afterwards.

The hits equal those of one ``Object.ray_cast`` per point, which the height fields were
sampled with before (the sample scenes bake to the same keys): that call first tests the
object's bounding box, where a vertical ray on the box's +x or +y face counts as a miss,
and so does it here.
"""

import bpy
import numpy as np

RAYS_PER_BATCH = 500_000
_TEMPORARY = "ragdoll_terrain_rays"


def ray_hits(obj, xs, ys, top_z, progress=None):
    """z of the first hit of a ray from (x, y, top_z) straight down, in ``obj``'s space.

    Args:
        obj: the mesh object (its evaluated geometry, without its transform).
        xs: (cols,) ascending ray x; ys: (rows,) ascending ray y (object space).
        top_z: height the rays start from, above the mesh.
        progress: optional callable(fraction 0..1) called after each batch of rays.

    Returns:
        (rows, cols) float32 z of each hit, NaN where a ray hits nothing.
    """
    origins = np.empty((len(ys), len(xs), 3), dtype=np.float32)
    origins[..., 0], origins[..., 1], origins[..., 2] = xs[None, :], ys[:, None], top_z
    origins = origins.reshape(-1, 3)
    hits = np.full(len(origins), np.nan, dtype=np.float32)
    batch = min(RAYS_PER_BATCH, len(origins))
    caster = _RayCaster(obj, batch)
    try:
        for start in range(0, len(origins), batch):
            rays = origins[start:start + batch]
            padded = np.concatenate([rays, np.repeat(rays[-1:], batch - len(rays), axis=0)])
            ends = caster.cast(padded)[:len(rays)]
            hit = ends[:, 2] != rays[:, 2]
            hits[start:start + batch][hit] = ends[hit, 2]
            if progress is not None:
                progress(min(start + batch, len(origins)) / len(origins))
    finally:
        caster.remove()
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    hits[~_inside_bounds(evaluated, origins)] = np.nan
    return hits.reshape(len(ys), len(xs))


def _inside_bounds(evaluated, origins):
    """(P,) whether each vertical ray passes Object.ray_cast's bounding-box test: its x and
    y in [min, max) of the ``evaluated`` object's bounds."""
    low, high = np.array(evaluated.bound_box, dtype=np.float32)[[0, 6]]
    return np.all((origins[:, :2] >= low[:2]) & (origins[:, :2] < high[:2]), axis=1)


class _RayCaster:
    """A temporary object of ``count`` vertices (the ray origins) whose Geometry Nodes moves
    each vertex to its ray's first hit on ``target`` (a miss leaves it where it is)."""

    def __init__(self, target, count):
        self.group = _raycast_nodes(target)
        self.mesh = bpy.data.meshes.new(_TEMPORARY)
        self.mesh.vertices.add(count)
        self.object = bpy.data.objects.new(_TEMPORARY, self.mesh)
        self.object.modifiers.new(_TEMPORARY, "NODES").node_group = self.group
        bpy.context.scene.collection.objects.link(self.object)

    def cast(self, origins):
        """(count, 3) end points of the rays from ``origins`` (count, 3) float32."""
        self.mesh.vertices.foreach_set("co", origins.ravel())
        self.mesh.update()
        evaluated = self.object.evaluated_get(bpy.context.evaluated_depsgraph_get())
        ends = np.empty(origins.size, dtype=np.float32)
        evaluated.data.vertices.foreach_get("co", ends)
        return ends.reshape(-1, 3)

    def remove(self):
        bpy.data.objects.remove(self.object)
        bpy.data.meshes.remove(self.mesh)
        bpy.data.node_groups.remove(self.group)


def _raycast_nodes(target):
    """Node group: each point moves to where a ray from it along -z first hits ``target``."""
    group = bpy.data.node_groups.new(_TEMPORARY, "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = group.nodes, group.links
    target_info = nodes.new("GeometryNodeObjectInfo")
    target_info.transform_space = "ORIGINAL"
    target_info.inputs["Object"].default_value = target
    cast = nodes.new("GeometryNodeRaycast")
    cast.inputs["Ray Direction"].default_value = (0.0, 0.0, -1.0)
    cast.inputs["Ray Length"].default_value = 1e30
    move = nodes.new("GeometryNodeSetPosition")
    links.new(target_info.outputs["Geometry"], cast.inputs["Target Geometry"])
    links.new(nodes.new("NodeGroupInput").outputs[0], move.inputs["Geometry"])
    links.new(cast.outputs["Is Hit"], move.inputs["Selection"])
    links.new(cast.outputs["Hit Position"], move.inputs["Position"])
    links.new(move.outputs["Geometry"], nodes.new("NodeGroupOutput").inputs[0])
    return group
