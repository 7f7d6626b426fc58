"""The Load subpanel: the carried object, its settings and the Add Load button."""

import bpy

from ..operator_base import active_source
from ...physics.load import LOAD_SETTINGS
from ..panel_base import RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_load(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Load"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        source = active_source(context)
        settings = source.active_ragdoll.load
        layout.operator("ragdoll.add_load", icon="ADD").armature = source.name
        layout.prop(settings, "object")
        column = layout.column()
        column.active = settings.object is not None
        draw_settings(column, settings, LOAD_SETTINGS)
        column.prop(settings, "grab")
        column.prop(settings, "use_box")
        column.prop(settings, "posture")


CLASSES = (VIEW3D_PT_active_ragdoll_load,)
