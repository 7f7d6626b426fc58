"""The Load subpanel: the carried object, its settings and the Add Load button."""

import bpy

from ..operator_base import active_source
from ...physics.load import FEATURE
from ..panel_base import RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_load(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Load"

    def draw(self, context):
        layout = self.settings_layout()
        source = active_source(context)
        settings = source.active_ragdoll.load
        layout.operator("ragdoll.add_load", icon="ADD").armature = source.name
        layout.prop(settings, "object")
        column = layout.column()
        column.active = settings.object is not None
        draw_settings(column, settings, FEATURE.settings)
        column.prop(settings, "grab")
        self.draw_variants(layout, source, settings)

    def draw_variants(self, layout, source, settings):
        from .ops import RUNNING

        column = layout.column()
        column.active = settings.object is not None
        column.prop(settings, "variant_masses")
        bake = RUNNING.get(source.name)
        if bake is None:
            column.operator("ragdoll.bake_variants", icon="NLA").armature = source.name
            return
        row = column.row()
        row.progress(factor=bake.done / bake.total, type="BAR",
                     text=f"{bake.done}/{bake.total} variants")
        row.operator("ragdoll.cancel_variants", text="", icon="CANCEL").armature = source.name


CLASSES = (VIEW3D_PT_active_ragdoll_load,)
