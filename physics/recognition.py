"""Recognise the humanoid role of every bone from its name and the shape of the skeleton.

Names come first (``segments.bone_role``), the topology confirms and completes them: the
pelvis is the bone where two similar chains go one way (the legs) and a third goes the other
(the spine); the chest is the first bone up the spine where two chains leave sideways (the
arms); the chain above it ends in the head. Inside each limb, names that fit the limb are
kept and the rest is filled in from the geometry (knee half-way between hip and ankle, foot
below 15 % of the leg, clavicle starting at the midline, elbow half-way along the arm). So
the trunk of a Rigify metarig (``spine.001``...) and limbs named in any language are found.

Rigify-generated rigs simulate their ``DEF-`` bones only; a ``DEF-`` bone hangs from an
``ORG-``/``MCH-`` bone in Blender, so its body parent is the ``DEF-`` bone of that name.
"""

from dataclasses import dataclass

import numpy as np

from . import segments
from .feature_registry import feature_kinds

ARM_ROLES = ("clavicle", "upper_arm", "forearm", "hand")
LEG_ROLES = ("thigh", "shin", "foot", "toe")
OVERRIDE_ROLES = segments.ROLES + (segments.GENERIC_ROLE, "none")
RIGIFY_DEFORM_PREFIX = "DEF-"
_RIGIFY_PREFIXES = ("DEF-", "ORG-", "MCH-")

# Geometry thresholds of the topology pass (fractions, dimensionless).
LEG_PAIR_MIN_COS = 0.5          # both legs leave the pelvis the same way
SPINE_MAX_COS = -0.5            # the spine leaves opposite to the legs
PAIR_LENGTH_RATIO = 0.75        # left and right chain lengths agree this well
ARM_MIN_LEG_FRACTION = 0.3      # an arm chain is at least this fraction of a leg chain
FOOT_HEIGHT_FRACTION = 0.15     # the foot starts below this fraction of the leg's height
MIDLINE_FRACTION = 0.5          # a clavicle/hip bone starts this close to the body's axis



@dataclass(frozen=True, eq=False)
class BoneRoles:
    """Role and side of every bone of a skeleton, and how each was decided.

    Attributes:
        roles: (n,) role per bone: ``segments.ROLES``, ``segments.UNSIMULATED_ROLES`` or
            'generic'.
        sides: (n,) 'L', 'R' or ''.
        sources: (n,) 'name', 'topology', 'rig' (Rigify non-deform bone) or 'override'.
        body_parents: (n,) anatomical parent of each bone (-1 for none): the Blender parent,
            or for a Rigify ``DEF-`` bone the ``DEF-`` bone it belongs under. Not necessarily
            parents-first.
        humanoid: whether the topology found a pelvis with two legs and a spine (or the
            artist's overrides name one).
        pelvis: skeleton index of the pelvis, -1 when not humanoid.
    """

    roles: tuple
    sides: tuple
    sources: tuple
    body_parents: np.ndarray
    humanoid: bool
    pelvis: int

    def role_of(self, names, bone_name):
        """(role, side, source) of a bone by name, given the skeleton's ``names``."""
        index = names.index(bone_name)
        return self.roles[index], self.sides[index], self.sources[index]


def recognise(skeleton, role_overrides=None):
    """Detect the role of every bone of ``skeleton``.

    Args:
        skeleton: physics.Skeleton.
        role_overrides: optional {bone name: role} set by the artist; a role from
            ``OVERRIDE_ROLES`` ('none' = not simulated). Overrides win over detection.

    Returns:
        BoneRoles.
    """
    overrides = dict(role_overrides or {})
    names = skeleton.names
    count = len(names)
    roles = [segments.bone_role(name) for name in names]
    sides = [segments.bone_side(name) for name in names]
    sources = ["name"] * count
    rigify = any(name.startswith(RIGIFY_DEFORM_PREFIX) for name in names)
    if rigify:
        for index, name in enumerate(names):
            if not name.startswith(RIGIFY_DEFORM_PREFIX):
                roles[index], sources[index] = "control", "rig"
    body_parents = _body_parents(names, skeleton.parents, rigify)
    for index, name in enumerate(names):
        if name in overrides:
            roles[index], sources[index] = overrides[name], "override"

    topology = _Topology(skeleton, body_parents, roles, sides, sources)
    pelvis = topology.run()
    humanoid = pelvis >= 0
    if not humanoid and overrides:
        present = set(roles)
        humanoid = {"thigh", "shin"} <= present and bool({"pelvis", "spine", "chest"} & present)
    for index, name in enumerate(names):
        if name in overrides:
            roles[index], sources[index] = overrides[name], "override"
    return BoneRoles(tuple(roles), tuple(sides), tuple(sources), body_parents, humanoid, pelvis)


def _rigify_base(name):
    for prefix in _RIGIFY_PREFIXES:
        if name.startswith(prefix):
            return name[len(prefix):]
    return name


def _body_parents(names, parents, rigify):
    """Anatomical parent of each bone (see BoneRoles.body_parents), guaranteed acyclic."""
    body_parents = np.array(parents, dtype=int)
    if not rigify:
        return body_parents
    index_of = {name: index for index, name in enumerate(names)}
    for index, name in enumerate(names):
        if not name.startswith(RIGIFY_DEFORM_PREFIX):
            continue
        ancestor = parents[index]
        while ancestor >= 0:
            match = index_of.get(RIGIFY_DEFORM_PREFIX + _rigify_base(names[ancestor]), -1)
            if match >= 0 and match != index and not _is_ancestor(body_parents, index, match):
                break
            ancestor = parents[ancestor]
        body_parents[index] = match if ancestor >= 0 else -1
    return body_parents


def _is_ancestor(body_parents, ancestor, bone):
    """Whether ``ancestor`` is ``bone`` or above it through ``body_parents``."""
    seen = set()
    while bone >= 0 and bone not in seen:
        if bone == ancestor:
            return True
        seen.add(bone)
        bone = body_parents[bone]
    return False


class _Topology:
    """The topology pass of ``recognise``; writes into the role/side/source lists it gets."""

    def __init__(self, skeleton, body_parents, roles, sides, sources):
        self.roles, self.sides, self.sources = roles, sides, sources
        count = len(roles)
        rest = skeleton.rest_world
        self.heads = rest[:, :3, 3]
        self.tails = self.heads + rest[:, :3, 1] * skeleton.lengths_m[:, None]
        self.lengths = skeleton.lengths_m
        # A bone named like a root may still be the pelvis (MakeHuman's "root"): the
        # topology decides; one left above the pelvis or outside the humanoid stays a root.
        self.eligible = np.array([role not in segments.UNSIMULATED_ROLES
                                  or (role == "root" and source == "name")
                                  for role, source in zip(roles, sources)])
        self.parent = np.full(count, -1)
        for index in range(count):
            ancestor = body_parents[index]
            while ancestor >= 0 and not self.eligible[ancestor]:
                ancestor = body_parents[ancestor]
            self.parent[index] = ancestor
        self.children = [[] for _ in range(count)]
        for index in np.flatnonzero(self.eligible):
            if self.parent[index] >= 0:
                self.children[self.parent[index]].append(int(index))
        self.all_children = [[] for _ in range(count)]
        for index, parent in enumerate(body_parents):
            if parent >= 0:
                self.all_children[parent].append(index)
        self._measure()

    def _measure(self):
        """Per eligible bone: longest chain length below it, its first child on that chain,
        and the length-weighted centroid of its subtree."""
        count = len(self.roles)
        depth = np.zeros(count, dtype=int)
        for index in range(count):
            bone, steps = index, 0
            while self.parent[bone] >= 0:
                bone, steps = self.parent[bone], steps + 1
            depth[index] = steps
        self.path = np.zeros(count)
        self.next = np.full(count, -1)
        weight = np.maximum(self.lengths, 1e-6)
        self.mass = np.where(self.eligible, weight, 0.0)
        self.moment = (self.heads + self.tails) / 2 * self.mass[:, None]
        for bone in sorted(np.flatnonzero(self.eligible), key=lambda b: -depth[b]):
            below = self.children[bone]
            if below:
                best = max(below, key=lambda c: self.path[c])
                self.path[bone] = self.lengths[bone] + self.path[best]
                self.next[bone] = best
                for child in below:
                    self.mass[bone] += self.mass[child]
                    self.moment[bone] += self.moment[child]
            else:
                self.path[bone] = self.lengths[bone]

    def centroid(self, bone):
        return self.moment[bone] / self.mass[bone]

    def reach(self, base, child):
        """Length of the longest chain from ``base``'s head through ``child``, metres."""
        return self.path[child] + np.linalg.norm(self.heads[child] - self.heads[base])

    def direction(self, base, child):
        offset = self.centroid(child) - self.heads[base]
        return offset / max(np.linalg.norm(offset), 1e-9)

    def run(self):
        """Assign trunk and limb roles; the pelvis index, or -1 when not humanoid."""
        found = self._find_pelvis()
        if found is None:
            return -1
        pelvis, legs, spine = found
        self.up = -(self.direction(pelvis, legs[0]) + self.direction(pelvis, legs[1]))
        self.up /= np.linalg.norm(self.up)
        self.axis_origin = self.heads[pelvis]
        leg_reach = min(self.reach(pelvis, leg) for leg in legs)
        spine_chain, chest, arms, neck_chain = self._walk_spine(pelvis, spine, leg_reach)
        self._set(pelvis, "pelvis", "")
        ancestors = self._ancestors(pelvis)
        for bone in ancestors:
            self._set(bone, "root", self.sides[bone])
        placed = {pelvis, *ancestors} | self._assign_trunk(spine_chain, chest, neck_chain)
        limb_sides = self._limb_sides(pelvis, legs, chest, arms)
        for child, side in zip(legs, limb_sides[:2]):
            placed |= self._assign_leg(child, side)
        for child, side in zip(arms, limb_sides[2:]):
            placed |= self._assign_arm(child, side)
        self._assign_rest(pelvis, placed)
        return pelvis

    def _set(self, bone, role, side):
        if self.sources[bone] == "override":
            return
        if role != self.roles[bone]:
            self.sources[bone] = "topology"
        self.roles[bone] = role
        self.sides[bone] = side

    def _ancestors(self, bone):
        out = []
        while self.parent[bone] >= 0:
            bone = self.parent[bone]
            out.append(bone)
        return out

    def _pair(self, base, candidates, reference=None):
        """Best left/right pair among ``candidates`` (children of ``base``), or None.

        A pair has chains of similar length whose centroids lie on opposite sides of the
        line through ``base`` along ``reference`` (if given) and leave ``base`` together
        (legs) when ``reference`` is None.
        """
        best, best_score = None, 0.0
        for i, first in enumerate(candidates):
            for second in candidates[i + 1:]:
                long_a, long_b = self.reach(base, first), self.reach(base, second)
                if min(long_a, long_b) < PAIR_LENGTH_RATIO * max(long_a, long_b):
                    continue
                dir_a, dir_b = self.direction(base, first), self.direction(base, second)
                if reference is None:
                    if np.dot(dir_a, dir_b) < LEG_PAIR_MIN_COS:
                        continue
                    gap = self.centroid(first) - self.centroid(second)
                    if np.linalg.norm(gap) < 0.1 * max(long_a, long_b):
                        continue
                else:
                    lateral_a = dir_a - np.dot(dir_a, reference) * reference
                    lateral_b = dir_b - np.dot(dir_b, reference) * reference
                    if np.dot(lateral_a, lateral_b) >= 0.0:
                        continue
                if long_a + long_b > best_score:
                    best, best_score = (first, second), long_a + long_b
        return best

    def _find_pelvis(self):
        """(pelvis, (leg child, leg child), spine child) with the longest legs, or None."""
        best, best_score = None, 0.0
        for base in np.flatnonzero(self.eligible):
            below = self.children[base]
            if len(below) < 3:
                continue
            legs = self._pair(base, below)
            if legs is None:
                continue
            down = self.direction(base, legs[0]) + self.direction(base, legs[1])
            spines = [c for c in below if c not in legs
                      and np.dot(self.direction(base, c), down / np.linalg.norm(down))
                      < SPINE_MAX_COS]
            if not spines:
                continue
            score = self.reach(base, legs[0]) + self.reach(base, legs[1])
            if score > best_score:
                spine = max(spines, key=lambda c: self.path[c])
                best, best_score = (int(base), legs, spine), score
        return best

    def _walk_spine(self, pelvis, spine, leg_reach):
        """Walk up from the pelvis's spine child, following the bone most in line with up.

        Returns (spine bones, chest or -1, the chest's arm children, bones above the chest).
        Without arms, the top bone of the walk is the head.
        """
        bone, chain = spine, [spine]
        while True:
            below = self.children[bone]
            if not below:
                break
            up_child = max(below, key=lambda c: np.dot(self.direction(bone, c), self.up))
            sideways = [c for c in below if c != up_child
                        and self.reach(bone, c) > ARM_MIN_LEG_FRACTION * leg_reach]
            arms = self._pair(bone, sideways, self.up)
            if arms is not None:
                return chain[:-1], bone, arms, self._up_chain(up_child)
            if np.dot(self.direction(bone, up_child), self.up) <= 0.0:
                break
            bone = up_child
            chain.append(bone)
        return chain[:-1], -1, (), chain[-1:]

    def _up_chain(self, bone):
        chain = [bone]
        while self.children[bone]:
            bone = max(self.children[bone],
                       key=lambda c: np.dot(self.direction(bone, c), self.up))
            if np.dot(self.direction(chain[-1], bone), self.up) <= 0.0:
                break
            chain.append(bone)
        return chain

    def _assign_trunk(self, spine_chain, chest, neck_chain):
        """Spine, chest, neck and head roles; returns the bones placed (with the face)."""
        placed = set(spine_chain) | set(neck_chain)
        for bone in spine_chain:
            self._set(bone, "spine", "")
        if chest >= 0:
            self._set(chest, "chest", "")
            placed.add(chest)
        if not neck_chain:
            return placed
        named = [bone for bone in neck_chain if self.roles[bone] == "head"]
        head = named[0] if named else neck_chain[-1]
        for bone in neck_chain[:neck_chain.index(head)]:
            self._set(bone, "neck", "")
        self._set(head, "head", "")
        for bone in self._descendants(head):
            if self.roles[bone] not in segments.UNSIMULATED_ROLES:
                self._set(bone, "face", self.sides[bone])
            placed.add(bone)
        return placed

    def _descendants(self, bone):
        out, stack = [], list(self.all_children[bone])
        while stack:
            child = stack.pop()
            out.append(child)
            stack.extend(self.all_children[child])
        return out

    def _chain(self, start, stop_roles=()):
        chain, bone = [start], start
        while self.next[bone] >= 0 and self.roles[bone] not in stop_roles:
            bone = self.next[bone]
            chain.append(int(bone))
        return chain

    def _lateral(self, point):
        offset = point - self.axis_origin
        return np.linalg.norm(offset - np.dot(offset, self.up) * self.up)

    def _starts_at_midline(self, bone):
        return self._lateral(self.heads[bone]) < MIDLINE_FRACTION * self._lateral(self.tails[bone])

    def _height(self, point):
        return float(np.dot(point, self.up))

    def _limb_sides(self, pelvis, legs, chest, arms):
        """Side of each leg then arm: the names' side if they agree, else the geometry's."""
        forward = np.zeros(3)
        for child in legs:
            last = self._chain(child)[-1]
            along = self.tails[last] - self.heads[last]
            forward += along - np.dot(along, self.up) * self.up
        if np.linalg.norm(forward) < 1e-6 * max(self.path[pelvis], 1e-9):
            forward = np.array([0.0, -1.0, 0.0]) - self.up[1] * self.up
        left = np.cross(self.up, forward / np.linalg.norm(forward))
        sides = []
        for base, pair in ((pelvis, legs), (chest, arms)):
            named = [self._named_side(child) for child in pair]
            if sorted(named) != ["L", "R"]:
                named = ["L" if np.dot(self.centroid(c) - self.heads[base], left) > 0 else "R"
                         for c in pair]
            sides += named
        return sides

    def _named_side(self, child):
        votes = [self.sides[bone] for bone in [child] + self._descendants(child)
                 if self.sides[bone]]
        return max(set(votes), key=votes.count) if votes else ""

    def _assign_leg(self, child, side):
        chain = self._chain(child, stop_roles=("toe",))
        named = [self.roles[b] if self.roles[b] in LEG_ROLES else "" for b in chain]
        start = 0
        if self.roles[chain[0]] in ("pelvis", "helper") or (
                not named[0] and len(chain) > 3 and self._starts_at_midline(chain[0])):
            self._set(chain[0], "helper", side)
            start = 1
        legs = chain[start:]
        named = named[start:]
        points = [self._height(self.heads[b]) for b in legs] + [self._height(self.tails[legs[-1]])]
        top, bottom = points[0], min(points)
        foot = next((i for i, role in enumerate(named) if role == "foot"), None)
        if foot is None:
            foot = next((i for i, height in enumerate(points[:-1]) if i > 0 and
                         height - bottom < FOOT_HEIGHT_FRACTION * (top - bottom)), len(legs))
        ankle = points[foot] if foot < len(legs) else bottom
        for index, bone in enumerate(legs):
            if named[index]:
                role = named[index]
            elif index >= foot:
                role = "foot" if index == foot else "toe"
            else:
                middle = (points[index] + points[index + 1]) / 2
                role = "thigh" if middle - ankle > 0.5 * (top - ankle) else "shin"
            self._set(bone, role, side)
        return self._limb_rest(chain, side, "helper")

    def _assign_arm(self, child, side):
        chain = self._chain(child, stop_roles=("hand",))
        named = [self.roles[b] if self.roles[b] in ARM_ROLES else "" for b in chain]
        hand = next((i for i, role in enumerate(named) if role == "hand"), None)
        if hand is None:
            hand = next((i for i, bone in enumerate(chain) if i >= 2
                         and len(self.children[bone]) >= 2), len(chain) - 1)
        chain = chain[:hand + 1]
        named = named[:hand + 1]
        start = 0
        if named[0] == "clavicle" or (not named[0] and hand >= 3
                                      and self._starts_at_midline(chain[0])):
            self._set(chain[0], "clavicle", side)
            start = 1
        arm = chain[start:hand]
        total = sum(self.lengths[b] for b in arm)
        along = 0.0
        for index, bone in enumerate(arm, start):
            middle = along + self.lengths[bone] / 2
            along += self.lengths[bone]
            role = named[index] or ("upper_arm" if middle < 0.5 * total else "forearm")
            self._set(bone, role, side)
        self._set(chain[hand], "hand", side)
        for bone in self._descendants(chain[hand]):
            if self.roles[bone] not in segments.UNSIMULATED_ROLES:
                self._set(bone, "finger", side)
        return self._limb_rest(chain, side, "helper") | set(self._descendants(chain[hand]))

    def _limb_rest(self, chain, side, role):
        """Side branches of a limb chain: helpers (unless their names say unsimulated)."""
        done = set(chain)
        for bone in chain:
            for child in self.all_children[bone]:
                if child in done:
                    continue
                for branch in [child] + self._descendants(child):
                    if branch in done:
                        continue
                    done.add(branch)
                    if self.roles[branch] not in segments.UNSIMULATED_ROLES:
                        self._set(branch, role, side or self.sides[branch])
        return done

    def _assign_rest(self, pelvis, assigned):
        """Bones of the pelvis's tree not yet placed: named body roles in the wrong place
        are helpers; generic bones (a tail, a cape) stay generic and simulated."""
        for bone in self._descendants(pelvis):
            if bone in assigned:
                continue
            role = self.roles[bone]
            if role in segments.ROLES:
                self._set(bone, "helper", self.sides[bone])


def feature_availability(layout):
    """Which humanoid-only features a ragdoll supports, and why not where it does not.

    Args:
        layout: physics.layout.BodyLayout.

    Returns:
        {feature: {"available": bool, "reason": str}} for each humanoid-only capability a
        registered feature declares (FeatureKind.needs; the reason is '' when available),
        ready for JSON.
    """
    present = set(zip(layout.roles, layout.sides))
    out = {}
    for feature, needs in (need for kind in feature_kinds() for need in kind.needs):
        label = feature.replace("_", " ")
        if not layout.humanoid:
            reason = (f"{label} is not available: the skeleton is not recognised as a "
                      "humanoid (no pelvis with two legs and a spine); set bone roles in the "
                      "Bone Roles panel to use it")
        else:
            missing = [f"{role} {side}".strip() for role, side in needs
                       if (role, side) not in present]
            reason = (f"{label} is not available: no simulated {', '.join(missing)} bone"
                      if missing else "")
        out[feature] = {"available": not reason, "reason": reason}
    return out


def role_report(layout):
    """Report fields (JSON-ready) about recognition: feature availability and body roles."""
    return {
        "features": feature_availability(layout),
        "body_roles": {name: {"role": role, "side": side}
                       for name, role, side in zip(layout.names, layout.roles, layout.sides)},
    }
