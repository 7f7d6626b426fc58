"""The frame rate a clip was made at, against the scene's: a clip played at another rate
plays faster or slower than it was made, and so does its physics.

An action tells its own rate by its custom property ``fps`` (frames per second, set by an
import pipeline or by hand). Blender's importers do not keep it on the action: the BVH
importer keys one key per BVH frame (unless Scale FPS) and may set the *scene's* rate (Update
Scene FPS); the FBX importer sets the scene's rate to the file's and keys at it. A clip
brought into a scene of another rate (appended, or the scene's rate changed afterwards)
then plays at the wrong speed with nothing to show it; with ``fps`` set, the bake says so.

A clip whose keys were converted to the scene's rate at import (keys every 0.2 frames for a
120 fps clip in a 24 fps scene) plays at its own speed and gets no warning: the speed is
``scene fps / (clip fps * key spacing in frames * NLA strip scale)``.
"""

import numpy as np

CLIP_FPS_KEY = "fps"
# Speeds this close to 1 are the clip's own.
SPEED_TOLERANCE = 0.01


def clip_rate_warnings(source, scene_fps):
    """A warning for each action the armature plays that plays at another speed than it was
    made at (see the module docstring)."""
    warnings = []
    for action, slot, strip_scale in _played(source):
        clip_fps = action.get(CLIP_FPS_KEY)
        if isinstance(clip_fps, bool) or not isinstance(clip_fps, (int, float)) or not (
                clip_fps > 0):
            continue
        spacing = _key_spacing(action, slot)
        if spacing is None:
            continue
        speed = scene_fps / (clip_fps * spacing * strip_scale)
        if abs(speed - 1.0) <= SPEED_TOLERANCE:
            continue
        strip = f" in an NLA strip scaled {strip_scale:g}" if strip_scale != 1.0 else ""
        warnings.append(
            f"Action '{action.name}' was made at {clip_fps:g} fps (its '{CLIP_FPS_KEY}' "
            f"property) and is keyed every {spacing:g} frames{strip}: in this {scene_fps:g} "
            f"fps scene it plays at {speed:.3g} times its speed; set the scene to "
            f"{clip_fps:g} fps, or give its NLA strip a scale of {strip_scale * speed:.3g}")
    return warnings


def _played(source):
    """(action, slot, playback scale) of the armature's action and unmuted NLA strips."""
    animation = source.animation_data
    if animation is None:
        return []
    played = [(animation.action, animation.action_slot, 1.0)]
    played += [(strip.action, strip.action_slot, strip.scale) for track in animation.nla_tracks
               if not track.mute for strip in track.strips if not strip.mute]
    return [entry for entry in played if entry[0] is not None and entry[1] is not None]


def _key_spacing(action, slot):
    """Median spacing (frames) of the keyed frames of ``slot`` in ``action``, or None with
    fewer than three."""
    frames = []
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            for curve in bag.fcurves if bag is not None else ():
                co = np.empty(len(curve.keyframe_points) * 2)
                curve.keyframe_points.foreach_get("co", co)
                frames.append(co[0::2])
    keyed = np.unique(np.concatenate(frames)) if frames else np.empty(0)
    return float(np.median(np.diff(keyed))) if len(keyed) >= 3 else None
