"""Decide which bones become rigid bodies, and give each its mass, radius and joint range."""

from dataclasses import dataclass

import numpy as np

from . import anthropometry, recognition, segments
from .config import MIN_BONE_LENGTH_M
from .errors import RagdollError
from .skeleton import Skeleton, parents_first
from .transforms import rigid_inverse

BILATERAL_ROLES = ("clavicle", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe")


@dataclass(frozen=True, eq=False)
class BodyLayout:
    """The simulated subset of a skeleton, one rigid body per simulated bone.

    Attributes:
        skeleton: the full skeleton.
        bones: (nb,) skeleton index of each body's bone, parents before children; body 0 is
            the root, which gets the free joint.
        parents: (nb,) body index of each body's parent body (the nearest simulated ancestor
            bone), -1 for the root.
        roles: (nb,) segment role of each body (``segments.ROLES`` or 'generic').
        humanoid: whether the bones were recognised as a humanoid (masses from de Leva).
        masses_kg, radii_m, cone_rad: (nb,) capsule mass, radius and ball-joint range.
        subtree_mass_kg: (nb,) mass of each body plus all bodies below it.
        control_mass_kg: (nb,) mass each joint's gains are scaled by: the subtree mass, or
            for leg joints the share of the body they carry when standing, if larger.
        strength_nm: (nb,) relative joint strength (the largest joint's is the setting
            max_torque_nm): human strength data for humanoids, subtree mass otherwise.
        sides: (nb,) 'L', 'R' or '' per body.
        bone_roles: recognition.BoneRoles of every bone of the skeleton (what the panel
            shows, including the bones without a body).
    """

    skeleton: Skeleton
    bones: np.ndarray
    parents: np.ndarray
    roles: tuple
    humanoid: bool
    masses_kg: np.ndarray
    radii_m: np.ndarray
    cone_rad: np.ndarray
    subtree_mass_kg: np.ndarray
    control_mass_kg: np.ndarray
    strength_nm: np.ndarray
    sides: tuple
    bone_roles: recognition.BoneRoles

    @property
    def names(self):
        """Bone name of each body."""
        return tuple(self.skeleton.names[b] for b in self.bones)

    @property
    def lengths_m(self):
        """(nb,) bone length of each body."""
        return self.skeleton.lengths_m[self.bones]

    def rest_local(self):
        """(nb, 4, 4) rest frame of each body relative to its parent body (root: world)."""
        rest = self.skeleton.rest_world[self.bones]
        local = rest.copy()
        child = self.parents >= 0
        local[child] = rigid_inverse(rest[self.parents[child]]) @ rest[child]
        return local


def plan_bodies(skeleton, total_mass_kg, min_bone_length_m=MIN_BONE_LENGTH_M,
                role_overrides=None):
    """Choose the simulated bones of ``skeleton`` and give them physical properties.

    Roles come from ``recognition.recognise`` (names, then topology, then the artist's
    ``role_overrides``: {bone name: role or 'none'}). A bone is simulated when its role is a
    body role or 'generic' and it is at least ``min_bone_length_m`` long; a shorter bone is
    merged into its parent body (its mass goes there), except a short pelvis or branching
    root, which is simulated as a sphere. A body's parent is its nearest simulated anatomical
    ancestor. Of several trees of simulated bones, the humanoid's (else the largest) is kept;
    the rest copy the animation.

    Raises:
        RagdollError: when no bone can be simulated.
    """
    names = skeleton.names
    bone_roles = recognition.recognise(skeleton, role_overrides)
    all_roles = list(bone_roles.roles)
    body_parents = bone_roles.body_parents
    simulable = np.array([role not in segments.UNSIMULATED_ROLES for role in all_roles])
    candidate = simulable & (skeleton.lengths_m >= min_bone_length_m)
    nearest = _nearest_ancestors(body_parents, simulable)
    branching = np.bincount(nearest[nearest >= 0], minlength=len(names)) >= 2
    forced = simulable & ~candidate & branching & (nearest < 0)
    if bone_roles.humanoid:
        forced[bone_roles.pelvis] = simulable[bone_roles.pelvis]
    candidate |= forced
    if not candidate.any():
        raise RagdollError(
            f"Armature '{skeleton.name}' has no bone of at least {min_bone_length_m * 100:g} cm "
            "that is not a finger, face, helper or control bone: nothing to simulate")

    nearest = _nearest_ancestors(body_parents, candidate)
    tree_of = np.full(len(names), -1)
    for index in parents_first(nearest, np.flatnonzero(candidate)):
        tree_of[index] = index if nearest[index] < 0 else tree_of[nearest[index]]
    if bone_roles.humanoid and candidate[bone_roles.pelvis]:
        root = tree_of[bone_roles.pelvis]
    else:
        trees, sizes = np.unique(tree_of[candidate], return_counts=True)
        root = trees[np.argmax(sizes)]
    bones = np.array(parents_first(nearest, np.flatnonzero(candidate & (tree_of == root))))
    short = simulable & (skeleton.lengths_m < min_bone_length_m)
    if len(bones) == 1 and np.count_nonzero(short) > 1:
        rest = skeleton.rest_world
        ends = np.concatenate([rest[:, :3, 3], rest[:, :3, 3] + rest[:, :3, 1]
                               * skeleton.lengths_m[:, None]])
        size_cm = float(np.ptp(ends, axis=0).max()) * 100
        raise RagdollError(
            f"Armature '{skeleton.name}' is {size_cm:.3g} cm across: {np.count_nonzero(short)} "
            f"of its bones are shorter than the {min_bone_length_m * 100:g} cm a rigid body "
            f"needs, which leaves only '{names[bones[0]]}' to simulate; build or scale it at "
            "real size (1 Blender unit = 1 m) and apply the scale")
    body_of_bone = {bone: body for body, bone in enumerate(bones)}
    parents = np.array([body_of_bone.get(nearest[bone], -1) for bone in bones])

    humanoid = bone_roles.humanoid
    roles = [all_roles[bone] if humanoid else segments.GENERIC_ROLE for bone in bones]
    lengths = skeleton.lengths_m[bones]
    sized_by = np.where(forced[bones], np.maximum(lengths, _child_reach(skeleton, bones, parents)),
                        lengths)
    radii = np.array([anthropometry.RADIUS_PER_LENGTH[role] for role in roles]) * sized_by
    host = _host_bodies(body_parents, body_of_bone, len(names))
    masses = _segment_masses(skeleton, bone_roles, humanoid, host, bones, radii, total_mass_kg)
    generic_cone = anthropometry.JOINT_CONE_DEG["generic"]
    cones = np.deg2rad([anthropometry.JOINT_CONE_DEG.get(role, generic_cone) for role in roles])
    rig_limits = skeleton.rotation_limit_rad[bones]
    cones = np.where(np.isfinite(rig_limits), rig_limits, cones)

    subtree = masses.copy()
    for body in range(len(bones) - 1, 0, -1):
        subtree[parents[body]] += subtree[body]
    support = np.array([anthropometry.SUPPORT_SHARE.get(role, 0.0) for role in roles])
    control_mass = np.maximum(subtree, support * total_mass_kg)
    strength = subtree.copy()
    if humanoid:
        strength = np.array([anthropometry.JOINT_STRENGTH_NM.get(role, 0.0) for role in roles])
        unknown = strength == 0.0
        strength[unknown] = subtree[unknown] / subtree[1:].max() * max(
            anthropometry.JOINT_STRENGTH_NM.values()) if len(bones) > 1 else 0.0
    return BodyLayout(skeleton, bones, parents, tuple(roles), humanoid, masses, radii, cones,
                      subtree, control_mass, strength,
                      tuple(bone_roles.sides[bone] for bone in bones), bone_roles)


def _nearest_ancestors(body_parents, keep):
    """(n,) nearest ancestor of each bone (through ``body_parents``) with ``keep``, or -1."""
    nearest = np.full(len(body_parents), -1)
    for index, parent in enumerate(body_parents):
        while parent >= 0 and not keep[parent]:
            parent = body_parents[parent]
        nearest[index] = parent
    return nearest


def _child_reach(skeleton, bones, parents):
    """(nb,) largest distance from each body's head to its child bodies' heads, metres.

    Sizes the sphere of a short pelvis (a BVH ``Hips`` whose tail is the middle of its
    children) by the hip joints and spine around it.
    """
    heads = skeleton.rest_world[bones, :3, 3]
    reach = np.zeros(len(bones))
    for body in range(1, len(bones)):
        parent = parents[body]
        reach[parent] = max(reach[parent], np.linalg.norm(heads[body] - heads[parent]))
    return reach


def _host_bodies(body_parents, body_of_bone, count):
    """(n,) body that carries each bone's mass: its own, else its nearest simulated ancestor's."""
    host = np.full(count, -1)
    for index in range(count):
        bone = index
        while bone >= 0 and bone not in body_of_bone:
            bone = body_parents[bone]
        host[index] = body_of_bone.get(bone, -1)
    return host


def _capsule_volume(lengths, radii):
    return np.pi * radii**2 * lengths + 4.0 / 3.0 * np.pi * radii**3


# Roles whose bones carry no mass of their own (a hand's de Leva share includes its fingers).
_MASSLESS_ROLES = ("finger", "face", "end", "control", "root", "none")


def _segment_masses(skeleton, bone_roles, humanoid, host, bones, radii, total_mass_kg):
    """Masses (nb,) in kg, summing to ``total_mass_kg``.

    Humanoid: each (role, side) gets its de Leva share (``anthropometry.MASS_PERCENT``, per
    side for limbs), split over that role's bones by length; a missing role's share follows
    ``MASS_FALLBACK``; a bone without a body of its own (too short) gives its share to the
    body it is merged into. Generic bones (and every bone of a non-humanoid) weigh their
    capsule volume at ``GENERIC_DENSITY_KG_M3``, short ones again on their host body.
    """
    lengths = skeleton.lengths_m
    masses = np.zeros(len(bones))
    radius_of = np.zeros(len(lengths))
    radius_of[bones] = radii
    weighed = [i for i in range(len(lengths)) if host[i] >= 0
               and bone_roles.roles[i] not in _MASSLESS_ROLES]
    by_volume = [i for i in weighed if not humanoid or bone_roles.roles[i] not in
                 anthropometry.MASS_PERCENT and bone_roles.roles[i] != "helper"]
    for index in by_volume:
        radius = radius_of[index] or anthropometry.RADIUS_PER_LENGTH["generic"] * lengths[index]
        masses[host[index]] += (_capsule_volume(lengths[index], radius)
                                * anthropometry.GENERIC_DENSITY_KG_M3)
    if humanoid:
        groups = {}
        for index in weighed:
            role = bone_roles.roles[index]
            if role in anthropometry.MASS_PERCENT:
                side = bone_roles.sides[index] if role in BILATERAL_ROLES else ""
                groups.setdefault((role, side), []).append(index)
        shares = {}
        for role, percent in anthropometry.MASS_PERCENT.items():
            for side in ("L", "R") if role in BILATERAL_ROLES else ("",):
                key = _present_key(role, side, groups)
                if key is not None:
                    shares[key] = shares.get(key, 0.0) + percent
        for key, percent in shares.items():
            group = groups[key]
            weights = np.maximum(lengths[group], 1e-9)
            for index, weight in zip(group, weights / weights.sum()):
                masses[host[index]] += percent / 100.0 * total_mass_kg * weight
    return masses * (total_mass_kg / masses.sum())


def _present_key(role, side, groups):
    """The (role, side) group that takes ``role``'s share, following MASS_FALLBACK."""
    visited = set()
    while role not in visited:
        visited.add(role)
        for key in ((role, side), (role, "")) if side else ((role, ""),):
            if key in groups:
                return key
        if role not in anthropometry.MASS_FALLBACK:
            return None
        role = anthropometry.MASS_FALLBACK[role]
        side = side if role in BILATERAL_ROLES else ""
    return None
