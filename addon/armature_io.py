"""Read armatures into plain arrays and write poses back: the Blender <-> physics bridge.

Everything that crosses between Blender and ``physics/`` goes through here, as whole numpy
arrays: rest frames once per build, evaluated pose matrices once per frame, and bone
location/rotation/scale channels once per frame (live) or once per bake.

Conventions: armature space is the armature object's local space (Blender units); world space
is Blender's world, taken as metres. Pose matrices are ``pose_bone.matrix`` (armature space);
``R_i`` is ``bone.matrix_local`` (rest, armature space); ``B_i`` is ``matrix_basis``:
``P_i = P_p * (R_p^-1 * R_i) * B_i`` and, for a root, ``P_i = R_i * B_i``.
"""

import numpy as np

from ..physics import RagdollError, Skeleton, TargetPose
from ..physics.transforms import cross, make_sign_continuous, quat_from_matrix

SCALE_TOLERANCE = 1e-4
# A bone whose pose has an axis shorter than this (Blender units) is hidden by a scale of 0.
HIDDEN_SCALE = 1e-6


def require_armature(obj, what="Object"):
    """Raise RagdollError unless ``obj`` is an armature object with bones."""
    if obj is None:
        raise RagdollError(f"{what}: no armature given; select an armature or name one")
    if obj.type != "ARMATURE":
        raise RagdollError(f"{what} '{obj.name}' is a {obj.type.lower()}, not an armature")
    if len(obj.data.bones) == 0:
        raise RagdollError(f"Armature '{obj.name}' has no bones: add bones to ragdoll it")


def uniform_scale(obj):
    """The armature object's uniform world scale; RagdollError if it is not uniform."""
    matrix = np.array(obj.matrix_world)
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    mirrored = np.linalg.det(matrix[:3, :3]) <= 0
    if np.ptp(scale) > SCALE_TOLERANCE * scale.max() or mirrored:
        shown = scale_text(obj.scale if mirrored else scale)
        world = (f", {scale_text(scale)} in the world through its parent"
                 if obj.parent is not None and not np.allclose(np.abs(obj.scale), scale)
                 else "")
        raise RagdollError(
            f"Armature '{obj.name}' has a {'mirrored (negative)' if mirrored else 'non-uniform'} "
            f"scale {shown}{world}: the ragdoll needs the same positive scale on all axes; "
            "apply its scale (Object > Apply > Scale) or give it the same scale on all axes")
    return float(scale.mean())


def scale_text(scale):
    """'(-1, 1, 1)' for a scale of three values."""
    return f"({', '.join(f'{value:.3g}' for value in scale)})"


def bone_order(armature_data):
    """Indices into ``armature_data.bones`` that put every parent before its children."""
    bones = list(armature_data.bones)
    index = {bone.name: i for i, bone in enumerate(bones)}
    depth = [len(bone.parent_recursive) for bone in bones]
    order = sorted(range(len(bones)), key=lambda i: (depth[i], i))
    position = {original: new for new, original in enumerate(order)}
    parents = [position[index[bones[i].parent.name]] if bones[i].parent else -1 for i in order]
    return np.array(order), parents


def _limit_rotation_rad(pose_bone):
    """Largest angle a bone's enabled Limit Rotation constraints allow, NaN if none."""
    limits = []
    for constraint in pose_bone.constraints:
        if constraint.type != "LIMIT_ROTATION" or constraint.mute or constraint.influence <= 0:
            continue
        for axis in "xyz":
            if getattr(constraint, f"use_limit_{axis}"):
                limits += [abs(getattr(constraint, f"min_{axis}")),
                           abs(getattr(constraint, f"max_{axis}"))]
    return max(limits) if limits else float("nan")


def orthonormal_frames(matrices):
    """Rigid transforms (..., 4, 4) from matrices with scale: +Y kept, X and Z re-orthogonalised."""
    out = np.array(matrices, dtype=float)
    y = out[..., :3, 1] / np.linalg.norm(out[..., :3, 1], axis=-1, keepdims=True)
    x = out[..., :3, 0] - np.sum(out[..., :3, 0] * y, axis=-1, keepdims=True) * y
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    out[..., :3, 0] = x
    out[..., :3, 1] = y
    out[..., :3, 2] = np.cross(x, y)
    return out


class ArmatureBridge:
    """Array access to one armature's bones, in parent-first order.

    Args:
        obj: the armature object (the animated source).
    """

    def __init__(self, obj):
        require_armature(obj)
        self.name = obj.name
        self.order, parents = bone_order(obj.data)
        bones = obj.data.bones
        self.names = tuple(bones[int(i)].name for i in self.order)
        self.parents = np.array(parents, dtype=int)
        count = len(self.names)
        rest = np.empty(count * 16)
        bones.foreach_get("matrix_local", rest)
        self.rest_armature = rest.reshape(-1, 4, 4).transpose(0, 2, 1)[self.order]
        lengths = np.empty(count)
        bones.foreach_get("length", lengths)
        self.lengths = lengths[self.order]
        # Rest frame of each bone relative to its parent's rest frame: R_p^-1 * R_i.
        self.rest_relative = self.rest_armature.copy()
        child = self.parents >= 0
        self.rest_relative[child] = (np.linalg.inv(self.rest_armature[self.parents[child]])
                                     @ self.rest_armature[child])
        self.rest_relative_inv = np.linalg.inv(self.rest_relative)
        # Position in bone order of each bone in Blender's order (undoes ``order``).
        self.blender_order = np.argsort(self.order)
        # (n, 3, 3) rotation of each bone's body frame in its bone frame
        # (physics.neutral_pose.chain_frames), None while every body keeps its bone's frame.
        self.body_offsets = None
        self._levels = {}
        # foreach_get copies straight into a buffer of Blender's own float32 (any other type
        # goes through Python floats, several times slower).
        self._pose_buffer = np.empty(count * 16, dtype=np.float32)
        # What the last pose_matrices found hidden by a scale of 0: (bones (n,) bool that
        # are hidden by their own scale, their own scale (n, 3), 1 elsewhere), or None.
        self.hidden = None
        # The armature's uniform world scale the last skeleton was built at.
        self.built_scale = None

    def skeleton(self, obj):
        """physics.Skeleton of the armature in its rest pose, world space, metres."""
        scale = self.built_scale = uniform_scale(obj)
        world = np.array(obj.matrix_world) @ self.rest_armature
        limits = np.array([_limit_rotation_rad(obj.pose.bones[name]) for name in self.names])
        return Skeleton(self.name, self.names, self.parents, orthonormal_frames(world),
                        self.lengths * scale, limits)

    def pose_matrices(self, evaluated_obj):
        """(n, 4, 4) evaluated pose matrices ``P`` (armature space) in bone order.

        A bone scaled to 0 on some axis (a common way to hide it) has no orientation to
        simulate: it gets a stand-in pose (see stand_in_hidden) and ``hidden`` says which.
        """
        evaluated_obj.pose.bones.foreach_get("matrix", self._pose_buffer)
        pose = self._pose_buffer.reshape(-1, 4, 4).transpose(0, 2, 1)[self.order].astype(float)
        self.hidden = None
        if np.abs(pose[:, :3, :3]).max(axis=1).min() < HIDDEN_SCALE:
            pose, self.hidden = self.stand_in_hidden(pose)
        return pose

    def stand_in_hidden(self, pose):
        """Pose matrices (n, 4, 4) with every bone hidden by a scale of 0 posed as at rest
        relative to its parent (its head stays where it is when its own scale hides it),
        and (bones hidden by their own scale (n,) bool, their own scale (n, 3), 1 elsewhere).

        Raises:
            RagdollError: when a root bone is hidden (the ragdoll has nothing to follow).
        """
        lengths = np.linalg.norm(pose[:, :3, :3], axis=1)
        hidden = lengths.min(axis=1) < HIDDEN_SCALE
        own_hidden = np.zeros(len(self.names), dtype=bool)
        own_scale = np.ones((len(self.names), 3))
        pose = pose.copy()
        for bone in np.flatnonzero(hidden):
            parent = self.parents[bone]
            if parent < 0:
                raise RagdollError(
                    f"Root bone '{self.names[bone]}' of armature '{self.name}' is scaled to "
                    f"{scale_text(lengths[bone])}: the ragdoll has no pose to follow; give it a "
                    "scale above 0 (hide the mesh another way)")
            head = pose[bone, :3, 3].copy()
            pose[bone] = pose[parent] @ self.rest_relative[bone]
            if not hidden[parent]:
                own_hidden[bone] = True
                own_scale[bone] = lengths[bone] / np.linalg.norm(pose[bone, :3, :3], axis=0)
                pose[bone, :3, 3] = head
        return pose, (own_hidden, own_scale)

    def world_frames(self, object_matrix, pose_matrices):
        """(..., n, 4, 4) rigid world frames of the bones' bodies from pose matrices and the
        object matrix: the bones' frames, turned by ``body_offsets``."""
        frames = orthonormal_frames(np.asarray(object_matrix) @ pose_matrices)
        if self.body_offsets is not None:
            frames[..., :3, :3] = frames[..., :3, :3] @ self.body_offsets
        return frames

    def compose_basis(self, target_pose, body_bones, body_world, rig_matrix):
        """matrix_basis of every bone of the physics rig, from simulated bodies and the target.

        Simulated bones take their body's world transform (turned back from the body's frame
        to the bone's, see ``body_offsets``); every other bone keeps its pose relative to its
        parent from the animated target.

        Args:
            target_pose: (F, n, 4, 4) target pose matrices (armature space).
            body_bones: (nb,) bone index of each simulated body.
            body_world: (F, nb, 4, 4) rigid world transforms of the bodies.
            rig_matrix: (4, 4) world matrix of the physics rig (uniform scale).

        Returns:
            (F, n, 4, 4) matrix_basis of each bone.
        """
        rig_matrix = np.asarray(rig_matrix, dtype=float)
        scale = np.linalg.norm(rig_matrix[:3, 0])
        pose = np.array(target_pose, dtype=float)
        if self.body_offsets is not None:
            body_world = np.array(body_world, dtype=float)
            body_world[..., :3, :3] = (body_world[..., :3, :3]
                                       @ np.swapaxes(self.body_offsets[body_bones], -1, -2))
        simulated = np.linalg.inv(rig_matrix) @ body_world
        simulated[..., :3, :3] *= scale
        pose[:, body_bones] = simulated
        for bones, parents in self.copying_levels(body_bones):
            relative = np.linalg.solve(target_pose[:, parents], target_pose[:, bones])
            pose[:, bones] = pose[:, parents] @ relative
        return self.basis_from_pose(pose)

    def basis_from_pose(self, pose):
        """(F, n, 4, 4) matrix_basis of every bone from its armature-space pose (F, n, 4, 4)."""
        basis = np.empty_like(pose)
        roots = self.parents < 0
        basis[:, roots] = self.rest_relative_inv[roots] @ pose[:, roots]
        child = ~roots
        basis[:, child] = (self.rest_relative_inv[child]
                           @ np.linalg.solve(pose[:, self.parents[child]], pose[:, child]))
        return basis

    def pose_from_basis(self, basis):
        """(F, n, 4, 4) armature-space pose of every bone from its matrix_basis (F, n, 4, 4)
        (bones are in parents-first order)."""
        pose = np.empty_like(basis)
        for bone, parent in enumerate(self.parents):
            local = self.rest_relative[bone] @ basis[:, bone]
            pose[:, bone] = local if parent < 0 else pose[:, parent] @ local
        return pose

    def copying_levels(self, body_bones):
        """The bones that copy the target's pose relative to their parent (not simulated, not
        roots) as [(bones (k,), their parents (k,))], groups to compose in turn: a group's
        parents are simulated, roots or in an earlier group. Cached per ``body_bones``."""
        key = np.asarray(body_bones).tobytes()
        if key not in self._levels:
            depth = np.full(len(self.names), -1)
            simulated = np.zeros(len(self.names), dtype=bool)
            simulated[body_bones] = True
            for bone, parent in enumerate(self.parents):
                if parent >= 0 and not simulated[bone]:
                    depth[bone] = depth[parent] + 1
            self._levels[key] = [(np.flatnonzero(depth == level), self.parents[depth == level])
                                 for level in range(depth.max() + 1)]
        return self._levels[key]


class LiveFrames:
    """The live preview's per-frame conversions between an armature and its ragdoll.

    For a single frame they give what ArmatureBridge.world_frames with
    physics.target_from_world (reading the target) and ArmatureBridge.compose_basis with
    basis_channels (writing the physics rig) give, with everything that does not change
    between frames worked out once: a frame's arrays are tiny, so the number of numpy calls
    is what costs.

    Args:
        bridge: the armature's ArmatureBridge.
        ragdoll: its physics.model_builder.RagdollModel.
    """

    def __init__(self, bridge, ragdoll):
        layout = ragdoll.layout
        count = len(bridge.names)
        bones = np.asarray(layout.bones)
        self.ragdoll = ragdoll
        # The simulated bones (bone order) as an index: a slice when every bone is simulated.
        self._simulated = slice(0, count) if np.array_equal(bones, np.arange(count)) else bones
        self._joint_parents = np.asarray(layout.parents[1:])
        self._rest_rotation_t = np.swapaxes(layout.rest_local()[1:, :3, :3], -1, -2)
        self._com_local = np.asarray(ragdoll.com_local, dtype=float)[:, :, None]
        self._levels = bridge.copying_levels(bones)
        offsets = bridge.body_offsets
        self._offsets = None if offsets is None else offsets[bones]
        # The composed pose (bone order) has one more entry, the identity, as every root's
        # parent. Per bone in Blender's order: its index and its parent's into the composed
        # pose, and its rest frame relative to its parent's, inverted.
        self._own = bridge.blender_order
        parents = bridge.parents[self._own]
        self._parents = np.where(parents < 0, count, parents)
        rest_inv = bridge.rest_relative_inv[self._own]
        self._rest_linear, self._rest_offset = rest_inv[:, :3, :3], rest_inv[:, :3, 3]
        # Inverse linear parts of the composed pose: a simulated bone's comes from its body,
        # the identity's is the identity; the unsimulated parents' need an inverse.
        known = np.zeros(count + 1, dtype=bool)
        known[bones] = known[count] = True
        self._general = np.unique(self._parents[~known[self._parents]])
        self._pose = np.tile(np.eye(4), (count + 1, 1, 1))
        self._inverse = np.tile(np.eye(3), (count + 1, 1, 1))
        self._rig_key = None
        self._rig = None

    def body_frames(self, object_matrix, pose):
        """Rigid world frames of the simulated bones: rotations (nb, 3, 3), positions (nb, 3).

        The frames of orthonormal_frames (+Y kept, X and Z re-orthogonalised), turned by the
        bridge's ``body_offsets``.

        Args:
            object_matrix: (4, 4) world matrix of the armature object.
            pose: (n, 4, 4) pose matrices (armature space) in bone order.
        """
        world = np.asarray(object_matrix, dtype=float) @ pose[self._simulated]
        y = world[:, :3, 1]
        y = y / np.sqrt((y * y).sum(axis=-1, keepdims=True))
        x = world[:, :3, 0]
        x = x - (x * y).sum(axis=-1, keepdims=True) * y
        x = x / np.sqrt((x * x).sum(axis=-1, keepdims=True))
        axes = np.concatenate([x, y, cross(x, y)], axis=-1).reshape(-1, 3, 3).swapaxes(-1, -2)
        if self._offsets is not None:
            axes = axes @ self._offsets
        return axes, world[:, :3, 3]

    def target(self, rotation, position):
        """physics.TargetPose of one frame from the simulated bones' rigid world frames
        (rotations (nb, 3, 3), positions (nb, 3), metres)."""
        relative = rotation[self._joint_parents].swapaxes(-1, -2) @ rotation[1:]
        com = (rotation @ self._com_local)[..., 0] + position
        quaternion = quat_from_matrix(
            np.concatenate([self._rest_rotation_t @ relative, rotation[:1]]))
        return TargetPose(quaternion[:-1], position[0].copy(), quaternion[-1], com)

    def channels(self, pose, body_rotation, body_position, rig_matrix):
        """location (n, 3), quaternion (n, 4), scale (n, 3) of the physics rig's bones in
        Blender's bone order (``pose.bones``): simulated bones take their body's transform,
        the others keep their target pose relative to their parent (see compose_basis).

        Args:
            pose: (n, 4, 4) target pose matrices (armature space) in bone order.
            body_rotation, body_position: (nb, 3, 3), (nb, 3) rigid world frames of the bodies.
            rig_matrix: (4, 4) world matrix of the physics rig (uniform scale).
        """
        to_rig, from_rig, linear, offset = self._rig_inverse(rig_matrix)
        if self._offsets is not None:
            body_rotation = body_rotation @ self._offsets.swapaxes(-1, -2)
        full, inverse = self._pose, self._inverse
        full[:-1] = pose
        full[self._simulated, :3, :3] = to_rig @ body_rotation
        full[self._simulated, :3, 3] = body_position @ linear.T + offset
        inverse[self._simulated] = body_rotation.swapaxes(-1, -2) @ from_rig
        for bones, parents in self._levels:
            full[bones] = full[parents] @ np.linalg.solve(pose[parents], pose[bones])
        if len(self._general):
            inverse[self._general] = np.linalg.inv(full[self._general, :3, :3])
        # matrix_basis = rest_relative^-1 @ parent^-1 @ own, without its last row.
        parent, own = full[self._parents, :3], full[self._own, :3]
        own[:, :, 3] -= parent[:, :, 3]
        basis = (self._rest_linear @ inverse[self._parents]) @ own
        rotation = basis[:, :, :3]
        scale = np.sqrt((rotation * rotation).sum(axis=-2))
        return (basis[:, :, 3] + self._rest_offset,
                quat_from_matrix(rotation / scale[:, None, :]), scale)

    def _rig_inverse(self, rig_matrix):
        """The rig matrix's inverse as compose_basis applies it to a body: its linear part
        times the rig's scale (3, 3), which turns a body's rotation into its bone's, and that
        one's inverse; its linear part (3, 3) and offset (3,), which place the body's origin.
        Worked out again only when the rig moves."""
        rig_matrix = np.asarray(rig_matrix, dtype=float)
        key = rig_matrix.tobytes()
        if key != self._rig_key:
            inverse = np.linalg.inv(rig_matrix)
            scale = np.linalg.norm(rig_matrix[:3, 0])
            self._rig_key = key
            self._rig = (inverse[:3, :3] * scale, rig_matrix[:3, :3] / scale,
                         inverse[:3, :3].copy(), inverse[:3, 3].copy())
        return self._rig


def basis_channels(basis):
    """Split matrix_basis (F, n, 4, 4) into location (F, n, 3), quaternion (F, n, 4), scale (F, n, 3).

    Quaternions are made sign-continuous over frames so keys interpolate the short way.
    """
    location = basis[..., :3, 3]
    scale = np.linalg.norm(basis[..., :3, :3], axis=-2)
    rotation = basis[..., :3, :3] / scale[..., None, :]
    quaternion = make_sign_continuous(quat_from_matrix(rotation), axis=0)
    return location, quaternion, scale
