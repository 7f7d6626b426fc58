"""Settings on Blender objects: properties made from the physics settings tables, and their
reading (validated) and writing.

A setting's Blender property has the setting's name and lives on ``object.active_ragdoll``
(ragdoll settings) or on the feature's property group (``.load``, ``.ball``, ``.world``).
This module imports no other Blender-side module, so any of them can read settings.
"""

import bpy

from ..physics.config import SETTINGS, RagdollConfig
from ..physics.setting_tables import ALL_SETTINGS, ALL_SETTINGS_BY_NAME, FEATURE_OF

# Blender (unit, subtype) of a setting's unit.
_BLENDER_UNITS = {"kg": ("MASS", "NONE"), "m": ("LENGTH", "NONE"), "m/s": ("VELOCITY", "NONE"),
                  "s": ("TIME_ABSOLUTE", "NONE"), "fraction": ("NONE", "FACTOR")}
# The property group of ``object.active_ragdoll`` that holds a feature's settings ("": itself);
# a prop's (addon/props.py) is named as its feature.
GROUP_OF_FEATURE = {"ragdoll": "", "load": "load", "ball": "ball", "balance": "world",
                    "get_up": "world", "drag": "world", "feet": "world"}
AUTO_ROLE = "AUTO"
# Settings a file saved under their group's old names, before each setting had one name:
# {group: {old name: name}}.
OLD_NAMES = {
    "load": {"mass_kg": "load_mass_kg", "break_force_n": "load_break_force_n",
             "grab_distance_m": "load_grab_distance_m"},
    "ball": {"mass_kg": "ball_mass_kg", "radius_m": "ball_radius_m", "speed_ms": "ball_speed_ms",
             "launch_frame": "ball_launch_frame", "distance_m": "ball_distance_m"},
}


def setting_property(setting):
    """The Blender property of a Setting (soft limits only: a value typed or scripted outside
    the range reaches the validation and gets a clear error instead of being clamped)."""
    unit, subtype = _BLENDER_UNITS.get(setting.unit, ("NONE", "NONE"))
    description = (f"{setting.description} ({setting.unit})" if setting.unit
                   else setting.description)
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
    group = GROUP_OF_FEATURE.get(feature, feature)  # a prop's group has its feature's name
    settings = obj.active_ragdoll
    return getattr(settings, group) if group else settings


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


def rename_old_settings(objects):
    """Move values a file saved under old names (OLD_NAMES) onto the settings' names, on the
    local armatures of ``objects``; returns how many were moved."""
    moved = 0
    for obj in objects:
        if obj.type != "ARMATURE" or obj.library is not None:
            continue
        for group_name, names in OLD_NAMES.items():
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
