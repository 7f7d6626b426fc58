"""Operators (``ragdoll.*``): the only Blender-side code that reports to the user."""

import bpy

from ..addon.feature_registry import blender_features
from .bake import RAGDOLL_OT_bake, RAGDOLL_OT_bake_together, RAGDOLL_OT_cancel_bake
from .build import RAGDOLL_OT_create, RAGDOLL_OT_reset
from .export import RAGDOLL_OT_export_mjcf
from .live import RAGDOLL_OT_live

CLASSES = (RAGDOLL_OT_create, RAGDOLL_OT_live, RAGDOLL_OT_reset, RAGDOLL_OT_bake,
           RAGDOLL_OT_bake_together, RAGDOLL_OT_export_mjcf, RAGDOLL_OT_cancel_bake) + tuple(
    # Each feature's own operators (addon/<feature>/ops.py), in the registry's order.
    cls for feature in blender_features() for cls in feature.classes
    if issubclass(cls, bpy.types.Operator))

register, unregister = bpy.utils.register_classes_factory(CLASSES)
