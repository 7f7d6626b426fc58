"""Render a contact sheet: the animated target (top row) over the baked ragdoll (bottom row).

The scene's own meshes deformed by the armature show the character: the animation on top
(the Ragdoll track muted for it), the physics below when the bake went onto the source rig.
Otherwise armatures do not render, so the rigs get temporary capsule meshes parented to their
simulated bones, drawn by Workbench (headless, no GPU needed), and a camera that follows the
character from the side. Each feature adds its own objects to the rows (BlenderFeature's
``sheet_colours``: the load where it stands in the scene on top, its simulated copy and a
thrown ball below). Everything added for the render is
removed again afterwards, and every object's colour and visibility restored.
"""

import os
import tempfile

import bpy
import numpy as np
from mathutils import Vector

from .feature_registry import blender_features
from .session import RagdollSession
from .source_bake import ragdoll_track

TARGET_COLOR = (0.35, 0.55, 0.95, 1.0)
RAGDOLL_COLOR = (0.95, 0.55, 0.2, 1.0)
# Camera offset from the character's root (m): beside it, a little in front and above.
CAMERA_OFFSET = Vector((3.6, -1.6, 0.2))
# The "side" view: this far to the character's left of the way its root travels over the
# sheet, level with the root, so the feet show against stairs and ground in profile.
SIDE_DISTANCE_M = 4.2
VIEWS = ("three-quarter", "side")


def default_frames(first, last, count=6):
    """``count`` frames spread evenly from frame ``first`` to ``last``."""
    return sorted({int(round(f)) for f in np.linspace(first, last, count)})


def _capsule_mesh(name, radius, length, segments=12, rings=4):
    """Capsule mesh along +Y from 0 to ``length`` (a bone's axis), ``radius`` thick."""
    angles = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    profile = []
    for ring in range(rings + 1):
        phi = np.pi / 2 * ring / rings
        profile.append((-radius * np.cos(phi), radius * np.sin(phi)))
    for ring in range(rings, -1, -1):
        phi = np.pi / 2 * ring / rings
        profile.append((length + radius * np.cos(phi), radius * np.sin(phi)))
    vertices = [(r * np.cos(a), y, r * np.sin(a)) for y, r in profile for a in angles]
    faces = []
    for i in range(len(profile) - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            faces.append((a, b, b + segments, a + segments))
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    return mesh


def _add_capsules(rig, layout, color, collection):
    objects = []
    for name, radius, length in zip(layout.names, layout.radii_m, layout.lengths_m):
        scale = rig.matrix_world.to_scale()[0]
        mesh = _capsule_mesh(f"sheet_{rig.name}_{name}", radius / scale, length / scale)
        obj = bpy.data.objects.new(mesh.name, mesh)
        obj.color = color
        collection.objects.link(obj)
        obj.parent = rig
        obj.parent_type = "BONE"
        obj.parent_bone = name
        # Bone parenting puts the child at the bone's tail; move it back to the head.
        obj.matrix_parent_inverse.identity()
        obj.location = (0.0, -rig.data.bones[name].length, 0.0)
        objects.append(obj)
    return objects


def character_meshes(scene, armature):
    """The scene's meshes deformed by ``armature`` (an Armature modifier on it)."""
    return [obj for obj in scene.objects if obj.type == "MESH" and any(
        modifier.type == "ARMATURE" and modifier.object == armature
        for modifier in obj.modifiers)]


def row_objects(scene, source):
    """Scene meshes that belong to one row only, with the colour they get there: every
    feature's own (BlenderFeature.sheet_colours).

    Returns:
        ({object: colour} of the top row, {object: colour} of the bottom row).
    """
    target, ragdoll = {}, {}
    for feature in blender_features():
        if feature.sheet_colours is not None:
            top, bottom = feature.sheet_colours(scene, source)
            target.update(top)
            ragdoll.update(bottom)
    return target, ragdoll


def _side_offset(scene, source, root_bone, frames):
    """Camera offset (Vector) to the left of the way the root travels from the first of
    ``frames`` to the last (the armature's +X when it does not travel)."""
    roots = []
    for frame in (frames[0], frames[-1]):
        scene.frame_set(frame)
        roots.append(source.matrix_world @ source.pose.bones[root_bone].head)
    travel = roots[1] - roots[0]
    travel.z = 0.0
    if travel.length < 0.1:
        left = source.matrix_world.to_3x3() @ Vector((1.0, 0.0, 0.0))
    else:
        left = Vector((-travel.y, travel.x, 0.0))
    left.z = 0.0
    return left.normalized() * SIDE_DISTANCE_M


def _render_frame(scene, frame, path, camera, source, root_bone, offset):
    scene.frame_set(frame)
    root = source.matrix_world @ source.pose.bones[root_bone].head
    camera.location = root + offset
    camera.rotation_euler = (root - camera.location).to_track_quat("-Z", "Y").to_euler()
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(path)
    pixels = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    result = pixels.reshape(image.size[1], image.size[0], 4)
    bpy.data.images.remove(image)
    return result


def render_contact_sheet(scene, source, rig, frames, path, width=320, height=240,
                         companions=(), view="three-quarter"):
    """Render ``frames`` of ``source`` (top) and its physics ``rig`` (bottom) into one PNG.

    ``companions``: (armature, physics rig) pairs of other characters to show in the same
    rows, such as those baked in one world with ``source``; the camera follows ``source``.
    ``view``: one of VIEWS, "three-quarter" (beside, in front and above) or "side" (level,
    to the left of the way the character goes).
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, not {view!r}")
    layout = RagdollSession(source, scene).layout
    body = character_meshes(scene, source)
    track = ragdoll_track(source)
    playing = track is not None and not track.mute
    on_source = bool(body) and playing
    collection = bpy.data.collections.new("contact_sheet")
    scene.collection.children.link(collection)
    target_objects = (list(body) if body
                      else _add_capsules(source, layout, TARGET_COLOR, collection))
    ragdoll_objects = (list(body) if on_source
                       else _add_capsules(rig, layout, RAGDOLL_COLOR, collection))
    for other, other_rig in companions:
        other_layout = RagdollSession(other, scene).layout
        target_objects += _add_capsules(other, other_layout, TARGET_COLOR, collection)
        ragdoll_objects += _add_capsules(other_rig, other_layout, RAGDOLL_COLOR, collection)
    characters = {source, rig, *(obj for pair in companions for obj in pair)}
    saved = (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
             scene.render.resolution_percentage, scene.render.filepath, scene.frame_current,
             scene.camera)
    hidden = [obj for obj in scene.objects if obj.type == "MESH"
              and obj.users_collection[0] is not collection and obj.hide_render is False
              and obj.parent in characters and obj not in body]
    target_extra, ragdoll_extra = row_objects(scene, source)
    extras = {obj: (obj.hide_render, tuple(obj.color))
              for obj in (*target_extra, *ragdoll_extra, *body)}
    try:
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.display.shading.color_type = "OBJECT"
        scene.render.resolution_x, scene.render.resolution_y = width, height
        scene.render.resolution_percentage = 100
        scene.render.image_settings.file_format = "PNG"
        camera = _camera(collection)
        scene.camera = camera
        for obj in hidden:
            obj.hide_render = True
        for obj, color in (*target_extra.items(), *ragdoll_extra.items()):
            obj.color = color
        target_objects = target_objects + [o for o in target_extra if not extras[o][0]]
        ragdoll_objects = ragdoll_objects + [o for o in ragdoll_extra if not extras[o][0]]
        rows = []
        with tempfile.TemporaryDirectory() as folder:
            for followed, show, hide, color in (
                    (source, target_objects, ragdoll_objects, TARGET_COLOR),
                    (source if on_source else rig, ragdoll_objects, target_objects,
                     RAGDOLL_COLOR)):
                for obj in hide:
                    obj.hide_render = True
                for obj in show:
                    obj.hide_render = False
                for obj in body:
                    obj.color = color
                if playing:
                    track.mute = color == TARGET_COLOR
                offset = (CAMERA_OFFSET if view == "three-quarter"
                          else _side_offset(scene, followed, layout.names[0], frames))
                tiles = [_render_frame(scene, f, os.path.join(folder, f"{f}.png"), camera,
                                       followed, layout.names[0], offset) for f in frames]
                rows.append(np.concatenate(tiles, axis=1))
        _save_png(np.concatenate(rows[::-1], axis=0), path)
    finally:
        if playing:
            track.mute = False
        for obj in hidden:
            obj.hide_render = False
        for obj, (hide_render, color) in extras.items():
            obj.hide_render, obj.color = hide_render, color
        (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
         scene.render.resolution_percentage, scene.render.filepath, frame,
         scene.camera) = saved
        scene.frame_set(frame)
        for obj in list(collection.objects):
            data = obj.data
            bpy.data.objects.remove(obj)
            if isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)
            else:
                bpy.data.cameras.remove(data)
        bpy.data.collections.remove(collection)


def _camera(collection):
    data = bpy.data.cameras.new("contact_sheet_camera")
    data.lens = 40.0
    camera = bpy.data.objects.new(data.name, data)
    collection.objects.link(camera)
    return camera


def _save_png(pixels, path):
    """Write an (h, w, 4) float RGBA array (bottom row first, Blender's order) as PNG."""
    height, width = pixels.shape[:2]
    image = bpy.data.images.new("contact_sheet", width=width, height=height, alpha=True)
    try:
        image.pixels.foreach_set(np.ascontiguousarray(pixels, dtype=np.float32).ravel())
        image.filepath_raw = path
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)
