"""Blender's side of a bake's run: the frame source that evaluates the armatures."""

import numpy as np

from ..physics import RagdollError, TargetPose, target_from_world
from ..physics.bake_run import CharacterFrames
from .armature_io import orthonormal_frames
from .feature_registry import frame_inputs
from .source_checks import evaluated_depsgraph, require_finite, require_uniform_scale


class FrameReader:
    """The frame source of a bake (physics.bake_run): every armature, frame by frame.

    One ``frame_set`` per frame serves every armature and the animated colliders, evaluated
    into arrays for the whole range. The bone world frames and targets worked out for a part
    of the range are kept, so they are never worked out twice. Sampled transforms that are not
    finite, or an object scale that is not uniform, are refused (source_checks) before they
    reach the physics. Bones hidden by a scale of 0 are read with a stand-in pose
    (ArmatureBridge.pose_matrices); ``hidden_scales`` keeps their own scale.

    Args:
        sessions: the armatures' addon.session.RagdollSession, in world order.
        sources: the armature objects, in the same order.
        scene: the scene whose frames are set.
        frames: (F,) frame numbers.
    """

    def __init__(self, sessions, sources, scene, frames):
        count = len(frames)
        self.sessions, self.sources, self.scene, self.frames = sessions, sources, scene, frames
        self.poses = [np.empty((count, len(session.bridge.names), 4, 4)) for session in sessions]
        self.object_matrices = np.empty((len(sessions), count, 4, 4))
        # Per armature: {name: (F,) values} of the features' animated inputs (a load's grab).
        self.inputs = [{} for _ in sessions]
        self._animated = sessions[0].animated_colliders
        self._collider_matrices = {obj.name: np.empty((count, 4, 4)) for obj in self._animated}
        self._depsgraph = evaluated_depsgraph(scene)
        self._world = [np.empty_like(poses) for poses in self.poses]
        self._targets = []
        for session in sessions:
            bodies = len(session.layout.bones)
            self._targets.append(TargetPose(np.empty((count, bodies - 1, 4)),
                                            np.empty((count, 3)), np.empty((count, 4)),
                                            np.empty((count, bodies, 3))))
        self._done = np.zeros((len(sessions), count), dtype=bool)
        # Per armature: None while no bone is hidden by a scale of 0, else (F, n, 3) every
        # bone's own scale (1 but for the hidden bones) and (F, n) which are hidden.
        self.hidden_scales = [None] * len(sessions)
        self.hidden = [None] * len(sessions)

    def read(self, start, stop):
        """Evaluate the frames of indices ``start`` to ``stop`` (exclusive)."""
        for index in range(start, stop):
            self.scene.frame_set(int(self.frames[index]))
            for character, (session, source) in enumerate(zip(self.sessions, self.sources)):
                evaluated = source.evaluated_get(self._depsgraph)
                try:
                    self.poses[character][index] = session.bridge.pose_matrices(evaluated)
                except RagdollError as error:
                    raise RagdollError(f"At frame {int(self.frames[index])}: {error}") from None
                if session.bridge.hidden is not None:
                    self._keep_hidden(character, index, *session.bridge.hidden)
                self.object_matrices[character, index] = evaluated.matrix_world
                for name, value in frame_inputs(source).items():
                    values = self.inputs[character].get(name)
                    if values is None:
                        values = self.inputs[character][name] = np.zeros(
                            len(self.frames), dtype=type(value))
                    values[index] = value
            for obj in self._animated:
                self._collider_matrices[obj.name][index] = np.array(obj.matrix_world)

    def _keep_hidden(self, character, index, bones, scale):
        if self.hidden[character] is None:
            count, bone_count = len(self.frames), len(self.sessions[character].bridge.names)
            self.hidden_scales[character] = np.ones((count, bone_count, 3))
            self.hidden[character] = np.zeros((count, bone_count), dtype=bool)
        self.hidden_scales[character][index] = scale
        self.hidden[character][index] = bones

    def targets(self, character, start, stop):
        """Many-frame TargetPose of one armature, frame indices ``start`` to ``stop`` - 1 (read)."""
        session = self.sessions[character]
        world = session.bridge.world_frames(self.object_matrices[character, start:stop, None],
                                            self.poses[character][start:stop])
        require_finite(session.source_name, session.bridge.names, self.frames[start:stop],
                       world)
        require_uniform_scale(session.source_name, self.frames[start:stop],
                              self.object_matrices[character, start:stop])
        target = target_from_world(session.ragdoll, world)
        self._world[character][start:stop] = world
        kept = self._targets[character]
        for name in ("joint_quat", "root_pos", "root_quat", "com_pos"):
            getattr(kept, name)[start:stop] = getattr(target, name)
        self._done[character, start:stop] = True
        return target

    def characters(self):
        """One CharacterFrames per session (all frames read)."""
        result = []
        for character in range(len(self.sessions)):
            if not self._done[character].all():
                self.targets(character, 0, len(self.frames))
            result.append(CharacterFrames(self.poses[character], self._targets[character],
                                          self._world[character], self.inputs[character]))
        return result

    def collider_poses(self):
        """{animated collider name: (F, 4, 4) rigid world poses} (all frames read)."""
        return {name: orthonormal_frames(m) for name, m in self._collider_matrices.items()}
