"""ragdoll.export_mjcf: write the ragdoll's MuJoCo model as MJCF XML."""

import os

import bpy
from bpy_extras.io_utils import ExportHelper

from ..addon.safe_output import OutputFiles
from ..addon.session import build_sessions, scene_fps
from ..physics import RagdollError
from .target import RagdollOperatorMixin


def export_mjcf(sources, scene, filepath):
    """Write the MuJoCo model of the armatures ``sources`` (one world) to ``filepath``;
    returns the path written."""
    xml = build_sessions(list(sources), scene_fps(scene))[0].ragdoll.to_xml()
    folder = os.path.dirname(os.path.abspath(filepath))
    if not os.path.isdir(folder):
        raise RagdollError(f"Cannot write '{filepath}': the folder '{folder}' does not exist")

    def write(path):
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(xml)
    with OutputFiles([filepath], "MJCF export") as files:
        files.write(filepath, write)
        files.commit()
    return filepath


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
