"""The levelling grip: while a load is carried, the holding wrists keep it at the tilt the
animation's hands give it.

Two hands welded to a box on either side hold its pitch about the line between them through
the wrists alone, and the wrists' servos track their own targets, not the box: on the lift
sample the 30 kg box pitched +-7 degrees at about 3 Hz as the carrier stood up (13.7 at
most), and the trunk's lean, which the arms inherit, added 4-8. People keep a carried box
level by feel. Here, after every physics step (a substep watcher: fed back once a frame, 42
ms late, the same loop drove the 15 kg box's faster oscillation to 18-28 degrees), the
wrists add a torque for the next step:

- a spring on the load's tilt from the up the animation's hands give it (the grab's
  vertical turned as the animated hands have turned since the grab), LEVEL_GAIN times as
  stiff as the held wrist servos;
- a damper on the load's tilting spin, critically damped (LEVEL_DAMPING_RATIO) for the
  load's inertia about the line between the hands against the wrists' whole stiffness, and
  at most LEVEL_DAMPING_STEP of that inertia per physics step: the damper is explicit, and
  on a 0.1 kg box a damper sized as the wrists' kd diverged within a second.

The torque is a joint torque at each wrist (``qfrc_applied`` on its ball joint: equal and
opposite on the hand and the forearm, so no help from outside), at most the wrist servo's
strength. It acts only while the whole load is carried (``Hold.carried_share`` 1).
"""

import numpy as np

from ..targets import body_frames
from ..transforms import matrix_from_quat

# The tilt spring's stiffness in multiples of a held wrist servo's kp. On the lift sample,
# the 30 kg / 15 kg / 0.1 kg box's largest tilt: 6.6 / 5.5 degrees at 0.5, 5.6 / 4.7 / 2.2 at
# 1, 5.5 / 4.3 at 1.5, 5.5 / 3.9 / 1.7 at 2 (13.7 / 9.0 / 3.3 without the grip).
LEVEL_GAIN = 1.0
# The tilt damper's damping ratio: at 30 / 15 kg, 5.6 / 4.9 degrees at 0.7, 5.6 / 4.7 at 1,
# 5.1 / 4.7 at 1.5.
LEVEL_DAMPING_RATIO = 1.0
# Most damping per physics step, in multiples of the load's inertia about the hands' line.
LEVEL_DAMPING_STEP = 0.5

_UP = np.array([0.0, 0.0, 1.0])


class LevelGrip:
    """The levelling grip of one Hold (physics.load.hold).

    Args:
        simulation: physics.simulation.Simulation whose model has the load.
        hold: its physics.load.hold.Hold.
    """

    def __init__(self, simulation, hold):
        ragdoll = simulation.ragdoll
        self.simulation, self.hold = simulation, hold
        self._hands = np.asarray(hold.hand_indices, dtype=int)
        self._hand_bodies = ragdoll.body_ids[self._hands]
        self._hand_dofs = ragdoll.joint_dof_adr[self._hands - 1]
        self._servos = ragdoll.joint_actuators[self._hands - 1]
        self._rest_local = ragdoll.layout.rest_local()
        self._grab = None

    def watcher(self, target):
        """What to run after each physics step of the coming frame, or None while the whole
        load is not carried; ``target`` is the frame's TargetPose from the animation (before
        the load's posture, which leans the trunk and with it the arms)."""
        data = self.simulation.data
        for dof in self._hand_dofs:
            data.qfrc_applied[dof:dof + 3] = 0.0
        if not self.hold.held:
            self._grab = None
            return None
        animated = body_frames(self.simulation.ragdoll.layout, self._rest_local,
                               target)[self._hands, :3, :3]
        if self._grab is None:
            self._grab = _GrabState(self.simulation, self.hold, animated)
        if self.hold.carried_share < 1.0:
            return None
        return self._step(self._grab.intended_up(animated))

    def _step(self, intended):
        """The after-step callable that sets the wrists' torques toward ``intended`` (3,)."""
        simulation, grab = self.simulation, self._grab
        model, data = simulation.model, simulation.data
        kp = float(model.actuator_gainprm[self._servos, 0].mean())
        strength = float(model.actuator_forcerange[self._servos, 1].min())
        stiffness = LEVEL_GAIN * kp
        wrists = len(self._hands)
        damping = min(2.0 * LEVEL_DAMPING_RATIO
                      * np.sqrt(wrists * kp * (1.0 + LEVEL_GAIN) * grab.inertia_kgm2),
                      LEVEL_DAMPING_STEP * grab.inertia_kgm2 / model.opt.timestep) / wrists
        load, spin_dofs, load_up = self.hold.body, self.hold.spin_dofs, grab.load_up
        bodies, dofs = self._hand_bodies, self._hand_dofs

        def set_wrist_torques():
            rotation = data.xmat[load].reshape(3, 3)
            spin = rotation @ data.qvel[spin_dofs]
            spin -= (spin @ intended) * intended
            torque = stiffness * _turn(rotation @ load_up, intended) - damping * spin
            norm = float(np.linalg.norm(torque))
            if norm > strength:
                torque *= strength / norm
            for body, dof in zip(bodies, dofs):
                data.qfrc_applied[dof:dof + 3] = data.xmat[body].reshape(3, 3).T @ torque
        return set_wrist_torques


class _GrabState:
    """What the grip keeps from the first held frame: the load's up (its own frame), the
    animated hands' world rotations (h, 3, 3), and the load's inertia about the line between
    the hands (kg*m^2)."""

    def __init__(self, simulation, hold, animated_hands):
        model, data = simulation.model, simulation.data
        rotation = data.xmat[hold.body].reshape(3, 3)
        self.load_up = rotation.T @ _UP
        self.hands = animated_hands
        heads = data.xpos[simulation.ragdoll.body_ids[hold.hand_indices]]
        line = heads[-1] - heads[0]
        line /= max(float(np.linalg.norm(line)), 1e-9)
        principal = rotation @ matrix_from_quat(model.body_iquat[hold.body])
        about_centre = float(model.body_inertia[hold.body] @ (principal.T @ line) ** 2)
        offset = data.xipos[hold.body] - heads[0]
        offset -= (offset @ line) * line
        self.inertia_kgm2 = about_centre + float(model.body_mass[hold.body] * offset @ offset)

    def intended_up(self, animated_hands):
        """(3,) unit up the animation's hands give the load now: the vertical, turned as the
        animated hands have turned since the grab (averaged over the hands)."""
        turned = np.einsum("hij,hkj,k->i", animated_hands, self.hands, _UP)
        return turned / max(float(np.linalg.norm(turned)), 1e-9)


def _turn(start, end):
    """Rotation vector (3,) of the smallest turn taking unit ``start`` onto unit ``end``."""
    axis = np.cross(start, end)
    sine = float(np.linalg.norm(axis))
    if sine < 1e-12:
        return np.zeros(3)
    return axis / sine * np.arctan2(sine, float(start @ end))
