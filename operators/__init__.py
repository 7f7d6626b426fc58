"""Operators (``ragdoll.*``): the only Blender-side code that reports to the user."""

import bpy

from .bake import RAGDOLL_OT_bake, RAGDOLL_OT_bake_together, RAGDOLL_OT_cancel_bake
from .build import RAGDOLL_OT_create, RAGDOLL_OT_reset
from .export import RAGDOLL_OT_export_mjcf
from .live import RAGDOLL_OT_live

# The features' own operators register with their panels (addon/feature_registry.py).
CLASSES = (RAGDOLL_OT_create, RAGDOLL_OT_live, RAGDOLL_OT_reset, RAGDOLL_OT_bake,
           RAGDOLL_OT_bake_together, RAGDOLL_OT_export_mjcf, RAGDOLL_OT_cancel_bake)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
