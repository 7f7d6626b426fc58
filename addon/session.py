"""Armatures' ragdolls (skeleton, MuJoCo model, simulation) built from Blender data, alone or
sharing one world."""

import bpy
import numpy as np

from ..physics import CharacterSpec, RagdollError, build_world, plan_bodies, simulate_world
from ..physics.config import SETTINGS
from .armature_io import ArmatureBridge, LiveFrames
from .bake_steps import PAUSE, Offload, run_inline
from .environment.io import read_colliders
from .feature_registry import blender_features, feature_signatures, frame_inputs
from .neutral_io import animation_signature, neutral_pose, neutral_warning
from .settings_io import all_settings, config_from_object, role_overrides


def scene_fps(scene):
    """Frames per second of a scene (fps / fps_base)."""
    return scene.render.fps / scene.render.fps_base


def rest_signature(source):
    """Array that changes when the armature's bones, rest pose or object scale change.

    It holds Blender's float32 values as they are (foreach_get's fast path)."""
    bones = source.data.bones
    rest = np.empty(len(bones) * 16 + 3, dtype=np.float32)
    bones.foreach_get("matrix_local", rest[:-3])
    rest[-3:] = source.matrix_world.to_scale()
    return rest


def neutral_signature(source):
    """The artist's neutral-frame setting: (use a picked frame, that frame)."""
    settings = source.active_ragdoll
    return bool(settings.use_neutral_frame), int(settings.neutral_frame)


class RagdollSession:
    """Build the ragdoll of ``source``, alone in its MuJoCo world, and keep what stepping it needs.

    Args:
        source: the animated armature object.
        scene: the scene it is in (its colliders join the world).
        config: physics.RagdollConfig; read from the armature's settings when None.
        fps: animation frame rate (default: the scene's).

    Raises:
        RagdollError: for an unusable armature or invalid settings.

    Several armatures sharing one world are built with ``build_sessions``.
    """

    def __init__(self, source, scene, config=None, fps=None):
        self._read(source, scene_fps(scene) if fps is None else fps, config, prefix="")
        _build_world([self], scene, [source])

    @classmethod
    def read(cls, source, fps, config=None, prefix=""):
        """A session with the armature's data read but no model yet (see build_sessions)."""
        session = cls.__new__(cls)
        session._read(source, fps, config, prefix)
        return session

    def _read(self, source, fps, config, prefix):
        bpy.context.evaluated_depsgraph_get()  # flush pending edits into matrix_world
        self.source_name = source.name
        self.config = config_from_object(source) if config is None else config
        self.fps = fps
        self.prefix = prefix
        self.bridge = ArmatureBridge(source)
        overrides = role_overrides(source)
        self.neutral = neutral_pose(source, self.bridge, overrides)
        self.bridge.body_offsets = self.neutral.offsets
        self.skeleton = self.neutral.skeleton
        self.layout = plan_bodies(self.skeleton, self.config.total_mass_kg,
                                  role_overrides=overrides)
        warning = neutral_warning(source, self.neutral)
        self.warnings = [warning] if warning else []
        # Each registered feature's plain data read from the armature (addon/feature_registry.py).
        self.specs = {feature.name: feature.read(source, self) for feature in blender_features()}
        self.last_target = None
        self.last_inputs = {}
        self._live_frames = None
        self.live_rig = None
        # Preview on Character: each pose bone's channels before the preview wrote to them.
        self.character_base = None
        self._rest_signature = rest_signature(source)
        self._neutral_signature = neutral_signature(source)
        self._animation_signature = (None if self.neutral.label == "rest"
                                     else animation_signature(source, values=False))
        self._feature_signatures = feature_signatures(source)
        # Every setting, as baked: the ragdoll's from the config (which may be given).
        self.settings = {**all_settings(source),
                         **{s.name: float(getattr(self.config, s.name)) for s in SETTINGS}}

    def character(self, colliders=()):
        """The physics.CharacterSpec of this armature, with its features (physics.features)
        in the registry's order, as the scene's ``colliders`` (ColliderSpec) ask for them
        (foot placement: where they are not all flat floors)."""
        self.features = tuple(physics_feature for feature in blender_features()
                              for physics_feature in feature.features(
                                  self.specs[feature.name], colliders))
        return CharacterSpec(self.layout, self.config, self.features, self.prefix)

    def _attach(self, ragdoll, simulation, colliders, animated_colliders):
        """Take this armature's part of a built world."""
        self.ragdoll, self.simulation = ragdoll, simulation
        self.colliders, self.animated_colliders = colliders, animated_colliders
        simulation.attach(self.features)

    def matches(self, source, fps, config):
        """Whether this session still fits ``source`` at ``fps`` with ``config``.

        Gains may differ (Simulation.apply_gains handles them); bones, rest pose, object
        scale, mass, physics rate, pinned bones, the neutral frame setting and the features'
        signatures (the load's object, the get-up actions, ...) may not, nor the animation's
        make-up (strips, curves, key counts) where the neutral pose is a frame of it. Cheap
        enough for every frame.
        """
        return (self.fps == fps
                and (config == self.config
                     or self.config.structure_key() == config.structure_key())
                and rest_signature(source).tobytes() == self._rest_signature.tobytes()
                and neutral_signature(source) == self._neutral_signature
                and feature_signatures(source) == self._feature_signatures
                and (self._animation_signature is None
                     or animation_signature(source, values=False)
                     == self._animation_signature))

    def update_features(self, source):
        """Apply the features' setting changes that need no rebuild (the load's mass, ...)."""
        for feature in blender_features():
            if feature.live_update is not None:
                feature.live_update(self, source)

    def live_frames(self):
        """The LiveFrames (one-frame conversions) of this armature and its current ragdoll."""
        frames = self._live_frames
        if frames is None or frames.ragdoll is not self.ragdoll:
            frames = self._live_frames = LiveFrames(self.bridge, self.ragdoll)
        return frames

    def read_target(self, source, depsgraph, keep=True):
        """(pose matrices (n, 4, 4), TargetPose, the features' animated inputs {name: value})
        of the source at the current frame.

        With ``keep`` False the frame is read ahead (the frame after the one just read, for a
        moving start): the features adapt it following on from that frame, and keep nothing
        of it for the next step.
        """
        evaluated = source.evaluated_get(depsgraph)
        pose = self.bridge.pose_matrices(evaluated)
        matrix = np.array(evaluated.matrix_world)
        frames = self.live_frames()
        adapters = [feature for feature in self.features if feature.adapts_targets]
        if not adapters:
            rotation, position = frames.body_frames(matrix, pose)
        else:
            world = self.bridge.world_frames(matrix, pose)
            frame = depsgraph.scene.frame_current
            continuing = self.simulation.frame == frame - 1
            for feature in adapters:
                feature.adapt_frame(self.simulation, frame, world, continuing, keep=keep)
            bodies = world[self.layout.bones]
            rotation, position = bodies[:, :3, :3], bodies[:, :3, 3]
        return pose, frames.target(rotation, position), frame_inputs(source)


def character_prefix(source):
    """Name prefix of an armature's elements in a world shared with other armatures (an
    armature alone in its world has none)."""
    return f"{source.name}/"


def build_sessions(sources, scene, configs=None, fps=None, progress=None):
    """RagdollSessions of one or more armatures that share one MuJoCo world.

    They collide with each other, the scene's colliders and each other's loads. The world
    steps at the highest physics rate and the strongest air drag any of them asks for (a
    warning says so when they differ).

    Args:
        sources: distinct armature objects.
        scene: the scene they are in (its colliders join the world).
        configs: one physics.RagdollConfig (or None: the armature's settings) per armature.
        fps: animation frame rate (default: the scene's).
        progress: optional callable(fraction 0..1, text), told how reading the scene goes
            (a big terrain takes seconds to sample).

    Raises:
        RagdollError: for an unusable armature, invalid settings, or an armature given twice.
    """
    return run_inline(build_steps(sources, scene, configs, fps, progress))


def build_steps(sources, scene, configs=None, fps=None, progress=None):
    """``build_sessions`` as a step generator (addon/bake_steps.py): each armature is read in
    a step of its own and the world compiles off the main thread; returns the sessions."""
    names = [source.name for source in sources]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise RagdollError(f"Armature {', '.join(twice)} is given more than once: name each "
                           "armature once")
    configs = [None] * len(sources) if configs is None else configs
    fps = scene_fps(scene) if fps is None else fps
    sessions = []
    for source, config in zip(sources, configs, strict=True):
        sessions.append(RagdollSession.read(source, fps, config,
                                            character_prefix(source) if len(sources) > 1
                                            else ""))
        yield PAUSE
    yield from _build_world_steps(sessions, scene, sources, progress)
    return sessions


def _build_world(sessions, scene, sources, progress=None):
    """Compile one world of ``sessions`` (read from ``sources``) and hand each its part."""
    run_inline(_build_world_steps(sessions, scene, sources, progress))


def _build_world_steps(sessions, scene, sources, progress=None):
    """``_build_world`` as a step generator: the colliders are read, then the world compiles
    off the main thread."""
    warnings = []
    colliders, animated = read_colliders(scene, sources, warnings, progress)
    drags = [session.specs["drag"]["drag_coefficient"] for session in sessions]
    yield PAUSE
    world = yield Offload(build_world, [session.character(colliders) for session in sessions],
                          sessions[0].fps, colliders)
    if len(sessions) > 1:
        rates = {session.config.physics_hz for session in sessions}
        if len(rates) > 1:
            warnings.append(f"The armatures ask for physics rates {sorted(rates)} Hz: they "
                            f"share one world, which steps at {max(rates):g} Hz")
        if len(set(drags)) > 1:
            warnings.append(f"The armatures ask for different air drag: they share one world, "
                            f"which uses the strongest, {max(drags):g}")
    simulations = simulate_world(world, [session.config for session in sessions])
    for session, ragdoll, simulation in zip(sessions, world.characters, simulations):
        session.warnings += warnings
        session._attach(ragdoll, simulation, colliders, animated)
