"""Settings on Blender objects: properties made from the physics settings tables, and their
reading (validated) and writing.

A setting's Blender property has the setting's name and lives on ``object.active_ragdoll``
(ragdoll settings) or on its feature's property group, named as the feature (``.load``,
``.ball``, ``.balance``, ...; addon/feature_registry.py). This module imports no other
Blender-side module, so any of them can read settings.
"""

import bpy

from ..physics.config import SETTINGS, RagdollConfig
from ..physics.setting_tables import ALL_SETTINGS, ALL_SETTINGS_BY_NAME, FEATURE_OF

# Blender (unit, subtype) of a setting's unit.
_BLENDER_UNITS = {"kg": ("MASS", "NONE"), "m": ("LENGTH", "NONE"), "m/s": ("VELOCITY", "NONE"),
                  "s": ("TIME_ABSOLUTE", "NONE"), "fraction": ("NONE", "FACTOR")}
AUTO_ROLE = "AUTO"
# Groups a file saved that are others now: the balance, get-up, drag and feet settings were one
# "world" group; each value moves to the group that has a property of its name.
MOVED_GROUPS = ("world",)


def setting_property(setting):
    """The Blender property of a Setting (soft limits only: a value typed or scripted outside
    the range reaches the validation and gets a clear error instead of being clamped)."""
    unit, subtype = _BLENDER_UNITS.get(setting.unit, ("NONE", "NONE"))
    description = (f"{setting.description} ({setting.unit})" if setting.unit
                   else setting.description)
    if setting.kind == "switch":
        return bpy.props.BoolProperty(name=setting.label, description=description,
                                      default=setting.default)
    if setting.kind == "choice":
        return bpy.props.EnumProperty(name=setting.label, description=description,
                                      items=setting.choices, default=setting.default)
    if setting.integer:
        return bpy.props.IntProperty(
            name=setting.label, description=description, default=int(setting.default),
            soft_min=int(setting.minimum), soft_max=int(setting.slider_maximum))
    return bpy.props.FloatProperty(
        name=setting.label, description=description, default=setting.default,
        soft_min=setting.minimum, soft_max=setting.slider_maximum, unit=unit, subtype=subtype)


def setting_properties(table):
    """{name: Blender property} of a settings table (a property group's annotations)."""
    return {setting.name: setting_property(setting) for setting in table}


def settings_group(obj, name):
    """The property group of armature ``obj`` that holds setting ``name``."""
    feature = FEATURE_OF[name]
    settings = obj.active_ragdoll
    return settings if feature == "ragdoll" else getattr(settings, feature)


def read_settings(obj, table):
    """{name: checked value} of a settings table on armature ``obj``.

    Raises:
        RagdollError: a value out of its setting's range, or not a finite number.
    """
    return {setting.name: setting.check(getattr(settings_group(obj, setting.name),
                                                setting.name)) for setting in table}


def all_settings(obj):
    """{name: value} of every setting of armature ``obj``, as stored (unchecked)."""
    return {setting.name: getattr(settings_group(obj, setting.name), setting.name)
            for setting in ALL_SETTINGS}


def write_setting(obj, name, value):
    """Store setting ``name`` on armature ``obj`` (checked first)."""
    value = ALL_SETTINGS_BY_NAME[name].check(value)
    setattr(settings_group(obj, name), name, value)


def rename_old_settings(objects, old_names):
    """Move values a file saved under old names onto the settings' names, and from old
    groups (MOVED_GROUPS) into the groups that hold them now, on the local armatures of
    ``objects``; returns how many were moved.

    Args:
        old_names: {group: {old name: name}} (each feature's BlenderFeature.old_names).
    """
    moved = 0
    for obj in objects:
        if obj.type != "ARMATURE" or obj.library is not None:
            continue
        settings = obj.active_ragdoll
        groups = [getattr(settings, prop.identifier) for prop in settings.bl_rna.properties
                  if prop.type == "POINTER" and prop.identifier not in MOVED_GROUPS]
        for old_group in MOVED_GROUPS:
            stored = settings.get(old_group)
            if stored is None:
                continue
            for name in stored.keys():
                group = next((group for group in groups if name in group.bl_rna.properties),
                             None)
                if group is not None:
                    setattr(group, name, stored[name])
                    moved += 1
            del settings[old_group]
        for group_name, names in old_names.items():
            group = getattr(obj.active_ragdoll, group_name)
            for old, new in names.items():
                if old in group.keys():
                    setattr(group, new, group[old])
                    del group[old]
                    moved += 1
    return moved


def config_from_object(obj):
    """RagdollConfig from an armature's settings and its bones' settings (validated)."""
    settings = obj.active_ragdoll
    values = {setting.name: float(getattr(settings, setting.name)) for setting in SETTINGS}
    gains, pins = {}, {}
    for pose_bone in obj.pose.bones:
        bone_settings = pose_bone.active_ragdoll
        if bone_settings.gain_multiplier != 1.0:
            gains[pose_bone.name] = float(bone_settings.gain_multiplier)
        if bone_settings.pin_weight > 0.0:
            pins[pose_bone.name] = float(bone_settings.pin_weight)
    return RagdollConfig(bone_gain=gains, bone_pin=pins, **values)


def role_overrides(obj):
    """{bone name: role} of the bones whose role the artist set (everything but Auto)."""
    return {pose_bone.name: pose_bone.active_ragdoll.role for pose_bone in obj.pose.bones
            if pose_bone.active_ragdoll.role != AUTO_ROLE}
