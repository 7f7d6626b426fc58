"""Bake: simulate an armature's animation over a frame range and key the result."""

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import bpy
import numpy as np

from ..physics import RagdollError, TargetPose, target_from_world
from ..physics.recognition import role_report
from ..physics.tracking import MAX_ROOT_SPEED_MS, TrackingLog
from ..physics.transforms import rigid
from ..physics.world_report import world_summary
from . import live
from .action_writer import write_bone_action, write_object_action
from .armature_io import basis_channels, orthonormal_frames, require_armature
from .diagnostics import CURVES, highlight_worst_bones, key_diagnostics
from .ball.io import ball_object
from .load.io import key_load_copy
from .physics_rig import ensure_physics_rig
from .session import build_sessions, scene_fps
from .source_checks import (animation_warnings, evaluable, require_finite, require_finite_keys,
                            require_memory)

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


@dataclass(eq=False)
class CharacterFrames:
    """What one armature's animation asks for at every frame of the bake.

    Attributes:
        poses: (F, n, 4, 4) pose matrices of every bone (armature space).
        targets: many-frame physics.TargetPose.
        world: (F, n, 4, 4) world frames of every bone.
        grabs: (F,) the load's grab switch.
    """

    poses: np.ndarray
    targets: object
    world: np.ndarray
    grabs: np.ndarray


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
    """Simulate several armatures in one MuJoCo world and key each one's physics rig.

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
        require_finite_keys(source)
    start, end = shared_frame_range(sources, scene, frame_start, frame_end)
    progress = progress or (lambda fraction, text: None)
    frames = np.arange(start, end + 1)
    original_frame = scene.frame_current
    found = {source.name: [] for source in sources}
    with evaluable(sources, scene, found), live.suspended():
        sessions = build_sessions(sources, scene, configs)
        require_memory(sessions, start, end)
        interactive = bool(sessions[0].animated_colliders) or any(
            session.load is not None or session.ball is not None for session in sessions)
        adapted = any(session.feet is not None for session in sessions)
        read_first = interactive or adapted or len(sessions) > 1
        try:
            if read_first:
                blender_started = time.perf_counter()
                characters = _read_targets(sessions, sources, scene, frames, progress)
                blender_s = time.perf_counter() - blender_started
            else:
                characters, records, blender_s, physics_s = _read_and_simulate(
                    sessions, sources, scene, frames, progress)
        finally:
            scene.frame_set(original_frame)
    for session, source, character in zip(sessions, sources, characters):
        session.warnings += found[source.name] + _setting_warnings(session) + (
            animation_warnings(source, start, end, character.poses))

    if read_first:
        physics_started = time.perf_counter()
        for session, character in zip(sessions, characters):
            if session.feet is not None:
                character.world, _ = session.feet.place(character.world)
                character.targets = target_from_world(session.ragdoll, character.world)
        interactive = interactive or _may_touch(sessions, characters)
        simulate = _simulate_interactive if interactive else _simulate
        records = simulate(sessions, frames, characters, progress)
        physics_s = time.perf_counter() - physics_started

    keys_started = time.perf_counter()
    progress(0.95, "writing keys")
    reports = [_key_character(session, source, frames, character, record)
               for session, source, character, record
               in zip(sessions, sources, characters, records)]
    keys_s = time.perf_counter() - keys_started
    progress(1.0, "done")
    timing = {"total": time.perf_counter() - started, "physics": physics_s,
              "blender": blender_s, "keys": keys_s}
    for report in reports:
        report["timing_s"] = dict(timing)
        report["world"] = {"armatures": [source.name for source in sources],
                           "shared": len(sources) > 1}
    return reports


def _setting_warnings(session):
    """Warnings about settings the physics cannot follow as given: capped damping, and a
    ball fast enough to pass through the body between two physics steps."""
    warnings = []
    simulation, dt = session.simulation, session.ragdoll.physics_dt_s
    capped = simulation.damping_capped
    if capped:
        warnings.append(
            f"Damping kd {session.config.kd:g} is more than a {1 / dt:.0f} Hz physics step keeps "
            f"stable for {len(capped)} joint{'s' if len(capped) > 1 else ''} ("
            f"{', '.join(capped[:4])}{', ...' if len(capped) > 4 else ''}): they get the "
            "most that is stable; raise physics_hz for more")
    ball = session.ball
    if ball is not None and ball.speed_ms * dt > ball.radius_m:
        warnings.append(
            f"The ball '{ball.name}' moves {ball.speed_ms * dt * 100:.3g} cm per physics step "
            f"({ball.speed_ms:g} m/s at {1 / dt:.0f} Hz), more than its radius "
            f"({ball.radius_m * 100:g} cm): it can pass through the body without hitting it; "
            f"lower its speed below {ball.radius_m / dt:.3g} m/s, or raise physics_hz")
    return warnings


# How much nearer than their animations two characters may drift before they touch, m.
TOUCH_MARGIN_M = 0.5


def _may_touch(sessions, characters):
    """Whether any two characters' animations bring them within reach of each other, so their
    hits on each other must be watched frame by frame (see Simulation.near_another)."""
    for first in range(len(sessions)):
        for second in range(first + 1, len(sessions)):
            reach = (sessions[first].simulation.reach_m + sessions[second].simulation.reach_m
                     + TOUCH_MARGIN_M)
            gap = np.linalg.norm(characters[first].targets.root_pos
                                 - characters[second].targets.root_pos, axis=-1)
            if gap.min() < reach:
                return True
    return False


def _key_character(session, source, frames, character, record):
    """Key one armature's physics rig, load copy and ball; returns its report (no timing)."""
    log, carry, ball_pose = record.log, record.load_report(), record.ball_poses()
    targets = character.targets
    rig = ensure_physics_rig(source)
    basis = session.bridge.compose_basis(character.poses, session.layout.bones,
                                         log.body_world(), np.array(rig.matrix_world))
    location, quaternion, scale = basis_channels(basis)
    action = write_bone_action(
        rig, session.bridge.names, frames,
        {"location": location, "rotation_quaternion": quaternion, "scale": scale},
        f"{source.name}{ACTION_SUFFIX}")
    measures = log.summary(targets)
    diagnostics = _key_diagnostics(source, rig, action, frames, measures,
                                   log.joint_error_rad(targets), session.layout.names[1:])
    warnings = list(session.warnings)
    limit = measures["divergence_limit_m"]
    if measures["diverged"]:
        warnings.append(
            f"The simulation diverged at frame {measures['diverged_frame']}: its root rose more "
            f"than {limit:.2f} m above the animation's or moved faster than "
            f"{MAX_ROOT_SPEED_MS:g} m/s; lower kp, kd or the pin strength, or raise physics_hz")
    elif measures["left_animation_frame"] is not None:
        warnings.append(
            f"The root left the animation by more than {limit:.2f} m at frame "
            f"{measures['left_animation_frame']} without falling: something held it back or "
            "pushed it away; check the result")
    if carry is not None:
        load_action = key_load_copy(source, session.load, carry.pop("load_pose"), frames)
        carry["output_action"] = load_action.name
        if carry["grab_frames"] and not carry["held_frames"]:
            warnings.append(f"The hands never reached the load '{session.load.name}' while grab "
                            "was on: it was not lifted")
    if ball_pose is not None:
        ball = ball_object(source, session.ball.radius_m)
        write_object_action(ball, frames, ball_pose, f"{ball.name}{ACTION_SUFFIX}")
    world_report = world_summary(session.simulation, log, targets, session.feet)

    ragdoll = session.ragdoll
    report = {
        "version": REPORT_VERSION,
        "armature": source.name,
        "physics_rig": rig.name,
        "frame_start": int(frames[0]),
        "frame_end": int(frames[-1]),
        "frames": int(len(frames)),
        "fps": float(session.fps),
        "substeps": int(ragdoll.substeps),
        "physics_dt_s": float(ragdoll.physics_dt_s),
        "bodies": len(session.layout.bones),
        "dofs": int(len(ragdoll.joint_dof_adr) * 3 + 6),
        "simulated_bones": list(session.layout.names),
        "humanoid": bool(session.layout.humanoid),
        "total_mass_kg": float(session.layout.masses_kg.sum()),
        "settings": dict(session.settings),
        "root_rest_height_m": float(session.skeleton.rest_world[session.layout.bones[0], 2, 3]),
        "output_action": action.name,
        "warnings": warnings,
        "diagnostics": diagnostics,
    }
    report.update(measures)
    report.update(role_report(session.layout))
    report.update(world_report)
    if carry is not None:
        report["load"] = carry
    return report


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


class _FrameReader:
    """Evaluates every armature, frame by frame, into arrays for the whole range.

    One ``frame_set`` per frame serves every armature and the animated colliders. The bone
    world frames and targets worked out for a part of the range are kept, so they are never
    worked out twice.
    """

    def __init__(self, sessions, sources, scene, frames):
        count = len(frames)
        self.sessions, self.sources, self.scene, self.frames = sessions, sources, scene, frames
        self.poses = [np.empty((count, len(session.bridge.names), 4, 4)) for session in sessions]
        self.object_matrices = np.empty((len(sessions), count, 4, 4))
        self.grabs = np.zeros((len(sessions), count), dtype=bool)
        self._load_settings = [source.active_ragdoll.load for source in sources]
        self._animated = sessions[0].animated_colliders
        self._collider_matrices = {obj.name: np.empty((count, 4, 4)) for obj in self._animated}
        self._depsgraph = bpy.context.evaluated_depsgraph_get()
        self._world = [np.empty_like(poses) for poses in self.poses]
        self._targets = []
        for session in sessions:
            bodies = len(session.layout.bones)
            self._targets.append(TargetPose(np.empty((count, bodies - 1, 4)),
                                            np.empty((count, 3)), np.empty((count, 4)),
                                            np.empty((count, bodies, 3))))
        self._done = np.zeros((len(sessions), count), dtype=bool)

    def read(self, start, stop):
        """Evaluate the frames of indices ``start`` to ``stop`` (exclusive)."""
        for index in range(start, stop):
            self.scene.frame_set(int(self.frames[index]))
            for character, (session, source) in enumerate(zip(self.sessions, self.sources)):
                evaluated = source.evaluated_get(self._depsgraph)
                self.poses[character][index] = session.bridge.pose_matrices(evaluated)
                self.object_matrices[character, index] = evaluated.matrix_world
                self.grabs[character, index] = self._load_settings[character].grab
            for obj in self._animated:
                self._collider_matrices[obj.name][index] = np.array(obj.matrix_world)

    def targets(self, character, start, stop):
        """Many-frame TargetPose of one armature, frame indices ``start`` to ``stop`` - 1 (read)."""
        session = self.sessions[character]
        world = session.bridge.world_frames(self.object_matrices[character, start:stop, None],
                                            self.poses[character][start:stop])
        require_finite(session.source_name, session.bridge.names, self.frames[start:stop],
                       world)
        target = target_from_world(session.ragdoll, world)
        self._world[character][start:stop] = world
        kept = self._targets[character]
        for name in ("joint_quat", "root_pos", "root_quat", "com_pos"):
            getattr(kept, name)[start:stop] = getattr(target, name)
        self._done[character, start:stop] = True
        return target

    def characters(self):
        """One CharacterFrames per session (all frames read); stores the colliders' poses."""
        self.sessions[0].collider_poses.update(
            {name: orthonormal_frames(m) for name, m in self._collider_matrices.items()})
        result = []
        for character in range(len(self.sessions)):
            if not self._done[character].all():
                self.targets(character, 0, len(self.frames))
            result.append(CharacterFrames(self.poses[character], self._targets[character],
                                          self._world[character], self.grabs[character]))
        return result


def _read_targets(sessions, sources, scene, frames, progress):
    """Evaluate every armature at every frame; returns one CharacterFrames per session.

    The animated colliders' poses go to the sessions' shared ``collider_poses``.
    """
    reader = _FrameReader(sessions, sources, scene, frames)
    for start in range(0, len(frames), 100):
        progress(0.3 * start / len(frames), f"reading frame {frames[start]}")
        reader.read(start, min(start + 100, len(frames)))
    return reader.characters()


def _read_and_simulate(sessions, sources, scene, frames, progress):
    """Read the animation and simulate it at once, for a bake without per-frame interaction.

    While MuJoCo steps one chunk of frames in a worker thread (``World.step_many`` releases
    the GIL), the main thread has Blender evaluate the next chunk and plans its controls, so
    the worker does nothing but step and record. Blender is only ever called from the main
    thread.

    Returns:
        (CharacterFrames per session, _Record per session, seconds in the main thread
        reading and planning, seconds the worker stepped).
    """
    world = sessions[0].simulation.world
    reader = _FrameReader(sessions, sources, scene, frames)
    records = [_Record(session, frames, None) for session in sessions]
    bounds = _chunk_bounds(len(frames), len(sessions))
    stepping_s = [0.0]

    def plan(start, stop):
        """Read frames up to index ``stop`` and return the controls from ``start`` to it."""
        reader.read(start + 1 if start else 0, stop + 1)
        targets = [reader.targets(c, start, stop + 1) for c in range(len(sessions))]
        if not start:
            world.reset(int(frames[0]), [target[0] for target in targets])
            record_all()
        return world.control_rows([t[:-1] for t in targets], [t[1:] for t in targets])

    def record_all(_index=None):
        for record in records:
            record.log.record()

    def step(rows):
        begun = time.perf_counter()
        world.step_many(rows, record_all)
        stepping_s[0] += time.perf_counter() - begun

    started = time.perf_counter()
    rows = plan(*bounds[0])
    waited = 0.0
    with ThreadPoolExecutor(max_workers=1) as executor:
        pending = None
        for number in range(len(bounds)):
            if pending is not None:
                begun = time.perf_counter()
                pending.result()
                waited += time.perf_counter() - begun
            pending = executor.submit(step, rows)
            if number + 1 < len(bounds):
                rows = plan(*bounds[number + 1])
                stop = bounds[number + 1][1]
                progress(0.95 * stop / len(frames), f"simulating frame {frames[stop]}")
        begun = time.perf_counter()
        pending.result()
        waited += time.perf_counter() - begun
    reading_s = time.perf_counter() - started - waited
    characters = reader.characters()
    for record, character in zip(records, characters):
        record.character = character
    return characters, records, reading_s, stepping_s[0]


def _chunk_bounds(count, characters, first=24, chunk_rows=128):
    """(start, stop) frame indices of each stepping chunk over ``count`` frames.

    The first chunk is short, so stepping starts early; later ones hold about ``chunk_rows``
    frames for one character and fewer for several (the control rows grow with them).
    """
    size = max(16, chunk_rows // characters)
    bounds, start = [], 0
    stop = min(first, count - 1)
    while start < count - 1:
        bounds.append((start, stop))
        start, stop = stop, min(stop + size, count - 1)
    return bounds


class _Record:
    """What one armature's simulation leaves for its keys and report, frame by frame.

    Args:
        session: the armature's RagdollSession.
        frames: (F,) frame numbers.
        character: its CharacterFrames.
    """

    def __init__(self, session, frames, character):
        self.session, self.frames, self.character = session, frames, character
        simulation = session.simulation
        self.simulation, self.hold, self.posture = simulation, simulation.hold, simulation.posture
        self.log = TrackingLog(simulation, frames)
        count = len(frames)
        self.load_pose = np.empty((count, 4, 4))
        self.ball_pose = np.empty((count, 4, 4))
        self.held = np.zeros(count, dtype=bool)
        self.lean = np.zeros(count)
        self.support = np.zeros(count)
        self.ball = simulation.throwers[0] if simulation.throwers else None
        self.trunk_body = None
        if self.posture is not None:
            posture = self.posture
            self.trunk_body = posture.chest if posture.chest is not None else posture.spine
        self.trunk_bone = (session.layout.bones[self.trunk_body]
                           if self.trunk_body is not None else None)

    def record(self, index):
        """Copy the state at frame ``index`` (and the hold's measures once it carries)."""
        simulation, hold, posture = self.simulation, self.hold, self.posture
        self.log.record()
        if self.ball is not None:
            data = simulation.data
            self.ball_pose[index] = rigid(data.xmat[self.ball.body].reshape(3, 3),
                                          data.xpos[self.ball.body])
        if hold is None:
            return
        self.load_pose[index] = simulation.load_pose()
        self.held[index] = hold.held
        if index and hold.held and self.trunk_bone is not None:
            self.support[index] = posture.support_distance_m()
            if posture.direction is not None:
                simulated_up = simulation.body_world()[self.trunk_body, :3, 1]
                animated_up = self.character.world[index, self.trunk_bone, :3, 1]
                self.lean[index] = float(np.dot(animated_up - simulated_up, posture.direction))

    def ball_poses(self):
        """(F, 4, 4) world pose of the thrown ball, or None without one."""
        return self.ball_pose if self.ball is not None else None

    def load_report(self):
        """The report's ``load`` part (with the raw ``load_pose``), or None without a load."""
        hold, posture, held = self.hold, self.posture, self.held
        if hold is None:
            return None
        drops = [event for event in hold.events if event[0] == "dropped"]
        grab_frames = self.frames[self.character.grabs]
        lean, support = self.lean[held], self.support[held]
        return {
            "object": self.session.load.name,
            "mass_kg": float(self.session.load.mass_kg),
            "posture": posture.method,
            "grab_frames": ([int(grab_frames[0]), int(grab_frames[-1])]
                            if len(grab_frames) else None),
            "held_frames": int(held.sum()),
            "dropped": bool(drops),
            "drop_frame": int(drops[0][1]) if drops else None,
            "events": [{"event": kind, "frame": int(frame), "force_n": round(float(force), 1)}
                       for kind, frame, force in hold.events],
            "mean_trunk_lean_rad": float(lean.mean()) if held.any() else 0.0,
            "com_support_distance_m": {
                "mean": float(support.mean()) if held.any() else 0.0,
                "max": float(support.max()) if held.any() else 0.0},
            "com_in_support_fraction": float(np.mean(support == 0.0)) if held.any() else 0.0,
            "load_pose": self.load_pose,
        }


def _simulate_interactive(sessions, frames, characters, progress):
    """Step frame by frame with a load, thrown balls or animated colliders.

    The hold, the posture and the hits depend on the state, so controls are planned one
    frame at a time here (about 0.3 ms per frame more than the batched path).

    Returns:
        One _Record per session.
    """
    world = sessions[0].simulation.world
    records = [_Record(session, frames, character)
               for session, character in zip(sessions, characters)]
    collider_poses = sessions[0].collider_poses
    simulation = sessions[0].simulation
    world.reset(int(frames[0]), [character.targets[0] for character in characters])
    for record in records:
        record.record(0)
    for index in range(1, len(frames)):
        for name, poses in collider_poses.items():
            simulation.set_mocap_pose(name, poses[index])
        world.step_frame([character.targets[index - 1] for character in characters],
                         [character.targets[index] for character in characters],
                         [bool(character.grabs[index - 1]) for character in characters])
        for record in records:
            record.record(index)
        if index % 50 == 0:
            progress(0.3 + 0.65 * index / len(frames), f"simulating frame {frames[index]}")
    return records


def _simulate(sessions, frames, characters, progress, chunk_rows=256):
    """Step the ragdolls through their (read, foot-adapted) targets; one _Record per session.

    Controls are planned for a chunk of frames at a time in one vectorised pass (about
    ``chunk_rows`` frames for one character, fewer for several) and stepped in one
    World.step_many, so the per-frame Python work is a copy of the state and nothing else.
    """
    world = sessions[0].simulation.world
    records = [_Record(session, frames, character)
               for session, character in zip(sessions, characters)]
    world.reset(int(frames[0]), [character.targets[0] for character in characters])

    def record_all(_index=None):
        for record in records:
            record.log.record()
    record_all()
    for start, stop in _chunk_bounds(len(frames), len(sessions), chunk_rows, chunk_rows):
        rows = world.control_rows([character.targets[start:stop] for character in characters],
                                  [character.targets[start + 1:stop + 1]
                                   for character in characters])
        world.step_many(rows, record_all)
        progress(0.3 + 0.65 * stop / len(frames), f"simulating frame {frames[stop]}")
    return records
