"""A user-facing setting, declared once beside the feature that uses it.

The ragdoll (``physics.config.SETTINGS``) and each feature (its ``FeatureKind.settings``)
hold a table of ``Setting``: numbers, on/off switches (``switch``) and choices among names
(``choice``); ``physics.setting_tables`` lists them all, through the feature registry. From
that one declaration come the Blender property, its panel row, the command line's
``--set``, the validation, the report's ``settings`` and docs/SETTINGS.md.
"""

import math
from dataclasses import dataclass

from .errors import RagdollError


@dataclass(frozen=True)
class Setting:
    """One numeric setting.

    Attributes:
        name: the one name of the setting: Blender property, ``--set`` key, report key.
        default: its default value, in ``unit``.
        minimum, maximum: the range a value must lie in (validated, never clamped).
        unit: unit of the value ("" for a plain number).
        label: the panel row's text.
        description: what it does (the property's tooltip).
        source: where the default comes from (a measurement, a paper, a sample scene).
        soft_maximum: top of the slider (default: ``maximum``).
        above_minimum: the value must be above ``minimum``, not equal to it.
        integer: the value is a whole number.
        kind: "number", "switch" (on/off: a bool) or "choice" (one of ``choices``' names).
        choices: for a choice, its (name, label, description) items.
    """

    name: str
    default: float
    minimum: float
    maximum: float
    unit: str
    label: str
    description: str
    source: str = ""
    soft_maximum: float = None
    above_minimum: bool = False
    integer: bool = False
    kind: str = "number"
    choices: tuple = ()

    @property
    def slider_maximum(self):
        """Top of the slider: ``soft_maximum``, else ``maximum``."""
        return self.maximum if self.soft_maximum is None else self.soft_maximum

    def check(self, value):
        """``value`` as a float (int for an integer setting, bool for a switch, str for a
        choice); RagdollError unless it is a finite number in range, an on/off value or one
        of the choices."""
        if self.kind == "switch":
            if value in (True, False):
                return bool(value)
            raise RagdollError(f"Setting '{self.name}' is {value!r}: it must be on or off "
                               "(1 or 0)")
        if self.kind == "choice":
            names = [name for name, _, _ in self.choices]
            if value in names:
                return value
            raise RagdollError(f"Setting '{self.name}' is {value!r}: it must be one of "
                               f"{', '.join(names)}")
        if (not isinstance(value, (int, float)) or isinstance(value, bool)
                or not math.isfinite(value)):
            raise RagdollError(f"Setting '{self.name}' is {value!r}: it must be a finite number")
        unit = f" {self.unit}" if self.unit else ""
        if self.integer and value != int(value):
            raise RagdollError(f"Setting '{self.name}' is {value:g}: it must be a whole number")
        low_ok = value > self.minimum if self.above_minimum else value >= self.minimum
        if not (low_ok and value <= self.maximum):
            low = "above" if self.above_minimum else "between"
            raise RagdollError(
                f"Setting '{self.name}' is {value:g}{unit}: it must be {low} "
                f"{self.minimum:g}" + (f" and at most {self.maximum:g}" if self.above_minimum
                                       else f" and {self.maximum:g}"))
        return int(value) if self.integer else float(value)

    def parse(self, text):
        """The checked value of a command line's ``VALUE`` text."""
        if self.kind == "switch":
            value = _SWITCH_WORDS.get(text.strip().lower(), text)
            return self.check(value)
        if self.kind == "choice":
            return self.check(text.strip())
        try:
            value = float(text)
        except ValueError:
            raise RagdollError(f"Setting '{self.name}' got '{text}': it must be a number") \
                from None
        return self.check(value)


# What ``--set NAME=TEXT`` may say for a switch.
_SWITCH_WORDS = {"1": True, "on": True, "true": True, "yes": True,
                 "0": False, "off": False, "false": False, "no": False}


def switch(name, default, label, description, source=""):
    """An on/off Setting (a bool; ``--set NAME=1`` or ``0``, ``on`` or ``off``)."""
    return Setting(name, bool(default), 0.0, 1.0, "", label, description, source,
                   kind="switch")


def choice(name, default, choices, label, description, source=""):
    """A Setting that is one of ``choices`` ((name, label, description) items) by name."""
    return Setting(name, default, 0.0, 0.0, "", label, description, source, kind="choice",
                   choices=tuple(choices))


def by_name(settings):
    """{name: Setting} of a table."""
    return {setting.name: setting for setting in settings}
