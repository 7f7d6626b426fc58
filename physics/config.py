"""Ragdoll settings: one table of names, defaults, ranges and units, and their validation.

The Blender property group, the panel and the command line's ``--set`` all read ``SETTINGS``
(see physics.settings), so a setting is declared once. Gains are per kilogram of body the
joint moves, so that one number gives a hand and a hip the same responsiveness (PuppetMaster
and the thesis scale muscle strength by segment mass the same way).
"""

import math
from dataclasses import field, make_dataclass, replace

from .errors import RagdollError
from .settings import Setting, by_name

WALK_TUNED = "tuned on the sample walk (sample_scenes/walk.blend)"
# Defaults were tuned on the sample walk (sample_scenes/walk.blend) so it tracks with a mean
# joint error well under 0.05 rad while a push still visibly displaces it.
SETTINGS = (
    Setting("total_mass_kg", 70.0, 1.0, 1000.0, "kg", "Total Mass",
            "Mass of the whole character, split over bones by anthropometric fractions",
            source="an adult's mass; split by de Leva's segment fractions "
                   "(physics/anthropometry.py)"),
    Setting("kp", 800.0, 0.0, 1e5, "N*m/rad/kg", "Stiffness (kp)",
            "Joint spring toward the animated pose, per kg of body the joint moves",
            source=WALK_TUNED),
    Setting("kd", 12.0, 0.0, 1e4, "N*m*s/rad/kg", "Damping (kd)",
            "Joint damping of the velocity error, per kg of body the joint moves",
            source=WALK_TUNED),
    Setting("max_torque_nm", 400.0, 0.0, 1e6, "N*m", "Max Torque",
            "Torque limit of the strongest joint (hip, knee, lower back); the other joints "
            "get a share in proportion to human joint strength",
            source=WALK_TUNED),
    Setting("pin_strength", 1.0, 0.0, 100.0, "", "Pin Strength",
            "Strength of the force and torque that pull the root toward the animation "
            "(1 = default, 0 = free ragdoll)",
            source=WALK_TUNED),
    Setting("assist", 0.1, 0.0, 1.0, "fraction", "Assist",
            "Share of the body's weight and of the pull toward the animated position that "
            "the root pin applies from outside; the stance legs carry the rest (1 = all by "
            "the pin, as before the legs carried the body)",
            source="the samples: at 0.1 the walk's ground carries 97% of the weight (39% "
                   "at 1) with the pin's force at 9% of it (docs/DESIGN.md)"),
    Setting("turn_assist", 1.0, 0.0, 1.0, "fraction", "Turn Assist",
            "Share of the servo that keeps the pelvis's orientation that the root pin "
            "applies from outside (at least the assist); the stance legs make the rest",
            source="the lift sample: with the legs turning the pelvis (0.1) a 30 kg box "
                   "tipped the trunk forward and the carrier fell (docs/DESIGN.md)"),
    Setting("leg_pull", 1.0, 0.0, 1.0, "fraction", "Leg Pull",
            "Share of the pull toward the animated path that the stance feet make through "
            "friction (joint torques, no outside force) once the body falls more than 2 cm "
            "behind its animation; keeps motion capture on its path",
            source="the motion-capture corpus (docs/CORPUS.md): at 1 the walks' pelvis error "
                   "falls from 12-25 cm to 4-17 cm; gated by the lag, the samples, which keep "
                   "up, keep their figures (physics.support)"),
    Setting("physics_hz", 600.0, 60.0, 10000.0, "Hz", "Physics Rate",
            "Requested physics steps per second; rounded so whole steps fill each frame",
            source=WALK_TUNED),
)
SETTINGS_BY_NAME = by_name(SETTINGS)

# Root pin at pin_strength 1: a critically damped spring of this natural frequency on the
# whole body mass (linear) and the whole body's inertia about the root (angular). Clamped at
# this many body weights of force, and at the torque of this many radians of error.
PIN_FREQUENCY_HZ = 2.5
PIN_DAMPING_RATIO = 1.0
PIN_MAX_FORCE_BODY_WEIGHTS = 2.0
PIN_MAX_TORQUE_ERROR_RAD = 0.5
# Share of the body's weight the root pin carries as a constant upward force (the thesis'
# root balance holds the body up the same way). Without it the pin sags ~2 cm under the
# weight, the legs no longer fit between pelvis and floor, and the feet land short.
PIN_WEIGHT_SUPPORT = 0.5
# Joint damping is capped at this many times the joint's smallest effective inertia per
# physics step (see Simulation.damping_limit). The default kd asks up to ~990 of it (the sample
# humanoid's shins at 60 Hz, capped there), 80 at the default 600 Hz. At 1000 the walk at the
# highest kd (10000) hopped 17-27 cm off the ground (the ground kicked the damped legs away);
# at 500, 9 cm; at 250, 4 cm but more bakes at low physics rates capped.
MAX_DAMPING_STEP_RATIO = 500.0
# Least damping ratio of a joint servo, against the smallest inertia the joint moves: an
# undamped spring (kd 0 with kp above 0) on the toes and hands diverges within a second at
# 600 Hz (measured on the sample walk, kd 0: ratio 0.05 and 0.1 still diverge, 0.2 holds).
# The defaults give every joint 1.5-13, so the floor only acts on very low kd.
MIN_DAMPING_RATIO = 0.3
# Bones shorter than this are not simulated (they copy the target).
MIN_BONE_LENGTH_M = 0.02
GRAVITY_MS2 = 9.81
# Density of still air at sea level and 20 C (kg/m^3): drag_coefficient 1.
AIR_DENSITY_KG_M3 = 1.2


class _ConfigMethods:
    """RagdollConfig's validation and copies (its fields come from SETTINGS)."""

    def __post_init__(self):
        for setting in SETTINGS:
            check_setting(setting.name, getattr(self, setting.name))
        for kind, table in (("gain multiplier", self.bone_gain), ("pin weight", self.bone_pin)):
            for bone, value in table.items():
                if not _is_number(value) or value < 0.0:
                    raise RagdollError(
                        f"Bone '{bone}' has {kind} {value!r}: it must be a number >= 0")

    def with_values(self, **values):
        """A copy with some settings replaced (validated)."""
        return replace(self, **values)

    def structure_key(self):
        """Settings that change the MuJoCo model itself (a change needs a rebuild)."""
        return (self.total_mass_kg, self.physics_hz,
                tuple(sorted(name for name, weight in self.bone_pin.items() if weight > 0)))


# A frozen dataclass: one float field per row of SETTINGS (its default the row's), so a setting
# is declared once.
RagdollConfig = make_dataclass(
    "RagdollConfig",
    [(setting.name, float, field(default=setting.default)) for setting in SETTINGS]
    + [("bone_gain", dict, field(default_factory=dict)),
       ("bone_pin", dict, field(default_factory=dict))],
    bases=(_ConfigMethods,), frozen=True,
    namespace={"__module__": __name__,
               "__doc__": """Validated settings for building and controlling one ragdoll.

    One field per setting of SETTINGS (``kp``, ``assist``, ...). ``bone_gain`` maps bone names
    to a multiplier of kp, kd and max torque for that bone's joint. ``bone_pin`` maps bone
    names to a pin weight: a force pulling that bone's centre of mass toward the animation,
    in the same units as the root pin (default: root only).
    """})


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_setting(name, value):
    """Raise RagdollError unless ``value`` is a finite number in the setting's range."""
    setting = SETTINGS_BY_NAME.get(name)
    if setting is None:
        known = ", ".join(s.name for s in SETTINGS)
        raise RagdollError(f"Unknown setting '{name}'; known settings: {known}")
    return setting.check(value)


def parse_setting(name, text):
    """Parse a ``KEY=VALUE`` value from the command line into a checked float."""
    if name not in SETTINGS_BY_NAME:
        check_setting(name, 0.0)
    return SETTINGS_BY_NAME[name].parse(text)
