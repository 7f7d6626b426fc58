"""Every feature's settings table, and the docs table generated from them (docs/SETTINGS.md)."""

from .balance import BALANCE_SETTINGS
from .config import SETTINGS
from .foot_placement import FOOT_SETTINGS
from .get_up import GET_UP_SETTINGS
from .load import LOAD_SETTINGS
from .model_builder import DRAG_SETTINGS
from .projectile import BALL_SETTINGS
from .settings import by_name


def _prop_tables():
    """(feature, table) of every physics module that declares ``PROP_SETTINGS = (feature,
    table)``: a prop added in a module of its own (addon/props.py) joins the panels,
    ``--set``, the report and the docs without a line here."""
    import importlib
    import pkgutil

    package = importlib.import_module(__package__)
    found = []
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda info: info.name):
        entry = getattr(importlib.import_module(f"{__package__}.{info.name}"), "PROP_SETTINGS",
                        None)
        if entry is not None:
            found.append(entry)
    return tuple(found)


# (feature, its table), in the order of the panels and the docs.
FEATURE_SETTINGS = (
    ("ragdoll", SETTINGS),
    ("load", LOAD_SETTINGS),
    ("balance", BALANCE_SETTINGS),
    ("get_up", GET_UP_SETTINGS),
    ("drag", DRAG_SETTINGS),
    ("feet", FOOT_SETTINGS),
    ("ball", BALL_SETTINGS),
) + _prop_tables()
ALL_SETTINGS = tuple(setting for _, table in FEATURE_SETTINGS for setting in table)
ALL_SETTINGS_BY_NAME = by_name(ALL_SETTINGS)
FEATURE_OF = {setting.name: feature for feature, table in FEATURE_SETTINGS for setting in table}


def settings_markdown():
    """The text of docs/SETTINGS.md: one table row per setting, grouped by feature."""
    lines = ["# Settings", "",
             "Generated from the settings tables in physics/ by `make docs` "
             "(tests/test_settings.py checks it is current). Every name is the Blender "
             "property, the `--set` key and the report's `settings` key.", ""]
    for feature, table in FEATURE_SETTINGS:
        lines += [f"## {feature}", "",
                  "| name | default | range | unit | label | description | source of the default |",
                  "|---|---|---|---|---|---|---|"]
        for s in table:
            low = "(" if s.above_minimum else "["
            lines.append(f"| `{s.name}` | {s.default:g} | {low}{s.minimum:g}, {s.maximum:g}] "
                         f"| {s.unit or '-'} | {s.label} | {s.description} | {s.source} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
