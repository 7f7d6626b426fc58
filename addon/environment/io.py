"""Read the environment from Blender: the scene's collider meshes (floors, boxes, hulls,
terrain height fields) as physics.environment.ColliderSpec."""

import numpy as np

from ...physics import RagdollError
from ...physics.environment import HULL_VERTEX_LIMIT, ColliderSpec, check_collider_mesh
from ..armature_io import orthonormal_frames
from ..physics_rig import SOURCE_KEY
from .heights import ray_hits

# A flat mesh this large in both directions is a floor: an (infinite) MuJoCo plane.
FLOOR_SIZE_M = 10.0
HEIGHTFIELD_MIN_VERTICES = 64
HEIGHTFIELD_CELL_M = 0.05


def is_collider(obj):
    """Whether a mesh object has its Ragdoll Collider toggle on."""
    return obj.type == "MESH" and (bool(getattr(obj, "ragdoll_collider", False))
                                   or bool(obj.get("ragdoll_collider", False)))


def is_animated(obj):
    """Whether an object's transform can change over time (keys, NLA, parent, constraints)."""
    while obj is not None:
        animation = obj.animation_data
        if animation and (animation.action or len(animation.nla_tracks)) or obj.constraints:
            return True
        obj = obj.parent
    return False


def colliders_in(scene, sources):
    """Collider objects of the scene, minus anything that belongs to one of the characters."""
    own = {id(source) for source in sources}
    loads = {id(source.active_ragdoll.load.object) for source in sources}
    return [obj for obj in scene.objects if is_collider(obj) and not obj.get(SOURCE_KEY)
            and id(obj.parent) not in own and id(obj) not in loads]


def read_collider(obj, warnings, progress=None):
    """ColliderSpec of one mesh object (None, with a warning, when it cannot collide).

    Args:
        progress: optional callable(fraction 0..1, text), told how a terrain's sampling goes.
    """
    mesh = obj.data
    try:
        check_collider_mesh(obj.name, len(mesh.vertices), len(mesh.polygons))
    except RagdollError as error:
        warnings.append(f"{error} (skipped)")
        return None
    matrix = np.array(obj.matrix_world)
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    local = face_vertices(obj, warnings) * scale
    low, high = local.min(axis=0), local.max(axis=0)
    centre, half = 0.5 * (low + high), 0.5 * (high - low)
    pose = orthonormal_frames(matrix)
    pose[:3, 3] = matrix[:3, :3] @ (centre / scale) + matrix[:3, 3]
    kind, fields = _classify(obj, local, low, high, half, progress)
    if kind == "hull":
        fields["vertices_m"] = local - centre
        if len(local) > HULL_VERTEX_LIMIT:
            warnings.append(f"Collider '{obj.name}' has {len(local)} vertices: it collides as "
                            "its convex hull (decimate it, or make it a height-field-like "
                            "open surface)")
    if kind == "plane":
        pose[:3, 3] = matrix[:3, :3] @ (np.append(centre[:2], high[2]) / scale) + matrix[:3, 3]
    return ColliderSpec(obj.name, kind, pose, half_extents_m=half, **fields)


def face_vertices(obj, warnings):
    """(k, 3) object-space coordinates of the vertices that the mesh's faces use, in mesh
    order: loose vertices and edges have no surface to collide with, and in a convex hull
    they would make an invisible wall; a warning names the object when it has any."""
    mesh = obj.data
    coordinates = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", coordinates)
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    used = np.unique(corners)
    loose = len(mesh.vertices) - len(used)
    if loose:
        warnings.append(f"Collider '{obj.name}' has {loose} vertices that no face uses (loose "
                        "vertices or edges): they are left out of its shape; delete them "
                        "(Mesh > Clean Up > Delete Loose) or give them faces")
    return coordinates.reshape(-1, 3)[used]


def _classify(obj, local, low, high, half, progress):
    flat = half[2] < 1e-3
    if flat and min(half[0], half[1]) * 2 >= FLOOR_SIZE_M:
        return "plane", {}
    corners = np.all(np.isclose(local, low, atol=1e-5) | np.isclose(local, high, atol=1e-5),
                     axis=1)
    if len(local) == 8 and corners.all() or flat:
        return "box", {}
    normals = np.empty(len(obj.data.polygons) * 3)
    obj.data.polygons.foreach_get("normal", normals)
    upward = np.mean(normals.reshape(-1, 3)[:, 2] > 0.3)
    if len(local) >= HEIGHTFIELD_MIN_VERTICES and upward > 0.9:
        return "heightfield", {"heights_m": _sample_heights(obj, low, high, progress)}
    return "hull", {}


def _sample_heights(obj, low, high, progress=None):
    """(rows, cols) heights of the mesh's top surface above its lowest point, by downward
    rays every HEIGHTFIELD_CELL_M (addon/environment/heights.py).

    Args:
        progress: optional callable(fraction 0..1, text).
    """
    scale = np.linalg.norm(np.array(obj.matrix_world)[:3, :3], axis=0)
    cols = max(2, int(np.ceil((high[0] - low[0]) / HEIGHTFIELD_CELL_M)) + 1)
    rows = max(2, int(np.ceil((high[1] - low[1]) / HEIGHTFIELD_CELL_M)) + 1)
    shown = None
    if progress is not None:
        def shown(fraction):
            progress(0.0, f"terrain '{obj.name}' {fraction * 100:.0f}%")
    hits = ray_hits(obj, np.linspace(low[0], high[0], cols) / scale[0],
                    np.linspace(low[1], high[1], rows) / scale[1], (high[2] + 1.0) / scale[2],
                    shown)
    heights = np.where(np.isnan(hits), low[2], hits.astype(np.float64) * scale[2])
    return heights - 0.5 * (low[2] + high[2])


def read_colliders(scene, sources, warnings, progress=None):
    """(ColliderSpecs, animated collider objects) of the scene around the armatures ``sources``
    (``progress``: see read_collider)."""
    specs, animated = [], []
    for obj in colliders_in(scene, sources):
        spec = read_collider(obj, warnings, progress)
        if spec is None:
            continue
        if is_animated(obj):
            spec = ColliderSpec(spec.name, spec.kind, spec.pose_world, spec.half_extents_m,
                                spec.vertices_m, spec.heights_m, animated_poses=np.empty(0))
            animated.append(obj)
        specs.append(spec)
    return specs, animated
