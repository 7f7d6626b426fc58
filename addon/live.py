"""Live preview: step the ragdoll in a frame-change handler while the timeline plays.

Module state holds one RagdollSession per live armature. Playing forward by one frame steps
the physics; any other frame change (a jump, a scrub, playing backwards) resets the ragdoll
to the animation at that frame, because physics can only run forward in time.
"""

import contextlib
import sys

import bpy
from bpy.app.handlers import persistent
from mathutils import Matrix

from ..physics import RagdollError

from .load_io import load_copy, load_matrices
from .physics_rig import ensure_physics_rig, write_pose
from .properties import config_from_object
from .session import RagdollSession, scene_fps

_sessions = {}
_live_names = set()
_state = {"suspended": 0, "running": False}


@contextlib.contextmanager
def suspended():
    """Within this block the handler does nothing (a bake's own frame changes)."""
    _state["suspended"] += 1
    try:
        yield
    finally:
        _state["suspended"] -= 1


def refresh_live_set():
    """Re-read which armatures have live preview on; forget sessions of the others."""
    _live_names.clear()
    for obj in bpy.data.objects:
        if obj.type == "ARMATURE" and obj.active_ragdoll.live:
            _live_names.add(obj.name)
    for name in list(_sessions):
        if name not in _live_names:
            del _sessions[name]


def forget(name=None):
    """Drop the cached session of one armature (or all), so the next frame rebuilds it."""
    if name is None:
        _sessions.clear()
    else:
        _sessions.pop(name, None)


def session_for(source, scene):
    """The live session of ``source``: reused, updated with new gains, or rebuilt."""
    fps = scene_fps(scene)
    config = config_from_object(source)
    session = _sessions.get(source.name)
    if session is None or not session.matches(source, fps, config):
        session = RagdollSession(source, fps, config)
        _sessions[source.name] = session
    elif session.config != config:
        session.simulation.apply_gains(config)
        session.config = config
    if session.simulation.hold is not None:
        session.update_load_settings(source)
    return session


def step_live(source, scene, depsgraph, reset=False):
    """Advance (or reset) the live ragdoll of ``source`` to the scene's current frame."""
    session = session_for(source, scene)
    rig = ensure_physics_rig(source)
    simulation = session.simulation
    frame = scene.frame_current
    pose, target, grab = session.read_target(source, depsgraph)
    if not reset and session.last_target is not None and simulation.frame == frame - 1:
        simulation.step_frame(session.last_target, target, grab=session.last_grab)
    else:
        simulation.reset(frame, target)
    session.last_target, session.last_grab = target, grab
    data, bodies = simulation.data, simulation.ragdoll.body_ids
    location, quaternion, scale = session.live_frames().channels(
        pose, data.xmat[bodies].reshape(-1, 3, 3), data.xpos[bodies], rig.matrix_world)
    write_pose(rig, location, quaternion, scale)
    if simulation.hold is not None:
        copy = load_copy(source, session.load)
        if copy.animation_data and copy.animation_data.action:
            copy.animation_data.action = None
        copy.matrix_world = Matrix(load_matrices(session.load, simulation.load_pose()).tolist())


def _detach_baked_action(rig):
    if rig.animation_data and rig.animation_data.action:
        rig.animation_data.action.use_fake_user = True
        rig.animation_data.action = None


@persistent
def on_frame_change(scene, depsgraph):
    """frame_change_post handler: step every live armature of the scene."""
    if _state["suspended"] or _state["running"] or not _live_names:
        return
    _state["running"] = True
    try:
        for name in tuple(_live_names):
            source = scene.objects.get(name)
            if source is None:
                continue
            try:
                step_live(source, scene, depsgraph)
            except RagdollError as error:
                source.active_ragdoll.status = str(error)
                print(f"Active Ragdoll: live preview of '{name}' stopped: {error}",
                      file=sys.stderr)
                _live_names.discard(name)
                _sessions.pop(name, None)
    finally:
        _state["running"] = False


@persistent
def on_load(*_args):
    """load_post handler: sessions hold objects of the old file; start afresh."""
    _sessions.clear()
    refresh_live_set()


def start(source, scene):
    """Turn live preview on for ``source``: the rig's baked action is kept but detached."""
    rig = ensure_physics_rig(source)
    _detach_baked_action(rig)
    source.active_ragdoll.status = ""
    source.active_ragdoll.live = True
    refresh_live_set()
    step_live(source, scene, bpy.context.evaluated_depsgraph_get(), reset=True)


_HANDLERS = ((bpy.app.handlers.frame_change_post, on_frame_change),
             (bpy.app.handlers.load_post, on_load))


def register():
    for handlers, function in _HANDLERS:
        if function not in handlers:
            handlers.append(function)


def unregister():
    for handlers, function in _HANDLERS:
        while function in handlers:
            handlers.remove(function)
    _sessions.clear()
    _live_names.clear()
