"""Every feature's settings table, from the feature registry, and the docs table generated
from them (docs/SETTINGS.md)."""

from .config import SETTINGS
from .feature_registry import feature_kinds
from .settings import by_name

# (feature, its table), the ragdoll's own first, then the registry's order: the order of
# the panels and the docs.
FEATURE_SETTINGS = (("ragdoll", SETTINGS),) + tuple(
    (kind.name, kind.settings) for kind in feature_kinds() if kind.settings)
ALL_SETTINGS = tuple(setting for _, table in FEATURE_SETTINGS for setting in table)
ALL_SETTINGS_BY_NAME = by_name(ALL_SETTINGS)
FEATURE_OF = {setting.name: feature for feature, table in FEATURE_SETTINGS for setting in table}


def _row(s):
    """One SETTINGS.md row of Setting ``s``."""
    if s.kind == "switch":
        default, allowed = ("on" if s.default else "off"), "on, off"
    elif s.kind == "choice":
        default, allowed = f"`{s.default}`", ", ".join(f"`{name}`" for name, _, _ in s.choices)
    else:
        low = "(" if s.above_minimum else "["
        default, allowed = f"{s.default:g}", f"{low}{s.minimum:g}, {s.maximum:g}]"
    return (f"| `{s.name}` | {default} | {allowed} | {s.unit or '-'} | {s.label} "
            f"| {s.description} | {s.source} |")


def settings_markdown():
    """The text of docs/SETTINGS.md: one table row per setting, grouped by feature."""
    lines = ["# Settings", "",
             "Generated from the settings tables in physics/ by `make docs` "
             "(tests/test_settings.py checks it is current). Every name is the Blender "
             "property, the `--set` key and the report's `settings` key; a switch is set "
             "with `--set NAME=1` or `0`, a choice by its name.", ""]
    for feature, table in FEATURE_SETTINGS:
        lines += [f"## {feature}", "",
                  "| name | default | range | unit | label | description | source of the default |",
                  "|---|---|---|---|---|---|---|"]
        lines += [_row(s) for s in table]
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
