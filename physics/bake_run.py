"""Run a bake: step a world of characters through every frame of an animation, and record.

The caller (Blender's side, addon/bake.py) supplies the animation through a frame source;
this module chooses how to step and records what the keys and the report need:

- **chunked** (no feature needs per-frame decisions, one character, no foot placement):
  MuJoCo steps a chunk of frames in a worker thread (``World.step_many`` releases the GIL)
  while the main thread has the frame source read the next chunk, so reading the animation
  and simulating it overlap;
- **plain**: every frame read first, then stepped in chunks (several characters out of each
  other's reach, or foot placement, which adapts all targets first);
- **interactive**: every frame read first, then stepped one frame at a time, when a feature
  acts on the state (a load, a ball), colliders are animated or characters come within
  reach of each other.

A frame source is any object with:

- ``read(start, stop)``: evaluate the animation at frame indices ``start`` to ``stop`` - 1
  (called in order, from the main thread only);
- ``targets(character, start, stop)``: the many-frame TargetPose of one character over frame
  indices already read;
- ``characters()``: one CharacterFrames per character, once every frame is read;
- ``collider_poses()``: {animated collider name: (F, 4, 4) world poses}, once every frame is
  read.
"""

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np

from .config import SETTINGS
from .feature_registry import feature_kinds
from .recognition import role_report
from .simulation import target_from_world
from .tracking import MAX_ROOT_SPEED_MS, TrackingLog

# How much nearer than their animations two characters may drift before they touch, m.
TOUCH_MARGIN_M = 0.5
# Frames read before the first chunk of a chunked run; frame rows per chunk afterwards.
FIRST_CHUNK_FRAMES = 24
CHUNK_ROWS = 128
# Frames read per call while a run reads everything first (progress is shown between calls).
READ_BATCH_FRAMES = 100
# Frames whose controls a frame-by-frame run plans at once (64 x 25 steps x 149 controls is
# 1.9 MB for one character).
PLAN_FRAMES = 64


@dataclass(eq=False)
class CharacterFrames:
    """What one character's animation asks for at every frame of the bake.

    Attributes:
        poses: (F, n, 4, 4) pose matrices of every bone (armature space).
        targets: many-frame physics.TargetPose.
        world: (F, n, 4, 4) world frames of every bone.
        inputs: {name: (F,) values} of the features' animated inputs (a load's ``grab``).
    """

    poses: np.ndarray
    targets: object
    world: np.ndarray
    inputs: dict


class CharacterRecord:
    """What one character's run leaves for its keys and report, frame by frame.

    Attributes:
        log: the physics.tracking.TrackingLog of its state.
        recorders: the physics.features.Recorder of each feature that records.
        character: its CharacterFrames (set once every frame is read).
    """

    def __init__(self, simulation, frames, character=None):
        self.simulation, self.frames, self.character = simulation, frames, character
        self.log = TrackingLog(simulation, frames)
        self.recorders = [recorder for recorder in (feature.recorder(simulation, frames)
                                                    for feature in simulation.features)
                          if recorder is not None]

    def record(self, index):
        """Copy the state at frame ``index``, for the log and every feature."""
        self.log.record()
        for recorder in self.recorders:
            recorder.record(index, self.character.world)

    def feature_reports(self):
        """{recorder name: its report part} (raw pose arrays included, for the keys)."""
        return {recorder.name: recorder.report(self.character.inputs)
                for recorder in self.recorders}


@dataclass(eq=False)
class RunResult:
    """A finished run.

    Attributes:
        characters: CharacterFrames of each character (targets as stepped: foot-adapted).
        records: CharacterRecord of each character.
        reading_s: seconds the main thread spent having the frame source read and planning.
        stepping_s: seconds spent stepping and recording.
        strategy: 'chunked', 'plain' or 'interactive'.
    """

    characters: list
    records: list
    reading_s: float
    stepping_s: float
    strategy: str


def run_bake(simulations, frames, source, progress=None):
    """Step ``simulations`` (one world) through ``frames``, read from ``source``.

    Features that adapt targets (foot placement) change every frame's targets first.

    Args:
        simulations: each character's physics.simulation.Simulation, features attached;
            they share one World.
        frames: (F,) frame numbers.
        source: the frame source (see the module docstring).
        progress: optional callable(fraction 0..1, text).

    Returns:
        RunResult.

    Raises:
        RagdollError: when the simulation becomes unstable, or the source refuses a frame.
    """
    progress = progress or (lambda fraction, text: None)
    interactive = bool(simulations[0].ragdoll.mocap_bodies) or any(
        simulation.interactive for simulation in simulations)
    adapted = any(feature.adapts_targets for simulation in simulations
                  for feature in simulation.features)
    if not (interactive or adapted or len(simulations) > 1):
        return _read_and_simulate(simulations, frames, source, progress)
    started = time.perf_counter()
    for start in range(0, len(frames), READ_BATCH_FRAMES):
        progress(0.3 * start / len(frames), f"reading frame {frames[start]}")
        source.read(start, min(start + READ_BATCH_FRAMES, len(frames)))
    read = source.characters()
    reading_s = time.perf_counter() - started
    started = time.perf_counter()
    for simulation, frames_of in zip(simulations, read):
        adapters = [feature for feature in simulation.features if feature.adapts_targets]
        for feature in adapters:
            frames_of.world = feature.adapt_targets(simulation, frames_of.world, frames)
        if adapters:
            frames_of.targets = target_from_world(simulation.ragdoll, frames_of.world)
    interactive = interactive or _may_touch(simulations, read)
    if interactive:
        records = _simulate_interactive(simulations, frames, read, source.collider_poses(),
                                        progress)
    else:
        records = _simulate(simulations, frames, read, progress)
    return RunResult(read, records, reading_s, time.perf_counter() - started,
                     "interactive" if interactive else "plain")


def _may_touch(simulations, characters):
    """Whether any two characters' animations bring them within reach of each other, so their
    hits on each other must be watched frame by frame (see Simulation.near_another)."""
    for first in range(len(simulations)):
        for second in range(first + 1, len(simulations)):
            reach = (simulations[first].reach_m + simulations[second].reach_m
                     + TOUCH_MARGIN_M)
            gap = np.linalg.norm(characters[first].targets.root_pos
                                 - characters[second].targets.root_pos, axis=-1)
            if gap.min() < reach:
                return True
    return False


def chunk_bounds(count, characters, first=FIRST_CHUNK_FRAMES, chunk_rows=CHUNK_ROWS):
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


def _read_and_simulate(simulations, frames, source, progress):
    """The chunked run: read the next chunk while the worker steps this one.

    Blender (the frame source) is only ever called from the main thread.
    """
    world = simulations[0].world
    records = [CharacterRecord(simulation, frames) for simulation in simulations]
    bounds = chunk_bounds(len(frames), len(simulations))
    stepping_s = [0.0]

    def plan(start, stop):
        """Read frames up to index ``stop`` and return the controls from ``start`` to it."""
        source.read(start + 1 if start else 0, stop + 1)
        targets = [source.targets(c, start, stop + 1) for c in range(len(simulations))]
        if not start:
            world.reset(int(frames[0]), [target[0] for target in targets],
                        [target[1] for target in targets])
            record_logs()
        return world.control_rows([t[:-1] for t in targets], [t[1:] for t in targets])

    record_logs = _log_recorder(records)

    def step(rows):
        begun = time.perf_counter()
        world.step_many(rows, record_logs)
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
    characters = source.characters()
    for record, character in zip(records, characters):
        record.character = character
    return RunResult(characters, records, reading_s, stepping_s[0], "chunked")


def _log_recorder(records):
    """A callable(frame index=None) that records every character's TrackingLog: what the
    chunked paths record (their characters have no feature that records)."""
    def record_logs(_index=None):
        for record in records:
            record.log.record()
    return record_logs


def _simulate_interactive(simulations, frames, characters, collider_poses, progress):
    """Step frame by frame: features act on the state between frames (about 0.3 ms per frame
    more than the chunked paths). Returns one CharacterRecord per character."""
    world = simulations[0].world
    records = [CharacterRecord(simulation, frames, character)
               for simulation, character in zip(simulations, characters)]
    world.reset(int(frames[0]), [character.targets[0] for character in characters],
                [character.targets[1] for character in characters])
    for record in records:
        record.record(0)
    planned = _PlannedRows(world, characters)
    for index in range(1, len(frames)):
        for name, poses in collider_poses.items():
            simulations[0].set_mocap_pose(name, poses[index])
        world.step_frame([character.targets[index - 1] for character in characters],
                         [character.targets[index] for character in characters],
                         [{name: values[index - 1] for name, values in character.inputs.items()}
                          for character in characters],
                         partial(planned.rows, index - 1))
        for record in records:
            record.record(index)
        if index % 50 == 0:
            progress(0.3 + 0.65 * index / len(frames), f"simulating frame {frames[index]}")
    return records


class _PlannedRows:
    """The controls of the characters' own targets, planned PLAN_FRAMES frames at a time in
    one vectorised pass (World.control_rows), for World.step_frame to use in the frames no
    feature changes: planning one frame at a time cost 0.3 ms a frame on the walk. The
    controls hold the joints' damping (the velocity feed-forward), so a change of gains (a
    blow that makes the body limp, a grab) plans again from that frame.

    Args:
        world: the physics.world.World.
        characters: each character's frames read (``targets``: many-frame TargetPose).
    """

    def __init__(self, world, characters):
        self.world, self.characters = world, characters
        self._start, self._rows, self._gains = 0, np.zeros((0,)), None

    def rows(self, index):
        """(substeps, nu) controls from frame index ``index`` to the next, with the gains
        as they are now."""
        gains = [simulation.control_gains() for simulation in self.world.simulations]
        if gains != self._gains or not self._start <= index < self._start + len(self._rows):
            stop = min(index + PLAN_FRAMES, len(self.characters[0].targets) - 1)
            self._start, self._gains = index, gains
            self._rows = self.world.control_rows(
                [character.targets[index:stop] for character in self.characters],
                [character.targets[index + 1:stop + 1] for character in self.characters])
        return self._rows[index - self._start]


def _simulate(simulations, frames, characters, progress, chunk_rows=256):
    """Step through targets read beforehand, a chunk of frames per World.step_many, with
    controls planned for the chunk in one vectorised pass. One CharacterRecord each."""
    world = simulations[0].world
    records = [CharacterRecord(simulation, frames, character)
               for simulation, character in zip(simulations, characters)]
    world.reset(int(frames[0]), [character.targets[0] for character in characters],
                [character.targets[1] for character in characters])
    record_logs = _log_recorder(records)
    record_logs()
    for start, stop in chunk_bounds(len(frames), len(simulations), chunk_rows, chunk_rows):
        rows = world.control_rows([character.targets[start:stop] for character in characters],
                                  [character.targets[start + 1:stop + 1]
                                   for character in characters])
        world.step_many(rows, record_logs)
        progress(0.3 + 0.65 * stop / len(frames), f"simulating frame {frames[stop]}")
    return records


def physics_report(record, config):
    """The physics part of one character's bake report (JSON-ready but for the raw load and
    ball poses under ``load`` / ``ball``, which the keys need), and its warnings: the core's
    figures, each registered feature's section (FeatureKind.report), each feature's
    recorder's and warnings.

    Args:
        record: the character's CharacterRecord of a finished run.
        config: the physics.config.RagdollConfig it ran with.

    Returns:
        (report dict, list of warnings).
    """
    simulation, log = record.simulation, record.log
    targets = record.character.targets
    for feature in simulation.features:
        targets = feature.reported_targets(simulation, targets, record.frames)
    layout, ragdoll = simulation.ragdoll.layout, simulation.ragdoll
    measures = log.summary(targets)
    fps = 1.0 / ragdoll.frame_dt_s
    warnings = []
    limit = measures["divergence_limit_m"]
    if measures["diverged"]:
        warnings.append(
            f"The simulation diverged at frame {measures['diverged_frame']}: its root rose more "
            f"than {limit:.2f} m above the animation's or moved faster than "
            f"{MAX_ROOT_SPEED_MS:g} m/s; lower kp, kd or the pin strength, or raise physics_hz")
    elif measures["left_animation_frame"] is not None:
        warnings.append(_left_animation_warning(measures["left_animation_frame"], limit,
                                                record.frames, targets.root_pos, fps))
    report = {
        "frame_start": int(record.frames[0]),
        "frame_end": int(record.frames[-1]),
        "frames": int(len(record.frames)),
        "substeps": int(ragdoll.substeps),
        "physics_dt_s": float(ragdoll.physics_dt_s),
        "bodies": len(layout.bones),
        "dofs": int(len(ragdoll.joint_dof_adr) * 3 + 6),
        "simulated_bones": list(layout.names),
        "humanoid": bool(layout.humanoid),
        "total_mass_kg": float(layout.masses_kg.sum()),
        "settings": {setting.name: float(getattr(config, setting.name)) for setting in SETTINGS},
        "root_rest_height_m": float(layout.skeleton.rest_world[layout.bones[0], 2, 3]),
    }
    report.update(measures)
    report.update(role_report(layout))
    report["deepest_penetration_m"] = float(log.deepest_contact_m.max())
    for kind in feature_kinds():
        if kind.report is not None:
            report.update(kind.report(simulation, log, targets, report))
    report["per_frame"]["external_force_n"] = [[round(float(v), 3) for v in row]
                                               for row in log.external_force_n]
    report["per_frame"]["external_torque_nm"] = [[round(float(v), 3) for v in row]
                                                 for row in log.external_torque_nm]
    for key, values in (("external_force_norm_n", log.external_force_n),
                        ("external_torque_norm_nm", log.external_torque_nm)):
        report["per_frame"][key] = [round(float(v), 3)
                                    for v in np.linalg.norm(values, axis=-1)]
    report.update(record.feature_reports())
    for feature in simulation.features:
        warnings += feature.warnings(simulation, record.frames, report)
    for kind in feature_kinds():
        if kind.warnings is not None:
            warnings += kind.warnings(report)
    return report, warnings


def _left_animation_warning(left_frame, limit_m, frames, root_pos, fps):
    """Why the root left the animation at ``left_frame``: the animation's root jumping
    faster than MAX_ROOT_SPEED_MS at or before it (a loop starting over, a cut), which no
    body can follow, else something in the world.

    Args:
        frames: (F,) frame numbers; root_pos: (F, 3) the animation's root positions, m.
    """
    steps = np.linalg.norm(np.diff(root_pos, axis=0), axis=-1)
    jumps = np.nonzero(steps * fps > MAX_ROOT_SPEED_MS)[0]
    before = jumps[frames[jumps + 1] <= left_frame]
    if not len(before):
        return (f"The root left the animation by more than {limit_m:.2f} m at frame "
                f"{left_frame} without falling: something held it back or pushed it away; "
                "check the result")
    jump = before[-1]
    more = len(jumps) - 1
    again = (f"; it jumps {more} more time{'s' if more > 1 else ''} in the baked frames"
             if more else "")
    return (f"The root left the animation by more than {limit_m:.2f} m at frame {left_frame} "
            f"because the animation's root jumps {steps[jump]:.2f} m from frame "
            f"{frames[jump]} to {frames[jump + 1]} (a loop that starts over, or a cut{again}), "
            "which no body can follow; bake each loop on its own, or make the loop carry on "
            "where it ends (a Cycles modifier's Repeat with Offset on the root's location)")
