"""Props: features added in a package of their own, found and hooked in without editing a list.

A package ``addon/<name>/`` whose ``__init__.py`` defines ``PROP = Prop(...)`` is a prop:

- its property group is registered and set on every armature as ``object.active_ragdoll.<name>``;
- its settings table, which its physics module declares as ``PROP_SETTINGS = ("<name>", table)``
  (found by physics.setting_tables), gets Blender properties, panel rows (``draw_settings``),
  ``--set``, validation, the report's ``settings`` and the docs table like every built-in one;
- ``features(source)`` gives the physics features (physics.features.Feature) each
  armature's session runs after the built-in ones; the session is rebuilt when its settings
  change;
- ``classes`` (a panel, operators) are registered with it.

docs/DESIGN.md, "How to add a prop", walks through one.
"""

import functools
import importlib
import pkgutil
from dataclasses import dataclass

from .settings_io import settings_group


@dataclass(frozen=True)
class Prop:
    """One prop's Blender side.

    Attributes:
        name: the prop's name: its package, its group on ``object.active_ragdoll`` and the
            feature name of its settings table.
        property_group: its bpy.types.PropertyGroup class.
        settings: its settings table (physics.settings.Setting, from its physics module).
        features: callable(source armature) -> list of physics features (read its settings
            with settings_io.read_settings: validated, errors name the setting).
        classes: more classes to register (panels, operators), in order.
    """

    name: str
    property_group: type
    settings: tuple
    features: object
    classes: tuple = ()


@functools.cache
def props():
    """Every Prop of the extension's packages, by package name. Cached: the packages do
    not change while the extension is loaded, and scanning them took 0.8 ms, on every frame
    of a live preview (prop_signature)."""
    found = []
    package = importlib.import_module(__package__)
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda info: info.name):
        if not info.ispkg:
            continue
        module = importlib.import_module(f"{__package__}.{info.name}")
        prop = getattr(module, "PROP", None)
        if prop is not None:
            found.append(prop)
    return tuple(found)


def prop_features(source):
    """The physics features of every prop for armature ``source``."""
    return [feature for prop in props() for feature in prop.features(source)]


def prop_signature(source):
    """The props' settings of ``source`` as stored: a live session is rebuilt when it changes."""
    return tuple((prop.name, tuple(getattr(settings_group(source, setting.name), setting.name)
                                   for setting in prop.settings)) for prop in props())
