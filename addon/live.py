"""Live preview: step the ragdoll in a frame-change handler while the timeline plays.

Module state holds one RagdollSession per live armature; the live armatures of a scene share
one MuJoCo world, so they collide as in a bake of them together. Playing forward by one frame
steps the physics; any other frame change (a jump, a scrub, playing backwards) resets the
ragdolls to the animation at that frame, because physics can only run forward in time.
"""

import contextlib
import sys

import bpy
import numpy as np
from bpy.app.handlers import persistent
from mathutils import Matrix

from ..physics import RagdollError

from .feature_registry import blender_features
from .physics_rig import ensure_physics_rig, write_pose
from .session import build_sessions, scene_fps
from .settings_io import config_from_object
from .source_bake import show_animation, source_basis

# The pose bone channels Preview on Character writes (through matrix_basis), put back as they
# were: a matrix put back would round the scale and the rotation in float32.
POSE_CHANNELS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle",
                 "scale")
_sessions = {}
# {session name: the armature object it was built for}: a renamed armature is still found.
_sources = {}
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
            _drop(name)


def forget(name=None):
    """Drop the cached session of one armature (or all), so the next frame rebuilds it."""
    for dropped in (list(_sessions) if name is None else [name]):
        _drop(dropped)


def _alive(obj):
    """``obj`` while it is still an object of the file, else None (deleted, file closed)."""
    try:
        return obj if obj is not None and bpy.data.objects.get(obj.name) == obj else None
    except ReferenceError:
        return None


def _source_of(name):
    """The armature the session ``name`` was built for, under whatever name it has now, or
    None once it is gone."""
    if name in _sources:
        return _alive(_sources[name])
    return bpy.data.objects.get(name)


def _drop(name):
    """Forget the session ``name``, its armature's own pose given back first."""
    release_character(_sessions.pop(name, None), _source_of(name))
    _sources.pop(name, None)


def _end_renamed():
    """End the preview of every armature renamed or deleted since its session was built
    (the session is known by the old name): its pose is its own again, live is off and
    ``live_error`` says why."""
    for name in list(_sessions):
        source = _source_of(name)
        if source is not None and source.name == name:
            continue
        _live_names.discard(name)
        _drop(name)
        if source is not None and source.active_ragdoll.live:
            source.active_ragdoll.live_error = (
                f"Armature '{name}' was renamed '{source.name}' during live preview: the "
                "preview stopped; turn it on again")
            source.active_ragdoll.live = False
            print(f"Active Ragdoll: live preview of '{name}' stopped: it was renamed "
                  f"'{source.name}'", file=sys.stderr)


def live_session(name):
    """The live RagdollSession of armature ``name``: built on its first live frame, kept while
    it fits the armature, None once live preview stops, a file loads or ``forget`` drops it."""
    return _sessions.get(name)


def live_session_names():
    """Sorted names of the armatures that have a live session now."""
    return sorted(_sessions)


def sessions_for(sources, scene):
    """The live sessions of ``sources``, one world: reused (with new gains applied) while each
    still fits its armature and they are the world's characters, else rebuilt together."""
    fps = scene_fps(scene)
    configs = [config_from_object(source) for source in sources]
    sessions = [_sessions.get(source.name) for source in sources]
    together = all(sessions) and all(
        session.simulation.world is sessions[0].simulation.world for session in sessions) and (
        len(sessions[0].simulation.world.simulations) == len(sessions))
    if not together or not all(session.matches(source, fps, config)
                               for session, source, config in zip(sessions, sources, configs)):
        old = [_sessions.get(source.name) for source in sources]
        sessions = build_sessions(sources, scene, configs)
        for session, previous in zip(sessions, old):
            session.character_base = previous.character_base if previous else None
        _sessions.update((source.name, session) for source, session in zip(sources, sessions))
        _sources.update((source.name, source) for source in sources)
        return sessions
    for session, source, config in zip(sessions, sources, configs):
        if session.config != config:
            session.simulation.apply_gains(config)
            session.config = config
        session.update_features(source)
    return sessions


def live_sources(scene):
    """The scene's armatures with live preview on, in name order."""
    return [scene.objects[name] for name in sorted(_live_names) if name in scene.objects]


def step_live(source, scene, depsgraph, reset=False):
    """Advance (or reset) the live ragdoll of ``source`` to the scene's current frame.

    A live ``source`` steps with every other live armature of the scene (one world); one
    without live preview steps alone.
    """
    sources = live_sources(scene)
    step_together(sources if source in sources else [source], scene, depsgraph, reset)


def step_together(sources, scene, depsgraph, reset=False):
    """Advance (or reset) the ragdolls of ``sources``, one world, to the current frame."""
    sessions = sessions_for(sources, scene)
    rigs = [_rig_of(session, source) for session, source in zip(sessions, sources)]
    world = sessions[0].simulation.world
    frame = scene.frame_current
    if any(session.character_base is not None for session in sessions):
        for session, source in zip(sessions, sources):
            _put_back_pose(session, source)
        with suspended():
            scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
    reads = [session.read_target(source, depsgraph)
             for session, source in zip(sessions, sources)]
    targets = [target for _, target, _ in reads]
    continuing = not reset and world.frame == frame - 1 and all(
        session.last_target is not None for session in sessions)
    if continuing:
        world.step_frame([session.last_target for session in sessions], targets,
                         [session.last_inputs for session in sessions])
    else:
        world.reset(frame, targets, _targets_one_frame_on(sessions, sources, scene, frame))
    for session, source, rig, (pose, target, inputs) in zip(sessions, sources, rigs, reads):
        session.last_target, session.last_inputs = target, inputs
        _show(session, source, rig, pose)
        if source.active_ragdoll.live_on_character:
            _show_on_character(session, source, rig)
        else:
            release_character(session, source)


def _targets_one_frame_on(sessions, sources, scene, frame):
    """Each source's TargetPose at ``frame`` + 1, read ahead and the scene put back on
    ``frame``: a reset starts moving as the animation does, as a bake starts."""
    with suspended():
        scene.frame_set(frame + 1)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        following = [session.read_target(source, depsgraph, keep=False)[1]
                     for session, source in zip(sessions, sources)]
        scene.frame_set(frame)
    return following


def _rig_of(session, source):
    """The physics rig of ``source``, checked in full once per session (its bones cannot
    change while the session fits the source) and kept where the source is."""
    rig = session.live_rig
    try:
        valid = rig is not None and bpy.data.objects.get(rig.name) is rig
    except ReferenceError:
        valid = False
    if not valid:
        rig = session.live_rig = ensure_physics_rig(source)
    elif rig.matrix_world != source.matrix_world:
        rig.matrix_world = source.matrix_world
    return rig


def _show(session, source, rig, pose):
    """Write the simulated pose onto the physics rig, and each feature's objects (the load's
    copy, the ball)."""
    simulation = session.simulation
    data, bodies = simulation.data, simulation.ragdoll.body_ids
    location, quaternion, scale = session.live_frames().channels(
        pose, data.xmat[bodies].reshape(-1, 3, 3), data.xpos[bodies], rig.matrix_world)
    write_pose(rig, location, quaternion, scale)
    for feature in blender_features():
        if feature.show is not None:
            feature.show(session, source)


def _show_on_character(session, source, rig):
    """Pose ``source`` itself as the physics rig (Preview on Character), remembering its own
    pose the first time (release_character puts it back)."""
    if session.character_base is None:
        session.character_base = {bone.name: [tuple(getattr(bone, channel))
                                              for channel in POSE_CHANNELS]
                                  for bone in source.pose.bones}
        _watch_saves(True)
    names = session.bridge.names
    rig_basis = np.array([np.array(rig.pose.bones[name].matrix_basis) for name in names])
    basis = source_basis(session.bridge, rig_basis[None], np.array(rig.matrix_world),
                         np.array(source.matrix_world)[None])[0]
    for name, matrix in zip(names, basis):
        source.pose.bones[name].matrix_basis = Matrix(matrix.tolist())


def _put_back_pose(session, source):
    """Give ``source``'s pose bones the channel values they had before the preview wrote to
    them (the animation then re-poses the animated channels)."""
    base = session.character_base
    if base is None or source is None:
        return
    for bone in source.pose.bones:
        for channel, values in zip(POSE_CHANNELS, base.get(bone.name, ())):
            setattr(bone, channel, values)


def release_character(session, source):
    """End Preview on Character for ``source``: its pose is its own again, re-evaluated from
    its animation at the current frame."""
    if session is None or session.character_base is None:
        return
    _put_back_pose(session, source)
    session.character_base = None
    _watch_saves(any(other.character_base is not None for other in _sessions.values()))
    scene = bpy.context.scene
    if scene is not None:
        with suspended():
            scene.frame_set(scene.frame_current)


def _watch_saves(on):
    """Have on_save run before every save only while some armature shows the physics on
    itself: a Python handler inside every save would catch a Ctrl+C that a command-line save
    must end with (Blender reports a handler's exception and saves on)."""
    handlers = bpy.app.handlers.save_pre
    if on and on_save not in handlers:
        handlers.append(on_save)
    while not on and on_save in handlers:
        handlers.remove(on_save)


def detach_baked_action(rig):
    if rig.animation_data and rig.animation_data.action:
        rig.animation_data.action.use_fake_user = True
        rig.animation_data.action = None


@persistent
def on_frame_change(scene, depsgraph):
    """frame_change_post handler: step every live armature of the scene."""
    if _state["suspended"] or _state["running"] or not _live_names:
        return
    _end_renamed()
    sources = live_sources(scene)
    if not sources:
        return
    _state["running"] = True
    try:
        step_together(sources, scene, depsgraph)
    except Exception as error:
        stop(sources, error)
    finally:
        _state["running"] = False


def error_text(error):
    """One line for an error that stopped live preview: a RagdollError's own message, or
    the type and message of an unexpected exception."""
    if isinstance(error, RagdollError):
        return str(error)
    return f"unexpected {type(error).__name__}: {error} (please report it)"


def stop(sources, error):
    """Turn live preview off for ``sources`` after ``error``; its text goes to each one's
    ``live_error`` (shown in the sidebar) and one line to stderr."""
    text = error_text(error)
    for source in sources:
        settings = source.active_ragdoll
        settings.live_error = text
        settings.status = ""
        settings.live = False
        _live_names.discard(source.name)
        _drop(source.name)
    names = ", ".join(f"'{source.name}'" for source in sources)
    print(f"Active Ragdoll: live preview of {names} stopped: {text}", file=sys.stderr)


@persistent
def on_save(*_args):
    """save_pre handler: a file saved during Preview on Character holds each armature's own
    pose, as it was before the preview (the next live frame shows the physics again)."""
    held = [(session, bpy.data.objects.get(name)) for name, session in _sessions.items()
            if session.character_base is not None]
    for session, source in held:
        _put_back_pose(session, source)
    if held:
        with suspended():
            bpy.context.scene.frame_set(bpy.context.scene.frame_current)


@persistent
def on_load_pre(*_args):
    """load_pre handler: every armature of the file being left gets its own pose back."""
    forget()


@persistent
def on_load(*_args):
    """load_post handler: sessions hold objects of the old file; start afresh."""
    _sessions.clear()
    _sources.clear()
    _watch_saves(False)
    refresh_live_set()


def start(source, scene):
    """Turn live preview on for ``source``: the rig's baked action is kept but detached, and
    a Ragdoll track of a bake onto the source is muted, so the preview follows the animation.

    Raises:
        RagdollError: when the first step fails; live preview is off again then.
    """
    rig = ensure_physics_rig(source)
    detach_baked_action(rig)
    show_animation(source)
    source.active_ragdoll.status = ""
    source.active_ragdoll.live_error = ""
    source.active_ragdoll.live = True
    refresh_live_set()
    try:
        step_live(source, scene, bpy.context.evaluated_depsgraph_get(), reset=True)
    except Exception as error:
        together = live_sources(scene)
        stop(together if source in together else [source], error)
        raise RagdollError(f"Live preview stopped: {error_text(error)}") from error


_HANDLERS = ((bpy.app.handlers.frame_change_post, on_frame_change),
             (bpy.app.handlers.load_pre, on_load_pre),
             (bpy.app.handlers.load_post, on_load))


def register():
    for handlers, function in _HANDLERS:
        if function not in handlers:
            handlers.append(function)


def unregister():
    forget()
    for handlers, function in _HANDLERS + ((bpy.app.handlers.save_pre, on_save),):
        while function in handlers:
            handlers.remove(function)
    _sessions.clear()
    _sources.clear()
    _live_names.clear()
