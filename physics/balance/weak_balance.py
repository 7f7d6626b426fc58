"""Weak root balance (thesis section 5.5): hits make the character stagger or fall.

Every frame the impulse that the features' hitters (a thrown ball: Feature.hitters), animated
colliders and other characters (anything but the floor, the static scene and the held load)
deliver to the ragdoll is summed from MuJoCo's contact forces. A hit releases the root pin
for a moment, so the body really gives way and then returns to the animation; a hit above
the balance threshold also drops the joint strengths to a limp fraction, so the character
falls. Strengths come back over the recovery time,
unless "stay down" is set.
"""

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .get_up import GetUpSettings
from ..settings import Setting, by_name, switch

# A hit of at least this impulse below the threshold makes the character stagger: the root
# pin's spring drops to STAGGER_PIN_FRACTION (its weight support stays) for STAGGER_TIME_S,
# then comes back over STAGGER_RECOVERY_S, so the body gives way and returns.
STAGGER_IMPULSE_NS = 0.5
STAGGER_PIN_FRACTION = 0.1
STAGGER_TIME_S = 0.3
STAGGER_RECOVERY_S = 0.7
# A contact is a hit only if the hitter comes at the body at least this fast (m/s, at the
# first step of the frame it touches): slower contact is pressure, such as a character
# leaning on another or resting against an animated collider, not a blow.
HIT_SPEED_MS = 0.5

BALANCE_SETTINGS = (
    Setting("balance_threshold_ns", 20.0, 0.0, 1e5, "N*s", "Balance Threshold",
            "Impulse of a hit by something other than the ground or the load above which the "
            "character goes limp and falls",
            source="the two-walkers sample: a walker's thigh hits with ~40 N*s, which fells "
                   "a character at 20 (sample_scenes/world_scenes.py)", soft_maximum=500.0),
    Setting("limp_fraction", 0.05, 0.0, 1.0, "fraction", "Limp Strength",
            "Fraction of the joint strengths kept while limp (the root pin drops to 0)",
            source="project default: limp enough to fall, stiff enough not to fold"),
    Setting("limp_time_s", 1.0, 0.0, 100.0, "s", "Limp Time",
            "How long the character stays limp after a hit before it recovers",
            source="project default: about the time a fall takes", soft_maximum=10.0),
    Setting("recovery_s", 2.0, 0.0, 100.0, "s", "Recovery Time",
            "Time over which the strengths come back after being limp",
            source="project default", soft_maximum=10.0),
)
BALANCE_SETTINGS_BY_NAME = by_name(BALANCE_SETTINGS)
STAY_DOWN = False
STAY_DOWN_SETTING = switch("stay_down", STAY_DOWN, "Stay Down",
                           "After a fall the character stays limp instead of recovering",
                           source="off: a character that falls gets up")


@dataclass(frozen=True)
class BalanceSettings:
    """Weak-balance settings: impulse threshold (N*s), limp strength fraction, times (s), and
    what follows a fall: stay down, or get up (physics.balance.get_up; a rig without two legs and a
    trunk recovers its strength over ``recovery_s`` instead)."""

    balance_threshold_ns: float = BALANCE_SETTINGS_BY_NAME["balance_threshold_ns"].default
    limp_fraction: float = BALANCE_SETTINGS_BY_NAME["limp_fraction"].default
    limp_time_s: float = BALANCE_SETTINGS_BY_NAME["limp_time_s"].default
    recovery_s: float = BALANCE_SETTINGS_BY_NAME["recovery_s"].default
    stay_down: bool = STAY_DOWN
    get_up: GetUpSettings = field(default_factory=GetUpSettings)

    def __post_init__(self):
        for setting in BALANCE_SETTINGS:
            setting.check(getattr(self, setting.name))


class WeakBalance:
    """Watches hits and schedules the strength of joints and root pin.

    Args:
        simulation: physics.simulation.Simulation.
        settings: BalanceSettings.
        hitter_geoms: geom ids whose contacts with the ragdoll count as hits.
    """

    def __init__(self, simulation, settings, hitter_geoms):
        self.simulation, self.settings = simulation, settings
        self.hitters = set(int(g) for g in hitter_geoms)
        ngeom = simulation.model.ngeom
        self._is_hitter = np.zeros(ngeom, dtype=bool)
        self._is_hitter[list(self.hitters)] = True
        self._is_own = np.zeros(ngeom, dtype=bool)
        self._is_own[simulation.ragdoll.geoms] = True
        self._hit_by = {}
        self.impacts = []
        self._frame_impulse = {}
        self._speed = {}
        self.strength = self.pin = self.support = 1.0
        self._limp_until = None
        self._stagger_until = None
        self._recover_from = None
        self.fallen = False
        self.time_s = 0.0
        # physics.balance.rejoin.Rejoin and physics.balance.get_up.GetUp (or None), set by
        # physics.balance.feature.BalanceFeature.
        self.rejoin = None
        self.get_up = None

    @property
    def limp_until_s(self):
        """Balance-clock time (s) the limp phase of the last fall lasts until (None: none)."""
        return self._limp_until

    @property
    def watching(self):
        """Whether contacts need checking this frame (any hitter near the ragdoll)."""
        return bool(self.hitters)

    def after_substep(self):
        """Add up this substep's contact impulses of hitters on ragdoll geoms."""
        model, data = self.simulation.model, self.simulation.data
        if not data.ncon:
            return
        pairs = data.contact.geom[:data.ncon]
        hit_second = self._is_hitter[pairs[:, 0]] & self._is_own[pairs[:, 1]]
        hit_first = self._is_hitter[pairs[:, 1]] & self._is_own[pairs[:, 0]]
        dt = model.opt.timestep
        force = np.zeros(6)
        for index in np.flatnonzero(hit_first | hit_second):
            hitter, body_geom = (int(g) for g in (pairs[index] if hit_second[index]
                                                  else pairs[index, ::-1]))
            mujoco.mj_contactForce(model, data, int(index), force)
            body = int(model.geom_bodyid[body_geom])
            self._frame_impulse[body] = self._frame_impulse.get(body, 0.0) + force[0] * dt
            self._hit_by.setdefault(body, int(model.geom_bodyid[hitter]))
            if body not in self._speed:
                velocity = np.zeros(6)
                mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_GEOM, hitter,
                                         velocity, 0)
                body_velocity = np.zeros(6)
                mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body,
                                         body_velocity, 0)
                self._speed[body] = float(np.linalg.norm(velocity[3:] - body_velocity[3:]))

    def after_frame(self, frame, frame_dt):
        """Turn this frame's hits into impacts and update the strength schedule."""
        self.time_s += frame_dt
        model, prefix = self.simulation.model, self.simulation.ragdoll.prefix
        for body, impulse in self._frame_impulse.items():
            if self._speed.get(body, 0.0) < HIT_SPEED_MS:
                continue
            broke = impulse > self.settings.balance_threshold_ns
            self.impacts.append({"frame": int(frame), "body": model.body(body).name[len(prefix):],
                                 "impulse_ns": round(float(impulse), 3),
                                 "by": model.body(self._hit_by[body]).name,
                                 "speed_ms": round(self._speed.get(body, 0.0), 3),
                                 "broke_balance": bool(broke)})
            if broke:
                self.knock_down(frame)
            if impulse >= STAGGER_IMPULSE_NS:
                self._stagger_until = max(self._stagger_until or 0.0,
                                          self.time_s + STAGGER_TIME_S)
        self._frame_impulse, self._speed, self._hit_by = {}, {}, {}
        if self.get_up is not None and not self.settings.stay_down:
            self.get_up.after_frame(self.time_s, frame, frame_dt)
        self._schedule()

    def knock_down(self, frame):
        """Go limp from now, as a hit above the threshold does (``frame``: the frame just
        stepped); a push that is no contact (Simulation.apply_impulse) knocks down this way."""
        self._limp_until = self.time_s + self.settings.limp_time_s
        self.fallen = True
        if self.get_up is not None:
            self.get_up.fell(frame)
        self._schedule()

    def _schedule(self):
        now, settings = self.time_s, self.settings
        strength, pin, support = 1.0, 1.0, 1.0
        if self._stagger_until is not None:
            if now < self._stagger_until:
                pin = STAGGER_PIN_FRACTION
            else:
                ramp = min(1.0, (now - self._stagger_until) / STAGGER_RECOVERY_S)
                pin = STAGGER_PIN_FRACTION + (1 - STAGGER_PIN_FRACTION) * ramp
                if ramp >= 1.0:
                    self._stagger_until = None
        getting_up = (self._limp_until is not None and self.get_up is not None
                      and not settings.stay_down and now >= self._limp_until)
        if getting_up:
            fractions = self.get_up.strengths(now, self._limp_until)
            if fractions is None:
                self._limp_until = None
            else:
                strength, pin, support = fractions
        elif self._limp_until is not None:
            if now < self._limp_until or settings.stay_down:
                strength, pin, support = settings.limp_fraction, 0.0, 0.0
            else:
                ramp = min(1.0, (now - self._limp_until) / max(settings.recovery_s, 1e-6))
                strength = settings.limp_fraction + (1 - settings.limp_fraction) * ramp
                pin = support = ramp
                if ramp >= 1.0:
                    self._limp_until = None
        if (strength, pin, support) != (self.strength, self.pin, self.support):
            self.strength, self.pin, self.support = strength, pin, support
            config = self.simulation.base_config
            self.simulation.apply_gains(config.with_values(
                kp=config.kp * strength, kd=config.kd * strength,
                max_torque_nm=config.max_torque_nm * strength,
                pin_strength=config.pin_strength * pin), keep_base=True,
                weight_support=config.pin_strength * support)
