"""Read the carried load from Blender, key its simulated motion on a copy, and show it
during live preview."""

from dataclasses import replace

import bpy
import numpy as np
from mathutils import Matrix

from ...physics import RagdollError
from ...physics.load.feature import LoadFeature
from ...physics.load.hold import GRAB_INPUT, LOAD_SETTINGS, LoadSpec
from ..armature_io import orthonormal_frames
from ..bake_transaction import restore_attributes
from ..physics_rig import SOURCE_KEY, find_physics_rig, find_tagged, tag
from ..settings_io import read_settings

LOAD_SUFFIX = "_physics"
GRAB_PATH = "active_ragdoll.load.grab"
LOAD_ROLE = "load_copy"
LOAD_KEY = "active_ragdoll_load"
# A mirrored load's copy keys the mirror-free part of its matrix; its delta scale mirrors it.
MIRROR_X = np.diag([-1.0, 1.0, 1.0, 1.0])
# The contact sheet's colours (addon/contact_sheet.py): the load where it stands, on top; its
# simulated copy, below.
TARGET_LOAD_COLOR = (0.6, 0.75, 1.0, 1.0)
LOAD_COLOR = (0.3, 0.8, 0.35, 1.0)


def grab_is_keyed(source):
    """Whether the armature's animation (action or NLA) keys the grab switch."""
    animation = source.animation_data
    if animation is None:
        return False
    actions = [animation.action] + [strip.action for track in animation.nla_tracks
                                    for strip in track.strips]
    for action in filter(None, actions):
        for layer in action.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    if any(curve.data_path == GRAB_PATH for curve in bag.fcurves):
                        return True
    return False


def _is_part_of_rig(obj, source):
    rig = find_physics_rig(source)
    chain = obj
    while chain is not None:
        if chain in (source, rig) or chain.get(SOURCE_KEY):
            return True
        chain = chain.parent
    return False


def read_load(source, warnings):
    """LoadSpec of the armature's load settings, or None when it carries nothing.

    Appends to ``warnings`` what the user should know (a keyed grab with no load, 0 kg).

    Raises:
        RagdollError: a load that is not a mesh, is part of the rig, has no volume, or a
            load setting out of range.
    """
    settings = source.active_ragdoll.load
    obj = settings.object
    if obj is None:
        if grab_is_keyed(source):
            warnings.append("Grab is keyed but no load is set: set a load object in the "
                            "Load panel (nothing was grabbed)")
        return None
    if obj.type != "MESH":
        raise RagdollError(f"Load '{obj.name}' is not a mesh (it is of type {obj.type}): "
                           "choose a mesh object")
    if _is_part_of_rig(obj, source):
        raise RagdollError(f"Load '{obj.name}' is part of the rig '{source.name}' (parented to "
                           "it): unparent it or choose another object")
    values = read_settings(source, LOAD_SETTINGS)
    mass = values["load_mass_kg"]
    if mass == 0:
        warnings.append(f"Load '{obj.name}' weighs 0 kg: it is ignored")
        return None
    mesh = obj.data
    if len(mesh.vertices) < 4:
        raise RagdollError(f"Load '{obj.name}' has {len(mesh.vertices)} vertices: it needs a "
                           "volume (at least 4 vertices not on one plane)")
    vertices = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", vertices)
    matrix = np.array(obj.matrix_world)
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    local = vertices.reshape(-1, 3) * scale
    centre = 0.5 * (local.min(axis=0) + local.max(axis=0))
    pose = orthonormal_frames(matrix)
    pose[:3, 3] = matrix[:3, :3] @ (centre / scale) + matrix[:3, 3]
    shape = ({"half_extents_m": 0.5 * np.ptp(local, axis=0)} if settings.use_box
             else {"hull_vertices_m": local - centre})
    return LoadSpec(obj.name, mass, pose, break_force_n=values["load_break_force_n"],
                    grab_distance_m=values["load_grab_distance_m"], **shape)


def load_copy(source, load):
    """``<load>_physics``: the copy of the load object (sharing its mesh) that shows the
    physics, found by its tag (``.001`` when another object has the name)."""
    original = bpy.data.objects[load.name]
    name = f"{original.name}{LOAD_SUFFIX}"
    copy = find_tagged(bpy.data.objects, source, LOAD_ROLE, legacy_name=name, name=name,
                       where=lambda found: found.get(LOAD_KEY, original.name) == original.name)
    if copy is None:
        copy = original.copy()
        copy.name = name
        copy.animation_data_clear()
        copy.parent = None
        tag(copy, source, LOAD_ROLE)
        copy[LOAD_KEY] = original.name
        for collection in original.users_collection or (bpy.context.scene.collection,):
            collection.objects.link(copy)
    copy.rotation_mode = "QUATERNION"
    return copy


def _mirrored(obj):
    """Whether ``obj``'s world matrix mirrors (a negative scale on an odd number of axes)."""
    return np.linalg.det(np.array(obj.matrix_world)[:3, :3]) < 0


def load_matrices(load, body_poses):
    """World matrices (..., 4, 4) of the load object for load-body world poses (..., 4, 4)."""
    original = bpy.data.objects[load.name]
    return body_poses @ np.linalg.inv(load.pose_world) @ np.array(original.matrix_world)


def key_load_copy(source, load, body_poses, frames):
    """Key the simulated load on its copy (a new action ``<load>_physics``); returns the action.

    The copy's delta transforms are cleared, but for a mirrored load, whose copy keys the
    unmirrored matrix and is mirrored by its delta scale (-1, 1, 1): object keys cannot mirror.

    Args:
        body_poses: (F, 4, 4) world pose of the load body at each frame.
    """
    from ..action_writer import write_object_action

    copy = load_copy(source, load)
    matrices = load_matrices(load, body_poses)
    mirrored = _mirrored(bpy.data.objects[load.name])
    restore_attributes(copy, "delta_location", "delta_rotation_euler",
                       "delta_rotation_quaternion", "delta_scale")
    copy.delta_location = copy.delta_rotation_euler = (0.0, 0.0, 0.0)
    copy.delta_rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
    copy.delta_scale = (-1.0, 1.0, 1.0) if mirrored else (1.0, 1.0, 1.0)
    if mirrored:
        matrices = matrices @ MIRROR_X
    return write_object_action(copy, frames, matrices, f"{load.name}{LOAD_SUFFIX}")


def grab_input(source):
    """The load's animated input at the evaluated frame: {"grab": the grab switch}."""
    return {GRAB_INPUT: bool(source.active_ragdoll.load.grab)}


def read_load_feature(source, session):
    """(LoadSpec or None, posture method) of the armature, for its session."""
    return read_load(source, session.warnings), source.active_ragdoll.load.posture


def load_features(spec, colliders):
    """[LoadFeature] of a (LoadSpec, posture method), none without a load."""
    load, posture = spec
    return [LoadFeature(load, posture)] if load is not None else []


def load_signature(source):
    """What about the load needs a rebuild when it changes (which object, its shape)."""
    settings = source.active_ragdoll.load
    obj = settings.object
    if obj is None or settings.load_mass_kg <= 0:
        return None
    return (obj.name, settings.use_box, tuple(obj.dimensions), len(obj.data.vertices))


def update_load_settings(session, source):
    """Apply load mass, break force, reach and posture method changes without a rebuild."""
    simulation = session.simulation
    feature = simulation.feature(LoadFeature)
    if feature is None:
        return
    values = read_settings(source, LOAD_SETTINGS)
    mass = values["load_mass_kg"]
    if mass > 0 and mass != feature.hold.load.mass_kg:
        feature.set_mass(simulation, mass)
    feature.hold.load = replace(feature.hold.load, break_force_n=values["load_break_force_n"],
                                grab_distance_m=values["load_grab_distance_m"])
    feature.posture.method = source.active_ragdoll.load.posture


def key_load(session, source, report, frames):
    """Key the baked load's copy from the report's raw ``load_pose`` (popped), and name its
    action in the report."""
    carry = report.get("load")
    if carry is not None:
        load = session.specs["load"][0]
        carry["output_action"] = key_load_copy(source, load, carry.pop("load_pose"),
                                               frames).name


def show_load(session, source):
    """Put the load's copy where the simulated load is (live preview)."""
    simulation = session.simulation
    feature = simulation.feature(LoadFeature)
    if feature is None:
        return
    load = session.specs["load"][0]
    copy = load_copy(source, load)
    if copy.animation_data and copy.animation_data.action:
        copy.animation_data.action = None
    copy.matrix_world = Matrix(load_matrices(load, feature.pose(simulation)).tolist())


def sheet_colours(scene, source):
    """The contact sheet's load ({the load object: colour} on top, {each mesh the bake made
    for ``source``: colour} below); BlenderFeature.sheet_colours."""
    load = source.active_ragdoll.load.object
    top = {load: TARGET_LOAD_COLOR} if load is not None and load.type == "MESH" else {}
    bottom = {obj: LOAD_COLOR for obj in scene.objects
              if obj.type == "MESH" and obj not in top and obj.get(SOURCE_KEY) == source.name}
    return top, bottom
