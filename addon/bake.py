"""Bake: read the armatures' animation, run the physics (physics.bake_run), write the keys.

Reading is addon/frame_reader.py (the run's frame source); the stepping strategies, the
recording and the physics part of the report are physics/bake_run.py; this module checks the
input, keys the physics rig, the load copy and the ball, and adds Blender's part of the
report (rig and action names, diagnostics curves).
"""

import time

import numpy as np

from ..physics import RagdollError
from ..physics.bake_run import physics_report, run_bake
from . import live
from .action_writer import write_bone_action_steps
from .armature_io import basis_channels, require_armature
from .clip_rate import clip_rate_warnings
from .diagnostics import CURVES, highlight_worst_bones, key_diagnostics
from .bake_steps import PAUSE, WRITING, Offload, run_inline
from .bake_transaction import transaction
from .feature_registry import blender_features
from .frame_reader import FrameReader
from .physics_rig import ensure_physics_rig
from .session import build_steps
from .source_bake import (bake_onto_source_steps, ragdoll_tracks_muted, source_basis,
                          source_writable, tweak_mode_left)
from .source_checks import (animation_warnings, evaluable, require_finite_keys_steps,
                            require_memory, scale_warnings)

REPORT_VERSION = 2
ACTION_SUFFIX = "_physics"


def frame_range(source, scene, frame_start=None, frame_end=None):
    """(start, end) to bake: the given frames, else the armature's custom range, else the scene's."""
    settings = source.active_ragdoll
    default_start, default_end = ((settings.frame_start, settings.frame_end)
                                  if settings.use_frame_range
                                  else (scene.frame_start, scene.frame_end))
    start = default_start if frame_start is None else int(frame_start)
    end = default_end if frame_end is None else int(frame_end)
    if end <= start:
        raise RagdollError(f"Frame range {start}-{end} is empty: the end frame must be after "
                           "the start frame")
    return start, end


def shared_frame_range(sources, scene, frame_start=None, frame_end=None):
    """(start, end) covering every armature's frame_range: one world steps them all."""
    ranges = [frame_range(source, scene, frame_start, frame_end) for source in sources]
    return min(start for start, _ in ranges), max(end for _, end in ranges)


def bake(source, scene, frame_start=None, frame_end=None, config=None, progress=None):
    """Simulate ``source`` over a frame range and key the physics rig with a new action.

    The source armature and its animation are only read. The result goes to the action
    ``<armature>_physics`` on the physics rig ``<armature>_ragdoll``; the scene's current frame
    is restored afterwards.

    Args:
        source: animated armature object.
        scene: the scene whose frames and fps are used.
        frame_start, frame_end: inclusive range; None for the default (see frame_range).
        config: physics.RagdollConfig, or None to read the armature's settings.
        progress: optional callable(fraction 0..1, text).

    Returns:
        The bake report (a JSON-ready dict).

    Raises:
        RagdollError: for bad input or an unstable simulation; nothing is written then.
    """
    return bake_together([source], scene, frame_start, frame_end, [config], progress)[0]


def bake_together(sources, scene, frame_start=None, frame_end=None, configs=None,
                  progress=None):
    """Simulate several armatures in one MuJoCo world and key each one's physics rig; a
    failure leaves the file as it was (bake_transaction), and NLA tweak mode is left for
    the bake and entered again. See ``_bake_together``."""
    return run_inline(bake_steps(sources, scene, frame_start, frame_end, configs, progress))


def bake_steps(sources, scene, frame_start=None, frame_end=None, configs=None, progress=None):
    """``bake_together`` as a step generator (addon/bake_steps.py): the modal bake's ticks
    and ``run_inline`` drive the same code. Closed before its end (a cancel), it undoes its
    writes as a failure does. Returns the reports."""
    with tweak_mode_left(sources) as tweaked, transaction():
        reports = yield from _bake_together(sources, scene, frame_start, frame_end, configs,
                                            progress)
    for report in reports:
        if report["armature"] in tweaked:
            report["warnings"].append(tweaked[report["armature"]])
    return reports


def _bake_together(sources, scene, frame_start=None, frame_end=None, configs=None,
                   progress=None):
    """Simulate several armatures in one MuJoCo world and key each one's physics rig (a step
    generator).

    They collide with each other and share the scene's colliders; see ``bake`` for what is
    read and written. The range covers every armature's (see shared_frame_range).

    Args:
        sources: distinct animated armature objects (one is a plain ``bake``).
        configs: one physics.RagdollConfig or None per armature (None: all from settings).

    Returns:
        One report per armature, in order; each names the others in ``world``.

    Raises:
        RagdollError: for bad input or an unstable simulation; nothing is written then.
    """
    started = time.perf_counter()
    if not sources:
        raise RagdollError("No armature to bake: select or name at least one")
    for source in sources:
        require_armature(source)
        yield from require_finite_keys_steps(source)
    start, end = shared_frame_range(sources, scene, frame_start, frame_end)
    progress = progress or (lambda fraction, text: None)
    frames = np.arange(start, end + 1)
    original_frame = scene.frame_current
    found = {source.name: [] for source in sources}
    with evaluable(sources, scene, found), live.suspended(), ragdoll_tracks_muted(sources):
        yield PAUSE
        sessions = yield from build_steps(sources, scene, configs, progress=progress)
        require_memory(sessions, start, end)
        reader = FrameReader(sessions, sources, scene, frames)
        try:
            run = yield Offload(run_bake, [session.simulation for session in sessions], frames,
                                reader, progress, reads=reader)
        finally:
            scene.frame_set(original_frame)
    for index, (session, source, character) in enumerate(zip(sessions, sources,
                                                             run.characters)):
        session.warnings += found[source.name] + _setting_warnings(session) + (
            animation_warnings(source, start, end, character.poses)) + scale_warnings(
            source.name, session.bridge, session.layout.bones, frames, character.poses,
            reader.hidden[index], reader.object_matrices[index]) + (
            clip_rate_warnings(source, session.fps))
    parts = yield Offload(lambda: [physics_report(record, session.config)
                                   for session, record in zip(sessions, run.records)])

    yield WRITING
    keys_started = time.perf_counter()
    progress(0.95, "writing keys")
    reports = []
    for index, (session, source, record, part) in enumerate(zip(sessions, sources,
                                                                run.records, parts)):
        reports.append((yield from _key_character(
            session, source, record, part, reader.object_matrices[index], scene, progress,
            reader.hidden_scales[index])))
    keys_s = time.perf_counter() - keys_started
    progress(1.0, "done")
    timing = {"total": time.perf_counter() - started, "physics": run.stepping_s,
              "blender": run.reading_s, "keys": keys_s}
    for report in reports:
        report["timing_s"] = dict(timing)
        # The armatures baked together in one physics world (physics/world.py).
        report["shared_world"] = {"armatures": [source.name for source in sources],
                                  "shared": len(sources) > 1}
    return reports


def _setting_warnings(session):
    """Warnings about settings the physics cannot follow as given: capped damping."""
    warnings = []
    simulation, dt = session.simulation, session.ragdoll.physics_dt_s
    capped = simulation.damping_capped
    if capped:
        warnings.append(
            f"Damping kd {session.config.kd:g} is more than a {1 / dt:.0f} Hz physics step keeps "
            f"stable for {len(capped)} joint{'s' if len(capped) > 1 else ''} ("
            f"{', '.join(capped[:4])}{', ...' if len(capped) > 4 else ''}): they get the "
            "most that is stable; raise physics_hz for more")
    return warnings


def _key_character(session, source, record, physics_part, object_matrices, scene, progress,
                   hidden_scales=None):
    """Key one armature's physics rig, its features' objects (the load's copy, the ball) and
    (Bake to: Source rig) the source's Ragdoll track; a step generator that returns its
    report (no timing).

    Args:
        physics_part: (report dict, warnings) of physics_report for ``record``.
        object_matrices: (F, 4, 4) the source's evaluated world matrix at each frame.
        hidden_scales: (F, n, 3) the bones' own scale where a scale of 0 hides them (1
            elsewhere), kept on the physics rig; None when no bone is hidden.
    """
    frames, log, targets = record.frames, record.log, record.character.targets
    measures, physics_warnings = physics_part
    measures["settings"] = dict(session.settings)
    rig = ensure_physics_rig(source)
    basis, (location, quaternion, scale) = yield Offload(
        _rig_basis, session, record.character.poses, log, np.array(rig.matrix_world))
    if hidden_scales is not None:
        scale = scale * hidden_scales
    action = yield from write_bone_action_steps(
        rig, session.bridge.names, frames,
        {"location": location, "rotation_quaternion": quaternion, "scale": scale},
        f"{source.name}{ACTION_SUFFIX}")
    yield PAUSE
    source_action = controls = None
    if source.active_ragdoll.bake_to == "SOURCE":
        refused = source_writable(source)
        if refused:
            session.warnings.append(refused)
        else:
            basis_on_source = yield Offload(source_basis, session.bridge, basis,
                                            np.array(rig.matrix_world), object_matrices)
            source_action, warnings, controls = yield from bake_onto_source_steps(
                source, scene, session.bridge, basis_on_source,
                frames, session.layout.names, object_matrices, progress)
            session.warnings += warnings
            yield PAUSE
    errors = yield Offload(log.joint_error_rad, targets)
    diagnostics = _key_diagnostics(source, rig, action, frames, measures, errors,
                                   session.layout.names[1:])
    yield PAUSE
    for feature in blender_features():
        if feature.key is not None:
            feature.key(session, source, measures, frames)
    report = {
        "version": REPORT_VERSION,
        "armature": source.name,
        "physics_rig": rig.name,
        "fps": float(session.fps),
        "output_action": action.name,
        "neutral_pose": session.neutral.label,
        "neutral_pose_fitted": session.neutral.fitted,
        "source_action": source_action,
        "control_rig": controls,
        "warnings": list(session.warnings) + physics_warnings,
        "diagnostics": diagnostics,
    }
    report.update(measures)
    return report


def _rig_basis(session, poses, log, rig_matrix):
    """(matrix_basis (F, n, 4, 4) of the physics rig's bones, their (location, quaternion,
    scale) channels) from the target poses and the bodies' world frames in the TrackingLog."""
    basis = session.bridge.compose_basis(poses, session.layout.bones, log.body_world(),
                                         rig_matrix)
    return basis, basis_channels(basis)


def _key_diagnostics(source, rig, action, frames, measures, errors, joint_names):
    """Key the measures on the rig and colour its worst bones; returns the report's part.

    Args:
        errors: (F, nb-1) joint error per frame, rad, in ``joint_names`` order.
    """
    settings = source.active_ragdoll_diagnostics
    bone_errors = ({name: errors[:, joint] for joint, name in enumerate(joint_names)}
                   if settings.per_bone else None)
    key_diagnostics(rig, action, frames, measures, bone_errors)
    worst = highlight_worst_bones(rig, measures["bones"], settings.highlight_count)
    return {"curves": [curve[0] for curve in CURVES], "per_bone": bool(settings.per_bone),
            "highlighted_bones": worst}
