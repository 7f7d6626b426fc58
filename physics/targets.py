"""Target poses: where the animation (or a get-up) wants a ragdoll, frame by frame."""

from dataclasses import dataclass

import numpy as np

from .transforms import matrix_from_quat, quat_from_matrix, rigid, rigid_inverse


@dataclass(frozen=True, eq=False)
class TargetPose:
    """Where the animation wants the ragdoll, at one frame or (with a leading axis) many.

    Attributes:
        joint_quat: (..., nb-1, 4) rotation of each non-root body relative to its parent,
            relative to the rest pose (the ball joint's qpos).
        root_pos: (..., 3) world position of the root body's origin (root bone's head), m.
        root_quat: (..., 4) world orientation of the root body.
        com_pos: (..., nb, 3) world position of each body's centre of mass, m.
    """

    joint_quat: np.ndarray
    root_pos: np.ndarray
    root_quat: np.ndarray
    com_pos: np.ndarray

    def __getitem__(self, index):
        """The target of one frame (or a slice of frames) of a many-frame TargetPose."""
        return TargetPose(self.joint_quat[index], self.root_pos[index], self.root_quat[index],
                          self.com_pos[index])

    def __len__(self):
        return len(self.root_pos) if self.root_pos.ndim > 1 else 1

    @staticmethod
    def stack(targets):
        """One many-frame TargetPose from a sequence of one-frame ones."""
        return TargetPose(*(np.stack([getattr(t, name) for t in targets])
                            for name in ("joint_quat", "root_pos", "root_quat", "com_pos")))


def target_from_world(ragdoll, bone_world):
    """TargetPose from the animated bones' world transforms.

    Args:
        ragdoll: physics.model_builder.RagdollModel.
        bone_world: (..., n_bones, 4, 4) rigid world transform of every skeleton bone (not
            only the simulated ones), metres; a leading frame axis gives a many-frame target.
    """
    return target_from_bodies(ragdoll, bone_world[..., ragdoll.layout.bones, :, :])


def target_from_bodies(ragdoll, world):
    """TargetPose from the world frames (..., nb, 4, 4) of the ragdoll's bodies (bone rest
    frames, metres), as Simulation.body_world gives them."""
    layout = ragdoll.layout
    child = np.arange(1, len(layout.bones))
    relative = rigid_inverse(world[..., layout.parents[child], :, :]) @ world[..., child, :, :]
    rest_rot_t = np.swapaxes(layout.rest_local()[child, :3, :3], -1, -2)
    joint_rot = rest_rot_t @ relative[..., :3, :3]
    com = np.einsum("...bij,bj->...bi", world[..., :3, :3], ragdoll.com_local) + world[..., :3, 3]
    return TargetPose(quat_from_matrix(joint_rot), world[..., 0, :3, 3].copy(),
                      quat_from_matrix(world[..., 0, :3, :3]), com)


def body_frames(layout, rest_local, target):
    """(nb, 4, 4) world frames of the bodies of a one-frame TargetPose (forward kinematics:
    each body is its parent's frame times its rest frame relative to it times its joint
    rotation); ``rest_local`` is layout.rest_local()."""
    world = np.empty((len(layout.parents), 4, 4))
    world[0] = rigid(matrix_from_quat(target.root_quat), target.root_pos)
    turns = rigid(matrix_from_quat(target.joint_quat), np.zeros((len(target.joint_quat), 3)))
    for body in range(1, len(world)):
        world[body] = world[layout.parents[body]] @ rest_local[body] @ turns[body - 1]
    return world
