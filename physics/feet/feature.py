"""Foot placement as a feature: ray casts and two-bone leg IK on the animated targets."""

import numpy as np

from ..features import Feature
from ..targets import target_from_world
from .foot_placement import FootPlacer


class FootPlacementFeature(Feature):
    """Feet placed on stairs and uneven ground: ray casts and two-bone leg IK on the targets.

    Args:
        settings: physics.feet.foot_placement.FootPlacementSettings.

    Attributes:
        placer: its physics.feet.foot_placement.FootPlacer (after attach); live preview places
            one frame at a time with it.
    """

    adapts_targets = True

    def __init__(self, settings):
        self.settings = settings
        self.placer = None
        # Unplaced bone world frames by frame number, the last moved frame placed again, and
        # the feet placed in the last live frame.
        self._unplaced, self._moved, self._live_placed = {}, None, None

    def attach(self, simulation):
        self.placer = FootPlacer(simulation.ragdoll, self.settings)

    def adapt_targets(self, simulation, world, frames):
        self._unplaced = dict(zip((int(frame) for frame in frames), world))
        self._moved = None
        return self.placer.place(world)[0]

    def unplaced_bodies(self, simulation, frames):
        """(F, nb, 4, 4) world frames of the bodies at ``frames`` before foot placement (the
        animation on its own floor), or None unless every frame's unplaced pose is kept (a
        bake keeps the whole range)."""
        if not all(int(frame) in self._unplaced for frame in frames):
            return None
        world = np.stack([self._unplaced[int(frame)] for frame in frames])
        return world[:, simulation.ragdoll.layout.bones]

    def adapt_frame(self, simulation, frame, world, continuing, keep=True):
        """Place the feet of one live frame (its unplaced frames kept first, for moved_targets);
        a frame read ahead (``keep`` False) is placed on from the last one and not kept."""
        if not keep:
            self.placer.place_one(world, self._live_placed)
            return
        self.remember(frame, world)
        self._live_placed = self.placer.place_one(
            world, self._live_placed if continuing else None)

    def remember(self, frame, world):
        """Keep frame ``frame``'s unplaced bone world frames (n, 4, 4) (live preview places
        one frame at a time), with the frame before it."""
        kept = {frame: np.array(world)}
        if frame - 1 in self._unplaced:
            kept[frame - 1] = self._unplaced[frame - 1]
        self._unplaced = kept

    def moved_targets(self, simulation, move):
        """(target, next target) of the frame about to be stepped, from the animation moved by
        ``move`` (4, 4) (after a fall, to where the character stands) and its feet placed
        again on the surfaces where it now is: the whole range was placed where the animation
        was. None without the unplaced frames (a frame jumped to in live preview)."""
        frame = int(simulation.frame)
        if frame not in self._unplaced or frame + 1 not in self._unplaced:
            return None
        if self._moved is not None and self._moved[0] == (frame, move.tobytes()):
            target, placed = self._moved[1], self._moved[2]
        else:
            target, placed = self._place_moved(simulation, frame, move, None)
        next_target, next_placed = self._place_moved(simulation, frame + 1, move, placed)
        self._moved = ((frame + 1, move.tobytes()), next_target, next_placed)
        return target, next_target

    def _place_moved(self, simulation, frame, move, previous):
        frames = move @ self._unplaced[frame]
        placed = self.placer.place_one(frames, previous)
        return target_from_world(simulation.ragdoll, frames), placed
