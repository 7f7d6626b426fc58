"""The crate prop on the Blender side: its settings on every armature, and its feature."""

import bpy
import numpy as np

from ...physics.crate import CRATE_SETTINGS, HALF_SIZE_M, CrateFeature
from ..props import Prop
from ..settings_io import read_settings, setting_properties


class RagdollCrateSettings(bpy.types.PropertyGroup):
    """``object.active_ragdoll.crate``: a crate in front of the character."""

    __annotations__ = setting_properties(CRATE_SETTINGS)
    __annotations__["enabled"] = bpy.props.BoolProperty(name="Crate", default=False)


def crate_features(source):
    """The crate in front of ``source``'s root at the current frame, if it is enabled."""
    if not source.active_ragdoll.crate.enabled:
        return []
    values = read_settings(source, CRATE_SETTINGS)
    root = source.matrix_world @ source.pose.bones[0].head
    forward = -np.array(source.matrix_world.col[1])[:3]
    position = np.array(root) + values["crate_distance_m"] * forward
    position[2] = HALF_SIZE_M
    return [CrateFeature(values["crate_mass_kg"], position)]


PROP = Prop("crate", RagdollCrateSettings, CRATE_SETTINGS, crate_features)
