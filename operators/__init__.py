"""Operators (``ragdoll.*``): the only Blender-side code that reports to the user."""

import bpy

from ..addon.ball.ops import RAGDOLL_OT_throw
from ..addon.load.ops import (RAGDOLL_OT_add_load, RAGDOLL_OT_bake_variants,
                              RAGDOLL_OT_cancel_variants)
from .bake import RAGDOLL_OT_bake, RAGDOLL_OT_bake_together, RAGDOLL_OT_cancel_bake
from .build import RAGDOLL_OT_create, RAGDOLL_OT_reset
from .export import RAGDOLL_OT_export_mjcf
from .live import RAGDOLL_OT_live

CLASSES = (RAGDOLL_OT_create, RAGDOLL_OT_live, RAGDOLL_OT_reset, RAGDOLL_OT_bake,
           RAGDOLL_OT_bake_together, RAGDOLL_OT_export_mjcf, RAGDOLL_OT_add_load,
           RAGDOLL_OT_throw, RAGDOLL_OT_bake_variants, RAGDOLL_OT_cancel_variants,
           RAGDOLL_OT_cancel_bake)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
