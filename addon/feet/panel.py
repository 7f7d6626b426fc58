"""The Feet subpanel: foot placement on stairs and terrain."""

import bpy

from ...physics.feet.foot_placement import FOOT_SETTINGS
from ..operator_base import active_source
from ..panel_base import RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_feet(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Feet"

    def draw(self, context):
        layout = self.settings_layout()
        feet = active_source(context).active_ragdoll.feet
        column = layout.column(heading="Feet")
        column.prop(feet, "foot_placement")
        sub = column.column()
        sub.active = feet.foot_placement
        draw_settings(sub, feet, FOOT_SETTINGS)
