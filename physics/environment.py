"""The world the ragdoll moves in: static and animated colliders from the scene.

Colliders become geoms of MuJoCo's world: planes, boxes, convex hulls (MuJoCo collides with
a mesh's convex hull) and height fields for terrain. An animated collider is a mocap body
whose pose is set every frame.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from .errors import RagdollError
from .transforms import quat_from_matrix

ENVIRONMENT_GROUP = 0
COLLIDER_KINDS = ("plane", "box", "hull", "heightfield")
# More vertices than this in a mesh collider that is not a height field: its hull is used
# and the user is told (MuJoCo collides with convex hulls anyway).
HULL_VERTEX_LIMIT = 2000


@dataclass(frozen=True, eq=False)
class ColliderSpec:
    """One collider.

    Attributes:
        name: the Blender object's name.
        kind: one of COLLIDER_KINDS.
        pose_world: (4, 4) rigid world pose of the geom's frame (box/plane centre, hull
            origin, height field centre at its lowest level).
        half_extents_m: (3,) half size (box; plane uses x, y).
        vertices_m: (k, 3) hull vertices in the geom frame (hull).
        heights_m: (rows, cols) height field samples relative to the pose's origin, rows along
            y, cols along x (heightfield).
        animated_poses: (F, 4, 4) world pose per bake frame for an animated collider, or None.
    """

    name: str
    kind: str
    pose_world: np.ndarray
    half_extents_m: np.ndarray = None
    vertices_m: np.ndarray = None
    heights_m: np.ndarray = None
    animated_poses: np.ndarray = None

    def __post_init__(self):
        if self.kind not in COLLIDER_KINDS:
            raise ValueError(f"collider kind must be one of {COLLIDER_KINDS}")

    def is_floor(self):
        """Whether this is a static horizontal plane at z = 0: the floor the animation was
        made on, where feet need no placement."""
        return (self.kind == "plane" and self.animated_poses is None
                and abs(self.pose_world[2, 3]) < 1e-4 and self.pose_world[2, 2] > 1 - 1e-6)


def add_colliders(spec, colliders):
    """Add colliders to the world of ``spec``; returns {collider name: mocap body name}."""
    mocap = {}
    for index, collider in enumerate(colliders):
        parent = spec.worldbody
        pose = collider.pose_world
        placement = {"pos": pose[:3, 3], "quat": quat_from_matrix(pose[:3, :3])}
        if collider.animated_poses is not None:
            name = f"collider_{index}_mocap"
            parent = spec.worldbody.add_body(name=name, mocap=True, **placement)
            placement = {}
            mocap[collider.name] = name
        geom = {"name": f"collider_{index}", "group": ENVIRONMENT_GROUP, "info": collider.name,
                **placement}
        if collider.kind == "plane":
            parent.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[*collider.half_extents_m[:2], 1.0], **geom)
        elif collider.kind == "box":
            parent.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=list(map(float, collider.half_extents_m)), **geom)
        elif collider.kind == "hull":
            spec.add_mesh(name=f"collider_{index}_mesh",
                          uservert=np.asarray(collider.vertices_m, float).ravel().tolist())
            parent.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"collider_{index}_mesh",
                            **geom)
        else:
            heights = np.asarray(collider.heights_m, float)
            base = heights.min()
            top = max(heights.max() - base, 1e-3)
            if "pos" in geom:
                geom["pos"] = geom["pos"] + pose[:3, :3] @ np.array([0.0, 0.0, base])
            spec.add_hfield(name=f"collider_{index}_hfield", nrow=heights.shape[0],
                            ncol=heights.shape[1],
                            size=[*collider.half_extents_m[:2], top, 0.1],
                            userdata=((heights - base) / top).ravel().tolist())
            parent.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD,
                            hfieldname=f"collider_{index}_hfield", **geom)
    return mocap


def collider_label(spec, geom_name):
    """How a message names an environment geom of ``spec``: "the collider '<object>'" for a
    scene collider (add_colliders keeps the object's name in the geom's info), else the
    geom's own name ("the ground")."""
    info = spec.geom(geom_name).info
    return f"the collider '{info}'" if info else f"the {geom_name.replace('_', ' ')}"


def check_collider_mesh(name, vertex_count, face_count):
    """Raise RagdollError for a mesh that cannot collide (no faces)."""
    if face_count == 0 or vertex_count < 3:
        raise RagdollError(f"Collider '{name}' has no faces: give it faces or turn its "
                           "'Ragdoll Collider' toggle off")
