"""One MuJoCo world stepping one or more ragdolls together, one animation frame at a time."""

import re
import weakref

import mujoco
import numpy as np
from mujoco import rollout

from .errors import RagdollError

_mujoco_messages = []
# MuJoCo's warning callback is process-wide: the first World sets ours, the last one freed
# puts back the one it found.
_callback = {"worlds": 0, "previous": None}


def _keep_warning(message):
    """MuJoCo warning callback: keep the text for our error message (no MUJOCO_LOG.TXT)."""
    _mujoco_messages.append(message.strip())
    del _mujoco_messages[:-5]


def _hold_warning_callback():
    if _callback["worlds"] == 0:
        _callback["previous"] = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_keep_warning)
    _callback["worlds"] += 1


def _release_warning_callback():
    _callback["worlds"] -= 1
    if _callback["worlds"] == 0:
        mujoco.set_mju_user_warning(_callback["previous"])
        _callback["previous"] = None


_DIVERGENCE_WARNINGS = [int(warning) for warning in (
    mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL)]
# Two characters whose capsules overlap deeper than this at the first frame would be pushed
# apart explosively: that is a scene to fix, not a simulation to run.
START_OVERLAP_M = 0.01
# What a rollout carries from one frame to the next (time, qpos, qvel, act, plugin state),
# and what it is given at every step: the controls, and the inputs set from Python that it
# would otherwise reset (active welds of a held load, animated colliders' poses).
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_INPUTS = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_EQ_ACTIVE
           | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)


class World:
    """The shared MjData of the characters of one model, and the stepping they share.

    Each character is a physics.simulation.Simulation that registers itself here; its
    controls fill its own columns of the world's control rows, and one ``mj_step`` advances
    everyone, so characters collide with each other, the colliders and each other's loads.

    Args:
        model: the compiled MjModel (physics.model_builder.WorldModel.model).
        substeps: physics steps per animation frame.
    """

    def __init__(self, model, substeps):
        _hold_warning_callback()
        weakref.finalize(self, _release_warning_callback)
        self.model = model
        self.data = mujoco.MjData(model)
        self.substeps = substeps
        self.simulations = []
        self.frame = None
        self.impulses = []
        self._frame_rows = np.zeros((substeps, model.nu))
        self._state_size = mujoco.mj_stateSize(model, _STATE)
        self._input_size = mujoco.mj_stateSize(model, _INPUTS)
        self._roller = rollout.Rollout(nthread=0)  # steps in the calling thread
        self._warning_counts = self._divergence_warning_count()

    def reset(self, frame, targets, next_targets=None):
        """Put every character exactly in its target pose (one TargetPose each), at rest, or
        moving as the animation moves from ``targets`` to ``next_targets`` (one frame on).

        A motion-capture clip starts mid-stride: a walker started at rest lags its animation
        by the distance it takes the legs to reach the walk's speed, and never makes it up.

        Raises:
            RagdollError: when two characters start inside each other.
        """
        mujoco.mj_resetData(self.model, self.data)
        if next_targets is not None:
            for simulation, target in zip(self.simulations, next_targets, strict=True):
                simulation.place(target)
            following = self.data.qpos.copy()
        for simulation, target in zip(self.simulations, targets, strict=True):
            simulation.place(target)
        if next_targets is not None:
            frame_dt = self.simulations[0].ragdoll.frame_dt_s
            mujoco.mj_differentiatePos(self.model, self.data.qvel, frame_dt, self.data.qpos,
                                       following)
        mujoco.mj_forward(self.model, self.data)
        self.frame = frame
        self._reset_frame = frame
        self._warning_counts = self._divergence_warning_count()
        if len(self.simulations) > 1:
            self._check_apart()

    def _check_apart(self):
        """Raise RagdollError naming two characters whose capsules overlap deeply now."""
        owner = np.full(self.model.ngeom, -1)
        for index, simulation in enumerate(self.simulations):
            owner[simulation.ragdoll.geoms] = index
        data = self.data
        for contact in data.contact[:data.ncon]:
            first, second = owner[contact.geom1], owner[contact.geom2]
            if first >= 0 and second >= 0 and first != second and (
                    contact.dist < -START_OVERLAP_M):
                names = [self.simulations[i].ragdoll.prefix.rstrip("/") for i in (first, second)]
                raise RagdollError(
                    f"Armatures '{names[0]}' and '{names[1]}' start inside each other at frame "
                    f"{self.frame} ({-contact.dist * 100:.0f} cm deep): move them apart, or "
                    "bake them separately")

    def control_rows(self, targets, next_targets):
        """(..., substeps, nu) controls of every character for the frame(s) between targets.

        Args:
            targets, next_targets: one TargetPose per character (one-frame or many-frame).
        """
        rows = np.zeros(targets[0].root_pos.shape[:-1] + (self.substeps, self.model.nu))
        for simulation, target, next_target in zip(self.simulations, targets, next_targets,
                                                   strict=True):
            simulation.control_rows(target, next_target, out=rows)
        return rows

    def step_frame(self, targets, next_targets, inputs=None, planned=None):
        """Advance one animation frame; each character tracks from its target to the next.

        Args:
            targets, next_targets: one TargetPose per character.
            inputs: each character's animated inputs this frame, {name: value} (a load's
                ``grab``; default: none).
            planned: optional callable giving the (substeps, nu) controls of these very
                targets (control_rows, planned ahead for many frames at once with the gains
                as they are when it is called), used when no feature changes the targets.

        Raises:
            RagdollError: when MuJoCo reports an unstable state or the state is not finite.
        """
        inputs = [{}] * len(self.simulations) if inputs is None else inputs
        rows = self._frame_rows
        watchers, stepped, changed = [], [], planned is None
        for simulation, target, next_target, values in zip(self.simulations, targets,
                                                           next_targets, inputs, strict=True):
            adjusted, adjusted_next, watcher = simulation.before_frame(target, next_target,
                                                                       values)
            changed = changed or adjusted is not target or adjusted_next is not next_target
            stepped.append((adjusted, adjusted_next))
            if watcher is not None:
                watchers.append(watcher)
        if changed:
            for simulation, (target, next_target) in zip(self.simulations, stepped):
                simulation.control_rows(target, next_target, out=rows)
        else:
            rows[:] = planned()
        for simulation, (target, next_target) in zip(self.simulations, stepped):
            simulation.add_leg_support(rows, target, next_target)
        if len(watchers) > 1:
            def after_substep():
                for watcher in watchers:
                    watcher()
        else:
            after_substep = watchers[0] if watchers else None
        self.step_controls(rows, after_substep)
        for simulation in self.simulations:
            simulation.after_frame()

    def step_controls(self, rows, after_substep=None):
        """Advance one frame with precomputed controls ``rows`` (substeps, nu).

        Pending impulses (Simulation.apply_impulse) act over the first step. ``after_substep``,
        if given, is called after every physics step (contact watching). Without either, the
        steps run in one ``mujoco.rollout`` call (no Python per step; the same state).

        Raises:
            RagdollError: when MuJoCo reports an unstable state or the state is not finite.
        """
        data, model = self.data, self.model
        if after_substep is None and not self.impulses:
            states = self._rollout(rows)
            self._restore_last_step(states[-2], states[-1], rows[-1])
            rows = ()
        for substep, row in enumerate(rows):
            data.ctrl[:] = row
            if substep == 0 and self.impulses:
                for body, impulse in self.impulses:
                    data.xfrc_applied[body, :3] += impulse / model.opt.timestep
                mujoco.mj_step(model, data)
                for body, _ in self.impulses:
                    data.xfrc_applied[body, :3] = 0.0
                self.impulses = []
            else:
                mujoco.mj_step(model, data)
            if after_substep is not None:
                after_substep()
        mujoco.mj_kinematics(model, data)
        self.frame += 1
        self.check_stable()

    def step_many(self, rows, after_frame=None):
        """Advance ``len(rows)`` frames with controls ``rows`` (frames, substeps, nu) in one call.

        The steps run in C in one ``mujoco.rollout`` (no Python per step, and the GIL is
        released, so another thread, such as Blender reading the next frames, runs meanwhile);
        the trajectory is the one step_controls would give. Then each frame is put back into
        ``data`` as step_controls leaves it (the end state and its body poses; actuator forces
        and contacts of the frame's last step) for ``after_frame(index)`` to record. Pending
        impulses fall back to step_controls.

        Raises:
            RagdollError: when MuJoCo reports an unstable state or the state is not finite.
        """
        if self.impulses:
            for index, frame_rows in enumerate(rows):
                self.step_controls(frame_rows)
                if after_frame is not None:
                    after_frame(index)
            return
        model, data = self.model, self.data
        count, substeps, nu = rows.shape
        states = self._rollout(rows.reshape(count * substeps, nu))
        for index in range(count):
            end = (index + 1) * substeps
            state = states[end]
            self._restore_last_step(states[end - 1], state, rows[index, -1])
            self.frame += 1
            if not np.isfinite(state).all():
                self.check_stable()
            if after_frame is not None:
                after_frame(index)
        self.check_stable()

    def _restore_last_step(self, before, after, row):
        """Leave ``data`` as mj_step leaves it after the step from state ``before`` to
        ``after`` with controls ``row``: the state ``after``, its body poses, and the forces
        of that step (actuators, damping, contacts and their constraint forces), which a
        rollout does not keep."""
        model, data = self.model, self.data
        warmstart = data.qacc_warmstart.copy()
        mujoco.mj_setState(model, data, before, _STATE)
        data.ctrl[:] = row
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        mujoco.mj_fwdActuation(model, data)
        mujoco.mj_fwdAcceleration(model, data)
        mujoco.mj_fwdConstraint(model, data)
        mujoco.mj_setState(model, data, after, _STATE)
        mujoco.mj_kinematics(model, data)
        data.qacc_warmstart[:] = warmstart

    def _rollout(self, rows):
        """Step once per control row (steps, nu) in one ``mujoco.rollout`` from the current
        state, the other inputs held as they are; ``data`` is left in the last state.

        Returns:
            (steps + 1, nstate) the state before the first step and after each one.
        """
        model, data = self.model, self.data
        states = np.empty((len(rows) + 1, self._state_size))
        mujoco.mj_getState(model, data, states[0], _STATE)
        inputs = np.empty((1, len(rows), self._input_size))
        mujoco.mj_getState(model, data, inputs[0, 0], _INPUTS)
        inputs[0, 1:] = inputs[0, 0]
        inputs[0, :, :model.nu] = rows  # the controls come first in an inputs vector
        self._roller.rollout([model], [data], states[None, 0], inputs, control_spec=_INPUTS,
                        nstep=len(rows), skip_checks=True,
                        initial_warmstart=data.qacc_warmstart[None].copy(),
                        state=states[None, 1:], sensordata=np.empty((1, len(rows), 0)))
        return states

    def _divergence_warning_count(self):
        return int(self.data.warning.number[_DIVERGENCE_WARNINGS].sum())

    def check_stable(self):
        """Raise RagdollError when MuJoCo warned of divergence or the state is not finite."""
        count = self._divergence_warning_count()
        if count > self._warning_counts or not np.isfinite(self.data.qpos).all():
            message = _mujoco_messages[-1] if _mujoco_messages else ""
            detail = f" (MuJoCo: {message})" if message else ""
            raise RagdollError(
                f"The simulation became unstable at frame {self._warning_frame(message)}"
                f"{detail}: lower kp or kd, lower the pin strength, or raise the physics rate")

    def _warning_frame(self, message):
        """The frame a MuJoCo warning's 'Time = t' (s since the reset) falls in; the current
        frame when the message has no time (a chunk of frames is checked at its end)."""
        match = re.search(r"Time = ([0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?)", message)
        if match is None:
            return self.frame
        frame_s = self.model.opt.timestep * self.substeps
        return min(self.frame, self._reset_frame + int(float(match.group(1)) / frame_s) + 1)

