"""The Blender side of the feature registry (physics/feature_registry.py): one
``BlenderFeature`` per registered feature, in the registry's order.

A feature with a package ``addon/<name>/`` declares its ``FEATURE = BlenderFeature(...)``
there (its property group, how it is read into plain data, its physics features, its panel
and operators, what it keys after a bake and shows during live preview). A feature without
one (air drag, the wind) is made from its physics ``FeatureKind`` alone: a property group of
its settings table, a subpanel that draws them (panels/feature_panels.py), and its ``build``
given the settings read.

Each feature's group hangs on every armature as ``object.active_ragdoll.<name>``; its
settings are read and written through it (settings_io), and its features join each
armature's session in the registry's order.
"""

import functools
import importlib
import importlib.util
from dataclasses import dataclass

import bpy

from ..physics.feature_registry import feature_kinds
from .settings_io import read_settings, setting_properties, settings_group


@dataclass(frozen=True)
class BlenderFeature:
    """One feature's Blender side.

    Attributes:
        name: the feature's registry name (its group on ``object.active_ragdoll``).
        property_group: its bpy.types.PropertyGroup class.
        read: callable(source armature, session) -> its plain data (a spec, settings), read
            once per session (validated; errors name the setting).
        features: callable(that data, colliders) -> list of physics features
            (physics.features.Feature) for the session's character.
        classes: panels and operators to register, in order.
        settings: for a feature without a panel of its own, the table its generic subpanel
            draws (panels/feature_panels.py).
        signature: callable(source) -> what needs a new session when it changes (None:
            nothing does; settings_signature(table): its settings as stored).
        live_update: callable(session, source): apply changes without a new session, or None.
        key: callable(session, source, report, frames): key what the feature adds after a bake
            (a load's copy, the ball), popping raw arrays from the report; or None.
        show: callable(session, source): show it during live preview, or None.
        frame_inputs: callable(source) -> {name: value} of the feature's animated inputs at
            the frame being evaluated (the load's ``grab``), read every frame; or None.
        old_names: (old property name, setting name) pairs of values a file saved before
            each setting had one name (moved when the file loads).
        sweep_shorthands: (command-line flag, setting name) pairs: ``bake FLAG V1,V2,...``
            is ``--sweep SETTING=V1,V2,...`` (the load's ``--load-mass``).
        sheet_colours: callable(scene, source) -> ({object: RGBA} of the contact sheet's
            animation row, {object: RGBA} of its physics row): the feature's own objects (the
            load, its simulated copy, a thrown ball); or None.
    """

    name: str
    property_group: type
    read: object
    features: object
    classes: tuple = ()
    settings: tuple = ()
    signature: object = None
    live_update: object = None
    key: object = None
    show: object = None
    frame_inputs: object = None
    old_names: tuple = ()
    sweep_shorthands: tuple = ()
    sheet_colours: object = None


def settings_signature(table):
    """A signature: the values of ``table``'s settings on the armature, as stored."""
    def signature(source):
        return tuple(getattr(settings_group(source, setting.name), setting.name)
                     for setting in table)
    return signature


def _settings_only(kind):
    """The BlenderFeature of a FeatureKind that has no package: a group of its settings,
    drawn by a generic subpanel, and its features built from the values read."""
    title = kind.name.replace("_", " ").title().replace(" ", "")
    group = type(f"Ragdoll{title}Settings", (bpy.types.PropertyGroup,),
                 {"__annotations__": setting_properties(kind.settings),
                  "__doc__": f"{kind.name} settings (``object.active_ragdoll.{kind.name}``)."})
    return BlenderFeature(
        kind.name, group, read=lambda source, session: read_settings(source, kind.settings),
        features=lambda values, colliders: kind.build(values), settings=kind.settings,
        signature=settings_signature(kind.settings))


@functools.cache
def blender_features():
    """Every registered feature's BlenderFeature, in the registry's order. Cached: the
    registry does not change while the extension is loaded, and a live preview asks on
    every frame."""
    found = []
    for kind in feature_kinds():
        module = f"{__package__}.{kind.name}"
        if importlib.util.find_spec(module) is not None:
            found.append(importlib.import_module(module).FEATURE)
        else:
            found.append(_settings_only(kind))
    return tuple(found)


def frame_inputs(source):
    """{name: value} of every feature's animated inputs of ``source`` at the evaluated frame."""
    values = {}
    for feature in blender_features():
        if feature.frame_inputs is not None:
            values.update(feature.frame_inputs(source))
    return values


def feature_signatures(source):
    """Every feature's signature of ``source``: a live session is rebuilt when it changes."""
    return tuple((feature.name, feature.signature(source)) for feature in blender_features()
                 if feature.signature is not None)
