"""Plain-data description of an armature, filled in by the Blender side."""

from dataclasses import dataclass

import numpy as np

from .errors import RagdollError


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Bones of one armature in their rest pose, in world space and metres.

    Attributes:
        name: the armature's name (for messages).
        names: bone names, parents before children.
        parents: (n,) int, index of each bone's parent in ``names``, -1 for a root.
        rest_world: (n, 4, 4) rigid rest frame of each bone in world space: origin at the
            bone's head, +Y along the bone toward its tail (Blender's bone convention).
        lengths_m: (n,) head-to-tail length of each bone in metres.
        rotation_limit_rad: (n,) largest rotation the rig's own "Limit Rotation" constraint
            allows the bone, NaN where it has none.
    """

    name: str
    names: tuple
    parents: np.ndarray
    rest_world: np.ndarray
    lengths_m: np.ndarray
    rotation_limit_rad: np.ndarray

    def __post_init__(self):
        count = len(self.names)
        if count == 0:
            raise RagdollError(f"Armature '{self.name}' has no bones: add bones to ragdoll it")
        shapes = {"parents": (count,), "rest_world": (count, 4, 4), "lengths_m": (count,),
                  "rotation_limit_rad": (count,)}
        for attribute, shape in shapes.items():
            if np.shape(getattr(self, attribute)) != shape:
                raise ValueError(f"Skeleton.{attribute} must have shape {shape}")
        if any(parent >= index for index, parent in enumerate(self.parents)):
            raise ValueError("Skeleton bones must be ordered parents before children")
        if not (np.isfinite(self.rest_world).all() and np.isfinite(self.lengths_m).all()):
            raise RagdollError(f"Armature '{self.name}' has a bone with a non-finite rest pose")

    def __len__(self):
        return len(self.names)

    def index(self, bone_name):
        """Index of a bone by name; RagdollError if there is none."""
        try:
            return self.names.index(bone_name)
        except ValueError:
            raise RagdollError(f"Armature '{self.name}' has no bone '{bone_name}'") from None


def parents_first(parents, bones):
    """``bones`` (indices into ``parents``, -1 for a root) in skeleton order if that puts
    parents first, else sorted by depth."""
    bones = [int(b) for b in bones]
    if all(parents[b] < b for b in bones):
        return sorted(bones)

    def depth(bone):
        steps = 0
        while parents[bone] >= 0:
            bone, steps = parents[bone], steps + 1
        return steps

    return sorted(bones, key=lambda b: (depth(b), b))
