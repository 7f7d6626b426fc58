"""Checks of what a bake reads before it simulates: is the armature evaluated, is it animated
over the range, are its sampled bones finite, is its scale one the physics can follow, and do
the frame arrays fit in memory."""

import contextlib
import os
import re

import bpy
import numpy as np

from ..physics import RagdollError
from .armature_io import SCALE_TOLERANCE, scale_text
from .bake_steps import PAUSE, run_inline

# A bake refuses when its per-frame arrays would need more than this share of the machine's
# memory, and never more than MEMORY_CAP_BYTES.
MEMORY_FRACTION = 0.5
MEMORY_CAP_BYTES = 8 * 2**30
# Pose change (matrix entries, Blender units) below which an armature counts as not moving.
STILL_TOLERANCE = 1e-6
# Blender keeps an infinite key as float32's largest value; a bone farther than this from
# the origin (m) is as unusable as an infinite one.
FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_DISTANCE_M = 1e6
# A bone's own scale (or the object's, relative to the one the ragdoll is built at) farther
# than this from 1 is named in a warning.
SCALED_BONE_TOLERANCE = 1e-2
_BONE_PATH = re.compile(r'pose\.bones\["(.+?)"\]\.(\w+)')


def view_layer(scene):
    """The view layer that evaluates ``scene`` for a bake: the context's when ``scene`` is the
    context's scene (what the artist sees), else the scene's first."""
    return bpy.context.view_layer if scene == bpy.context.scene else scene.view_layers[0]


def evaluated_depsgraph(scene):
    """The depsgraph of ``scene``'s view_layer, brought up to date (``scene.frame_set``
    evaluates it again for every frame)."""
    if scene == bpy.context.scene:
        return bpy.context.evaluated_depsgraph_get()
    layer = view_layer(scene)
    layer.update()
    return layer.depsgraph


def _is_evaluated(obj, scene):
    return obj.evaluated_get(evaluated_depsgraph(scene)).is_evaluated


class _Channels:
    """The transform channels of an object and its pose bones, to put back exactly."""

    NAMES = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle",
             "scale")

    def __init__(self, obj):
        self.obj = obj
        self.object = {name: tuple(getattr(obj, name)) for name in self.NAMES}
        bones = obj.pose.bones
        self.bones = {}
        for name in self.NAMES:
            values = np.empty(len(bones) * len(getattr(bones[0], name)), dtype=np.float32)
            bones.foreach_get(name, values)
            self.bones[name] = values

    def restore(self):
        """Put every channel back as it was read."""
        for name, value in self.object.items():
            setattr(self.obj, name, value)
        for name, values in self.bones.items():
            self.obj.pose.bones.foreach_set(name, values)
        self.obj.update_tag(refresh={"OBJECT", "DATA"})


@contextlib.contextmanager
def evaluable(sources, scene, warnings):
    """Within this block every armature of ``sources`` is evaluated by ``scene``'s view layer.

    Blender does not evaluate the animation of an armature that is disabled in viewports,
    in an excluded or disabled collection, or not in the scene: its pose stays the rest
    pose. Such an armature is enabled and linked to the scene's collection for the block,
    then put back exactly (flags, links, object and bone channels), and a warning says so.

    Args:
        warnings: {armature name: list} to append each armature's warning to.

    Raises:
        RagdollError: when an armature still is not evaluated (nothing is changed then).
    """
    restores = []
    try:
        for source in sources:
            if _is_evaluated(source, scene):
                continue
            if source.name not in scene.objects:
                reason = f"not in scene '{scene.name}'"
            elif source.hide_viewport:
                reason = "disabled in viewports"
            else:
                reason = (f"in a collection excluded from or disabled in view layer "
                          f"'{view_layer(scene).name}'")
            record = {"source": source, "channels": _Channels(source),
                      "hidden": source.hide_viewport, "linked": False}
            restores.append(record)
            source.hide_viewport = False
            if not _is_evaluated(source, scene) and source.name not in scene.collection.objects:
                scene.collection.objects.link(source)
                record["linked"] = True
            if not _is_evaluated(source, scene):
                raise RagdollError(
                    f"Armature '{source.name}' is not evaluated by view layer "
                    f"'{view_layer(scene).name}' ({reason}): enable it and its collection "
                    "in the Outliner, then bake again")
            warnings[source.name].append(
                f"Armature '{source.name}' is {reason}, where Blender does not evaluate its "
                "animation: it was enabled for the bake and put back as it was")
        yield
    finally:
        for record in reversed(restores):
            source = record["source"]
            if record["linked"]:
                scene.collection.objects.unlink(source)
            source.hide_viewport = record["hidden"]
            record["channels"].restore()


def _keyed_range(action, slot):
    """(first, last) keyed frame of a layered action's ``slot``, or None without keys."""
    low, high = np.inf, -np.inf
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot) if slot is not None else None
            for curve in bag.fcurves if bag is not None else ():
                if len(curve.keyframe_points):
                    first, last = curve.range()
                    low, high = min(low, first), max(high, last)
    return (low, high) if low <= high else None


def animation_warnings(source, start, end, poses):
    """Warnings about an armature whose pose does not change over the bake's frames.

    They say why: no animation at all, every NLA track muted (and no action), or a frame
    range outside the keyed frames. An armature whose pose changes gets none.

    Args:
        start, end: the bake's first and last frame.
        poses: (F, n, 4, 4) the pose matrices read at every frame.
    """
    if len(poses) > 1 and np.ptp(poses, axis=0).max() > STILL_TOLERANCE:
        return []
    animation = source.animation_data
    action = animation.action if animation else None
    tracks = list(animation.nla_tracks) if animation else []
    strips = [strip for track in tracks for strip in track.strips]
    solo = [track for track in tracks if track.is_solo]
    playing = [strip for track in (solo or tracks) if not track.mute
               for strip in track.strips if not strip.mute
               and (animation.use_nla and strip.action is not None)]
    name = source.name
    if action is None and not strips:
        return [f"Armature '{name}' has no animation (no action, no NLA strip): it bakes "
                "its current pose at every frame; give it an action if it should move"]
    if action is None and not playing:
        return [f"Every NLA track of '{name}' is muted (or the NLA is off) and it has no "
                "active action: it bakes its current pose; unmute a track in the NLA editor"]
    ranges = [(strip.frame_start, strip.frame_end) for strip in playing]
    keyed = _keyed_range(action, animation.action_slot) if action is not None else None
    if keyed is not None:
        ranges.append(keyed)
    if not ranges:
        return [f"Armature '{name}' has an action without keys: it bakes its current pose "
                "at every frame; key the action"]
    low, high = min(r[0] for r in ranges), max(r[1] for r in ranges)
    if end < low or start > high:
        return [f"Frames {start}-{end} lie outside the animation of '{name}' (keyed at frames "
                f"{low:g}-{high:g}): it holds one pose throughout; bake frames in "
                f"{low:g}-{high:g}"]
    return []


def _frame_list(frames):
    """'5-24, 30' for sorted frame numbers."""
    parts, first = [], None
    for index, frame in enumerate(frames):
        if first is None:
            first = frame
        if index + 1 == len(frames) or frames[index + 1] != frame + 1:
            parts.append(f"{first}" if first == frame else f"{first}-{frame}")
            first = None
    return ", ".join(parts)


def require_finite(name, bone_names, frames, world):
    """Raise RagdollError naming the bones and frames whose sampled transform is not finite
    (or is farther than MAX_DISTANCE_M).

    Args:
        name: the armature's name.
        bone_names: (n,) bone names in the order of ``world``.
        frames: (F,) frame numbers of ``world``.
        world: (F, n, 4, 4) sampled world frames of the bones.
    """
    bad = ~(np.isfinite(world).all(axis=(-2, -1))
            & (np.abs(world[..., :3, 3]) < MAX_DISTANCE_M).all(axis=-1))
    if not bad.any():
        return
    bones = [bone_names[b] for b in np.flatnonzero(bad.any(axis=0))]
    shown = ", ".join(f"'{bone}'" for bone in bones[:6]) + (
        f" and {len(bones) - 6} more" if len(bones) > 6 else "")
    raise RagdollError(
        f"Armature '{name}' has non-finite (NaN, infinite or beyond {MAX_DISTANCE_M:g} m) "
        f"transforms in bone"
        f"{'s' if len(bones) > 1 else ''} {shown} at frame"
        f"{'s' if bad.any(axis=1).sum() > 1 else ''} "
        f"{_frame_list([int(f) for f in frames[bad.any(axis=1)]])}: fix those keys (or "
        "drivers and constraints) in the Graph Editor, then bake again")


def _curves_in_play(source):
    """[(action, F-curves)] the armature's animation evaluates: its action's slot and the
    unmuted NLA strips' slots."""
    animation = source.animation_data
    if animation is None:
        return []
    pairs = [(animation.action, animation.action_slot)]
    pairs += [(strip.action, strip.action_slot) for track in animation.nla_tracks
              if not track.mute for strip in track.strips if not strip.mute]
    found = []
    for action, slot in pairs:
        if action is None or slot is None:
            continue
        bags = [strip.channelbag(slot) for layer in action.layers for strip in layer.strips]
        found.append((action, [curve for bag in bags if bag is not None
                               for curve in bag.fcurves]))
    return found


def require_finite_keys(source):
    """Raise RagdollError naming the keys of the armature's animation that are not finite
    (value or handle NaN, infinite or FLOAT32_MAX), with their bones and frames, before any
    frame is read."""
    run_inline(require_finite_keys_steps(source))


def require_finite_keys_steps(source):
    """``require_finite_keys`` as a step generator (addon/bake_steps.py), a curve per step."""
    bad = []
    for action, curves in _curves_in_play(source):
        for curve in curves:
            yield PAUSE
            count = len(curve.keyframe_points)
            points = np.empty((3, count * 2))
            for row, name in enumerate(("co", "handle_left", "handle_right")):
                curve.keyframe_points.foreach_get(name, points[row])
            values = points.reshape(3, count, 2)
            broken = ~(np.abs(values) < FLOAT32_MAX).all(axis=(0, 2))
            if broken.any():
                bone = _BONE_PATH.match(curve.data_path)
                where = (f"bone '{bone[1]}' ({bone[2]})" if bone
                         else f"'{curve.data_path}'")
                frames = points[0].reshape(count, 2)[broken, 0]
                shown = ", ".join("?" if not np.isfinite(f) else f"{f:g}" for f in frames[:5])
                bad.append(f"{where} of action '{action.name}' at frame"
                           f"{'s' if len(frames) > 1 else ''} {shown}")
    if bad:
        raise RagdollError(
            f"Armature '{source.name}' has non-finite (NaN or infinite) keys: "
            f"{'; '.join(sorted(set(bad))[:6])}: fix those keys in the Graph Editor, then "
            "bake again")


def bake_memory_bytes(sessions, count):
    """Estimated bytes of the per-frame arrays a bake of ``count`` frames keeps (see bake.py:
    poses, world frames, targets, the tracking log, the keyed channels and their buffers)."""
    total = 0
    for session in sessions:
        bones = len(session.bridge.names)
        bodies = len(session.layout.bones)
        model = session.simulation.model
        floats = (7 * 16 * bones + 10 * bones + 20 * bodies + model.nq + model.nv + model.nu
                  + 6 * len(session.ragdoll.foot_geoms) + 80)
        total += 8 * floats
    return total * count


def memory_limit_bytes():
    """(limit in bytes, what it is): a share of physical memory, at most MEMORY_CAP_BYTES."""
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        physical = None
    if physical and physical * MEMORY_FRACTION < MEMORY_CAP_BYTES:
        return int(physical * MEMORY_FRACTION), (
            f"{MEMORY_FRACTION:.0%} of this machine's {physical / 2**30:.1f} GiB")
    return MEMORY_CAP_BYTES, "the most one bake may use"


def require_memory(sessions, start, end):
    """Raise RagdollError when baking frames ``start``-``end`` needs more memory than allowed."""
    count = end - start + 1
    needed = bake_memory_bytes(sessions, count)
    limit, what = memory_limit_bytes()
    if needed > limit:
        raise RagdollError(
            f"Frames {start}-{end} ({count} frames) need about {needed / 2**30:.1f} GiB for the "
            f"bake's frame arrays, above the limit of {limit / 2**30:.1f} GiB ({what}): bake a "
            "shorter range, or the range in parts")


def _shown(items, most=6):
    """'a, b, c' of the first ``most`` items, with 'and N more' for the rest."""
    return ", ".join(items[:most]) + (f" and {len(items) - most} more" if len(items) > most
                                      else "")


def require_uniform_scale(name, frames, object_matrices):
    """Raise RagdollError naming the frames where the armature's world scale is not uniform
    and positive (the ragdoll cannot be stretched or mirrored), with the scale there.

    Args:
        frames: (F,) frame numbers.
        object_matrices: (F, 4, 4) the armature's evaluated world matrix at each frame.
    """
    linear = object_matrices[:, :3, :3]
    scale = np.linalg.norm(linear, axis=-2)
    mirrored = np.linalg.det(linear) <= 0
    bad = mirrored | (np.ptp(scale, axis=-1) > SCALE_TOLERANCE * scale.max(axis=-1))
    if not bad.any():
        return
    first = np.flatnonzero(bad)[0]
    kind = "mirrored (negative)" if mirrored[first] else "non-uniform"
    raise RagdollError(
        f"Armature '{name}' has a {kind} world scale at frame"
        f"{'s' if bad.sum() > 1 else ''} {_frame_list([int(f) for f in frames[bad]])} "
        f"(axis lengths {scale_text(scale[first])} at frame {int(frames[first])}): the ragdoll "
        "needs the same positive scale on all axes; key the object's scale the same on all "
        "axes and above 0")


def scale_warnings(name, bridge, simulated, frames, poses, hidden, object_matrices):
    """Warnings naming what the physics cannot follow in the armature's scale: bones hidden
    by a scale of 0 (simulated at their rest pose relative to their parents), simulated
    bones scaled otherwise (simulated at their rest size; the others keep their scale), and
    an object scale that changes over the frames (the ragdoll keeps the scale it was built
    at), each with its frames and values.

    Args:
        bridge: the armature's ArmatureBridge (bone order; ``built_scale`` set).
        simulated: (nb,) bone indices of the simulated bones.
        frames: (F,) frame numbers.
        poses: (F, n, 4, 4) the pose matrices read (stand-ins for hidden bones).
        hidden: (F, n) bool bones hidden by their own scale, or None.
        object_matrices: (F, 4, 4) the armature's world matrix at each frame.
    """
    warnings = []
    if hidden is not None and hidden.any():
        bones = [f"'{bridge.names[bone]}' at frame{'s' if hidden[:, bone].sum() > 1 else ''} "
                 f"{_frame_list([int(f) for f in frames[hidden[:, bone]]])}"
                 for bone in np.flatnonzero(hidden.any(axis=0))]
        warnings.append(
            f"Bones of '{name}' hidden by a scale of 0 ({_shown(bones)}) are simulated at their "
            "rest pose relative to their parents, and stay hidden in the baked pose")
    lengths = np.linalg.norm(poses[..., :3, :3], axis=-2)
    own = lengths.copy()
    child = bridge.parents >= 0
    own[:, child] /= lengths[:, bridge.parents[child]]
    off = np.abs(own - 1.0).max(axis=-1) > SCALED_BONE_TOLERANCE
    bones = []
    for bone in np.intersect1d(np.flatnonzero(off.any(axis=0)), simulated):
        frame, axis = np.unravel_index(np.abs(own[:, bone] - 1.0).argmax(), own[:, bone].shape)
        bones.append(f"'{bridge.names[bone]}' ({own[frame, bone, axis]:.3g} at frame "
                     f"{int(frames[frame])}; scaled at frames "
                     f"{_frame_list([int(f) for f in frames[off[:, bone]]])})")
    if bones:
        warnings.append(
            f"Scaled bones of '{name}': {_shown(bones)}. The physics simulates every bone at "
            "its rest size, so the baked pose of these bones and the bones below them is off "
            "the animation where they are scaled; animate location instead of scale, or "
            "apply the scale to the rest pose")
    scale = np.linalg.norm(object_matrices[:, :3, :3], axis=-2).mean(axis=-1)
    changed = np.abs(scale / bridge.built_scale - 1.0) > SCALED_BONE_TOLERANCE
    if changed.any():
        warnings.append(
            f"Armature '{name}' changes its object scale over the bake ({scale.min():.3g} to "
            f"{scale.max():.3g}; not {bridge.built_scale:.3g} at frames "
            f"{_frame_list([int(f) for f in frames[changed]])}): the ragdoll is built at scale "
            f"{bridge.built_scale:.3g} and keeps it, so the baked pose is off the animation at "
            "those frames; bake at one object scale (scale a parent of the result instead)")
    return warnings
