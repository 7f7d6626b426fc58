"""Rejoin the animation where the character fell, instead of being pulled back to its path.

When the weak balance lets a fallen character recover, the rest of the animation is moved
(a turn about the vertical and a shift in the ground plane) so that it continues from where
the feet lie and the way the hips face, instead of the root pin dragging the body back to
where the animation would have been. The feet, not the pelvis: the body rises over them
(lifted by the root pin, or by its limbs in a get-up, physics.balance.get_up). Joint
targets are unchanged; only where the animation happens moves.
"""

from dataclasses import replace

import numpy as np

from ..support import find_legs
from ..transforms import quat_multiply


class Rejoin:
    """The root offset of one character after its falls.

    Args:
        simulation: physics.simulation.Simulation.
        balance: its physics.balance.weak_balance.WeakBalance.

    Attributes:
        events: [{"frame", "offset_m" [x, y], "heading_rad"}] each time the offset was set:
            the moved animation is the animation turned by the heading about the world's
            vertical axis, then shifted by the offset.
    """

    def __init__(self, simulation, balance):
        self.simulation, self.balance = simulation, balance
        self.legs = find_legs(simulation.ragdoll.layout)
        self.events = []
        self._rotation = np.eye(3)
        self._quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._pivot = np.zeros(3)
        self._shift = np.zeros(3)
        self._was_limp = False

    @property
    def active(self):
        """Whether an offset is applied."""
        return bool(self.events)

    def update(self, target):
        """Set the offset once the body starts to recover from a fall (``target``: this
        frame's one-frame TargetPose, before any offset)."""
        limp = self.balance.support == 0.0
        if self._was_limp and not limp and self.legs:
            self.set_offset(target)
        self._was_limp = limp

    def apply(self, target):
        """``target`` (one or many frames) moved by the offset (unchanged without one)."""
        if not self.active:
            return target
        rotation, pivot, shift = self._rotation, self._pivot, self._shift
        moved_root = (target.root_pos - pivot) @ rotation.T + pivot + shift
        moved_com = (target.com_pos - pivot) @ rotation.T + pivot + shift
        return replace(target, root_pos=moved_root, com_pos=moved_com,
                       root_quat=quat_multiply(self._quat, target.root_quat))

    def set_offset(self, target):
        """Move the rest of the animation so it continues from where the feet are and the
        way the hips face now (``target``: this frame's one-frame TargetPose, unmoved)."""
        simulation = self.simulation
        facing = simulation.facing_xy()
        lateral = (target.com_pos[self.legs[0]["thigh"]] - target.com_pos[self.legs[1]["thigh"]])
        animated = np.cross(lateral, [0.0, 0.0, 1.0])[:2]
        turn = float(np.arctan2(facing[1], facing[0]) - np.arctan2(animated[1], animated[0]))
        turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
        cosine, sine = np.cos(turn), np.sin(turn)
        self._rotation = np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])
        self._quat = np.array([np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2)])
        feet = [leg["foot"] for leg in self.legs]
        self._pivot = target.com_pos[feet].mean(axis=0)
        lying = simulation.data.xipos[simulation.ragdoll.body_ids[feet]].mean(axis=0)
        self._shift = np.array([lying[0] - self._pivot[0], lying[1] - self._pivot[1], 0.0])
        self._record()

    def catch_up(self, target):
        """Shift (not turn) the moved animation so its pelvis is where the pelvis is now: a
        character that stood still while its animation walked on starts a step behind it.
        (The pelvis, not the feet: once walking, the feet are mid-stride.)"""
        simulation = self.simulation
        moved = (target.com_pos[0] - self._pivot) @ self._rotation.T + self._pivot + self._shift
        now = simulation.data.xipos[simulation.ragdoll.body_ids[0]]
        self._shift[:2] += now[:2] - moved[:2]
        self._record()

    def matrix(self):
        """(4, 4) the rigid move of the animation: the turn about the vertical, then the shift."""
        move = np.eye(4)
        move[:3, :3] = self._rotation
        move[:2, 3] = self.translation_m
        return move

    @property
    def translation_m(self):
        """(2,) the offset as a shift after a turn about the world's vertical axis: the moved
        animation puts a point p at R p + translation (R the turn by the heading)."""
        return (self._pivot - self._rotation @ self._pivot + self._shift)[:2]

    def _record(self):
        turn = float(np.arctan2(self._rotation[1, 0], self._rotation[0, 0]))
        self.events.append({"frame": int(self.simulation.frame),
                            "offset_m": [round(float(v), 4) for v in self.translation_m],
                            "heading_rad": round(turn, 4)})


def moved_targets(targets, frames, events):
    """The many-frame TargetPose ``targets`` at ``frames`` (F,) as the character tracked
    them after its rejoins: from the frame after each event on, the animation turned by the
    event's heading about the world's vertical axis and shifted by its offset (the report's
    measures, root error included, are then against the animation where it was moved)."""
    if not events:
        return targets
    root, com, quat = targets.root_pos.copy(), targets.com_pos.copy(), targets.root_quat.copy()
    for event in events:
        later = frames > event["frame"]
        turn = event["heading_rad"]
        cosine, sine = np.cos(turn), np.sin(turn)
        rotation = np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])
        shift = np.array([event["offset_m"][0], event["offset_m"][1], 0.0])
        source = targets
        root[later] = source.root_pos[later] @ rotation.T + shift
        com[later] = source.com_pos[later] @ rotation.T + shift
        quat[later] = quat_multiply(np.array([np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2)]),
                                    source.root_quat[later])
    return replace(targets, root_pos=root, com_pos=com, root_quat=quat)
