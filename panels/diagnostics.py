"""Sidebar > Ragdoll > Diagnostics: the last bake's summary and its worst-tracking bones."""

import json

import bpy

from ..addon.diagnostics import worst_bones
from ..addon.modal_bake import running as running_bake
from ..addon.operator_base import active_source
from .sidebar import RagdollSubpanelMixin


class VIEW3D_PT_active_ragdoll_diagnostics(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Diagnostics"

    def draw(self, context):
        layout = self.layout
        source = active_source(context)
        settings = source.active_ragdoll_diagnostics
        column = layout.column()
        column.enabled = running_bake() is None
        column.use_property_split = True
        column.prop(settings, "per_bone")
        column.prop(settings, "highlight_count")
        if not source.active_ragdoll.last_report:
            layout.label(text="Bake to see the curves and worst bones", icon="INFO")
            return
        report = json.loads(source.active_ragdoll.last_report)
        tracking, bones = report["tracking"], report.get("bones", {})
        box = layout.box().column(align=True)
        box.label(text=f"{report['frames']} frames in {report['timing_s']['total']:.2f} s")
        box.label(text=f"Joint error mean {tracking['mean_joint_error_rad']:.3f}, "
                       f"max {tracking['max_joint_error_rad']:.3f} rad")
        box.label(text=f"Fell at frame {report['fall_frame']}" if report["fell"]
                  else "Did not fall", icon="ERROR" if report["fell"] else "CHECKMARK")
        highlighted = report.get("diagnostics", {}).get("highlighted_bones", [])
        worst = worst_bones(bones, max(1, len(highlighted)))
        if worst:
            box.label(text=f"Worst bone: {worst[0]}", icon="BONE_DATA")
            for name in worst:
                row = box.row()
                row.label(text=name, icon="COLORSET_01_VEC" if name in highlighted else "BLANK1")
                row.label(text=f"{bones[name]['mean_error_rad']:.3f} rad, "
                               f"{bones[name]['mean_torque_nm']:.0f} N·m")
        box.label(text="Curves: custom properties of the physics rig", icon="GRAPH")


CLASSES = (VIEW3D_PT_active_ragdoll_diagnostics,)
