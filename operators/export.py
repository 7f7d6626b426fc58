"""ragdoll.export_mjcf: write the ragdoll's MuJoCo model as MJCF XML."""

import bpy
from bpy_extras.io_utils import ExportHelper

from ..addon.export import export_mjcf
from ..addon.operator_base import RagdollOperatorMixin


class RAGDOLL_OT_export_mjcf(RagdollOperatorMixin, bpy.types.Operator, ExportHelper):
    """Write the ragdoll's MuJoCo model as an MJCF XML file"""

    bl_idname = "ragdoll.export_mjcf"
    bl_label = "Export MJCF"
    bl_options = {"REGISTER"}

    filename_ext = ".xml"
    filter_glob: bpy.props.StringProperty(default="*.xml", options={"HIDDEN"})

    def run(self, context, source):
        path = export_mjcf([source], context.scene, bpy.path.abspath(self.filepath))
        self.report({"INFO"}, f"Wrote MuJoCo model of '{source.name}' to {path}")
        return {"FINISHED"}
