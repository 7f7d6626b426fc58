"""A fingerprint of every data-block in bpy.data, to show what an operation changed.

``before = snapshot()``, do something, ``diff(before, snapshot())`` lists every data-block
added, removed or changed, naming the aspect that changed: ``users``, ``props`` (custom
properties), ``transform``, ``pose``, ``animation`` (active action, slot, tweak mode, every
NLA track and strip: name, action, mute, solo, influence, frames...), ``keys`` (an action's
F-curves and keys), ``geometry`` and so on. A failed operation must give ``[]``; a
successful one only its own new data (filter the list by name).

``snapshot`` first evaluates the scene at its current frame (``frame_set``), so that the
channels an animation drives hold their animated values in both snapshots: a bake
evaluates frames, and that alone must not count as a change.
"""

import hashlib
import json

import bpy
import numpy as np

COLLECTIONS = ("actions", "armatures", "brushes", "cameras", "collections", "curves", "fonts",
               "grease_pencils", "images", "lattices", "libraries", "lights", "materials",
               "meshes", "metaballs", "node_groups", "objects", "particles", "scenes",
               "texts", "textures", "worlds")


def snapshot():
    """{"<collection>/<name>[@<library>]": {aspect: hash}} of every ID in bpy.data, the
    context's scene evaluated at its current frame first."""
    scene = bpy.context.scene
    if scene is not None:
        scene.frame_set(scene.frame_current)
    found = {}
    for collection in COLLECTIONS:
        for block in getattr(bpy.data, collection, ()):
            library = f"@{block.library.filepath}" if block.library else ""
            found[f"{collection}/{block.name}{library}"] = _aspects(block)
    return found


def diff(before, after):
    """Readable differences between two snapshots, e.g. "changed objects/Camera: animation";
    [] when nothing changed."""
    lines = [f"removed {key}" for key in sorted(before.keys() - after.keys())]
    lines += [f"added {key}" for key in sorted(after.keys() - before.keys())]
    for key in sorted(before.keys() & after.keys()):
        changed = sorted(aspect for aspect in before[key].keys() | after[key].keys()
                         if before[key].get(aspect) != after[key].get(aspect))
        if changed:
            lines.append(f"changed {key}: {', '.join(changed)}")
    return lines


def _hash(value):
    """sha256 (hex, 16 digits) of a JSON-able value or of numpy arrays in a list."""
    digest = hashlib.sha256()
    for part in value if isinstance(value, list) else [value]:
        if isinstance(part, np.ndarray):
            digest.update(part.tobytes())
        else:
            digest.update(json.dumps(part, sort_keys=True, default=repr).encode())
    return digest.hexdigest()[:16]


def _props(block):
    """Custom properties as plain values (ID pointers by name). Properties an add-on
    registered (the extension's settings groups) are not custom properties: Blender before
    5.0 stores them among them, and creates an empty group when one is first read."""
    def plain(value):
        if hasattr(value, "to_dict"):
            return value.to_dict()
        if hasattr(value, "to_list"):
            return value.to_list()
        if isinstance(value, bpy.types.ID):
            return f"ID:{value.name}"
        return value
    registered = block.bl_rna.properties.keys()
    return {key: plain(value) for key, value in block.items() if key not in registered}


def _floats(collection, attribute, width):
    values = np.empty(len(collection) * width, dtype=np.float32)
    collection.foreach_get(attribute, values)
    return values


def _aspects(block):
    aspects = {"users": block.users, "fake_user": block.use_fake_user,
               "props": _hash(_props(block))}
    if hasattr(block, "animation_data"):
        aspects["animation"] = _hash(_animation(block.animation_data))
    kind = type(block).__name__
    if isinstance(block, bpy.types.Action):
        aspects["keys"] = _hash(_action_keys(block))
    elif isinstance(block, bpy.types.Object):
        aspects.update(_object(block))
    elif isinstance(block, bpy.types.Mesh):
        aspects["geometry"] = _hash([_floats(block.vertices, "co", 3),
                                     len(block.edges), len(block.polygons)])
        aspects["materials"] = _hash([m.name if m else None for m in block.materials])
    elif isinstance(block, bpy.types.Armature):
        aspects["bones"] = _hash([(bone.name, bone.parent.name if bone.parent else None,
                                   list(bone.head_local), list(bone.tail_local))
                                  for bone in block.bones])
    elif isinstance(block, bpy.types.Collection):
        aspects["members"] = _hash([sorted(o.name for o in block.objects),
                                    sorted(c.name for c in block.children)])
    elif isinstance(block, bpy.types.Scene):
        aspects["frames"] = _hash([block.frame_current, block.frame_start, block.frame_end,
                                   block.render.fps, block.render.fps_base])
        aspects["camera"] = block.camera.name if block.camera else None
        aspects["members"] = _hash([sorted(o.name for o in block.collection.objects),
                                    sorted(c.name for c in block.collection.children)])
    aspects["type"] = kind
    return aspects


def _object(obj):
    parts = {
        "transform": _hash([list(map(list, obj.matrix_basis)), obj.rotation_mode,
                            obj.parent.name if obj.parent else None, obj.parent_type,
                            obj.parent_bone]),
        "data": obj.data.name if obj.data else None,
        "display": _hash([obj.hide_viewport, obj.hide_render, obj.hide_get()
                          if obj.name in bpy.context.view_layer.objects else None,
                          obj.show_in_front]),
        "constraints": _hash([(c.name, c.type, c.mute, c.influence) for c in obj.constraints]),
        "modifiers": _hash([(m.name, m.type, m.show_viewport) for m in obj.modifiers]),
    }
    if obj.type == "ARMATURE" and obj.pose is not None:
        bones = obj.pose.bones
        parts["pose"] = _hash([_floats(bones, "location", 3),
                               _floats(bones, "rotation_quaternion", 4),
                               _floats(bones, "rotation_euler", 3),
                               _floats(bones, "scale", 3),
                               [(b.name, b.rotation_mode, b.color.palette,
                                 [(c.name, c.type, c.mute, c.influence) for c in b.constraints],
                                 _props(b)) for b in bones]])
    return parts


def _animation(animation):
    """Plain description of an AnimData (None when there is none)."""
    if animation is None:
        return None
    action = animation.action
    return {
        "action": action.name if action else None,
        "slot": animation.action_slot.identifier if animation.action_slot else None,
        "tweak": animation.use_tweak_mode, "use_nla": animation.use_nla,
        "blend": [animation.action_blend_type, animation.action_influence,
                  animation.action_extrapolation],
        "active_track": animation.nla_tracks.active.name if animation.nla_tracks.active
        else None,
        "tracks": [{"name": track.name, "mute": track.mute, "solo": track.is_solo,
                    "lock": track.lock,
                    "strips": [{"name": strip.name,
                                "action": strip.action.name if strip.action else None,
                                "slot": strip.action_slot.identifier if strip.action_slot
                                else None,
                                "frames": [strip.frame_start, strip.frame_end,
                                           strip.action_frame_start, strip.action_frame_end,
                                           strip.scale, strip.repeat],
                                "blend": [strip.blend_type, strip.extrapolation,
                                          strip.influence, strip.use_animated_influence],
                                "mute": strip.mute}
                               for strip in track.strips]}
                   for track in animation.nla_tracks],
        "drivers": [(curve.data_path, curve.array_index, curve.mute)
                    for curve in animation.drivers],
    }


def _action_keys(action):
    """Slots, layers and every F-curve's path, index and (frame, value) keys."""
    parts = [[(slot.identifier, slot.target_id_type) for slot in action.slots],
             [layer.name for layer in action.layers]]
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                for curve in sorted(bag.fcurves, key=lambda c: (c.data_path, c.array_index)):
                    parts.append([bag.slot.identifier if bag.slot else None,
                                  curve.data_path, curve.array_index, curve.mute])
                    parts.append(_floats(curve.keyframe_points, "co", 2))
    return parts
