"""Detected bone roles of an armature for the panel (in its neutral pose), cached per rest
pose, overrides and neutral-frame setting, and per animation where the neutral pose is a
frame of it.

The cache and the pending timers hold armature names of the open file: a file load and
``unregister`` drop them (``forget``).
"""

from dataclasses import dataclass, replace

import bpy
from bpy.app.handlers import persistent

from ..physics import RagdollError, plan_bodies
from ..physics.recognition import feature_availability
from ..physics.segments import UNSIMULATED_ROLES
from .armature_io import ArmatureBridge
from .neutral_io import EvaluationRefused, animation_signature, neutral_pose, neutral_warning
from .settings_io import role_overrides
from .session import rest_signature

# {armature name: (cache key, RoleSummary, animation signature or None)}
_cache = {}
# {armature name: the timer function registered to work out its RoleSummary}
_pending = {}


@dataclass(frozen=True)
class RoleSummary:
    """What the Bone Roles panel shows for one armature.

    Attributes:
        labels: {bone name: text}, the detected role and side, and whether it has a body.
        humanoid: whether the skeleton was recognised as a humanoid.
        bodies: number of simulated bodies.
        features: physics.recognition.feature_availability of the ragdoll.
        hidden: names of rig control/mechanism bones (listed only on request).
        error: the RagdollError message when the armature cannot be ragdolled, else ''.
        neutral: 'rest' or the frame whose pose the ragdoll is built in.
        neutral_warning: why that pose is not a standing humanoid, else ''.
        pending: the neutral pose needs the animation evaluated on a copy, which Blender
            does not allow while the panel draws: it is worked out right after (a timer)
            and the panel redrawn; nothing else is filled in meanwhile.
    """

    labels: dict
    humanoid: bool
    bodies: int
    features: dict
    hidden: frozenset
    error: str = ""
    neutral: object = "rest"
    neutral_warning: str = ""
    pending: bool = False


def role_summary(obj):
    """RoleSummary of armature ``obj`` (recomputed only when bones or overrides change)."""
    overrides = role_overrides(obj)
    settings = obj.active_ragdoll
    key = (rest_signature(obj).tobytes(), tuple(sorted(overrides.items())),
           float(settings.total_mass_kg), settings.use_neutral_frame, settings.neutral_frame)
    cached = _cache.get(obj.name)
    if cached is not None and cached[0] == key and (
            cached[2] is None or cached[2] == animation_signature(obj)):
        return cached[1]
    try:
        neutral = neutral_pose(obj, ArmatureBridge(obj), overrides)
        layout = plan_bodies(neutral.skeleton, settings.total_mass_kg, role_overrides=overrides)
    except EvaluationRefused:
        _summarise_later(obj.name)
        return RoleSummary({}, False, 0, {}, frozenset(), pending=True)
    except RagdollError as error:
        summary = RoleSummary({}, False, 0, {}, frozenset(), str(error))
    else:
        summary = replace(_summarise(neutral.skeleton.names, layout), neutral=neutral.label,
                          neutral_warning=neutral_warning(obj, neutral))
    animation = None if summary.neutral == "rest" else animation_signature(obj)
    _cache[obj.name] = (key, summary, animation)
    return summary


def _summarise_later(name):
    """Work out the RoleSummary of armature ``name`` from a timer (outside any draw, where
    the neutral pose's temporary scene is allowed), then redraw the screens."""
    if name in _pending:
        return

    def run():
        _pending.pop(name, None)
        obj = bpy.data.objects.get(name)
        if obj is not None and obj.type == "ARMATURE":
            role_summary(obj)
            for window in bpy.context.window_manager.windows:
                for area in window.screen.areas:
                    area.tag_redraw()

    _pending[name] = run
    bpy.app.timers.register(run, first_interval=0.0)


def _summarise(names, layout):
    roles = layout.bone_roles
    simulated = set(layout.names)
    labels = {}
    for index, name in enumerate(names):
        text = f"{roles.roles[index]} {roles.sides[index]}".strip().replace("_", " ")
        if roles.roles[index] not in UNSIMULATED_ROLES and name not in simulated:
            text += " (merged)"
        labels[name] = text
    hidden = frozenset(name for name, source in zip(names, roles.sources) if source == "rig")
    return RoleSummary(labels, layout.humanoid, len(layout.bones),
                       feature_availability(layout), hidden)


def forget():
    """Drop every cached RoleSummary and unregister the timers still pending."""
    _cache.clear()
    for run in _pending.values():
        if bpy.app.timers.is_registered(run):
            bpy.app.timers.unregister(run)
    _pending.clear()


@persistent
def on_load(*_args):
    """load_post handler: the cache names armatures of the file that was left."""
    forget()


def register():
    if on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(on_load)


def unregister():
    forget()
    while on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(on_load)
