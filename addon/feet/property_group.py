"""Foot placement settings of an armature (``object.active_ragdoll.feet``): feet placed on
stairs and terrain (thesis 5.2); saved with the .blend."""

import bpy

from ...physics.feet import FEATURE
from ..settings_io import setting_properties


class RagdollFeetSettings(bpy.types.PropertyGroup):
    """Foot placement (settings: physics.feet)."""

    __annotations__ = setting_properties(FEATURE.settings)
