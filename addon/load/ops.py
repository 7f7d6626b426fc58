"""ragdoll.add_load: make a mesh object the load the armature carries."""

import bpy

from ..operator_base import RagdollOperatorMixin
from ...physics import RagdollError
from ...physics.load import LOAD_SETTINGS_BY_NAME

MASS = LOAD_SETTINGS_BY_NAME["load_mass_kg"]


class RAGDOLL_OT_add_load(RagdollOperatorMixin, bpy.types.Operator):
    """Make a mesh the load the character carries (default: the selected mesh)"""

    bl_idname = "ragdoll.add_load"
    bl_label = "Add Load"
    bl_options = {"REGISTER", "UNDO"}

    load: bpy.props.StringProperty(name="Load", description="Name of the mesh object to carry")
    load_mass_kg: bpy.props.FloatProperty(name=MASS.label, default=MASS.default, min=MASS.minimum,
                                          unit="MASS", description=MASS.description)

    def run(self, context, source):
        if self.load:
            obj = bpy.data.objects.get(self.load)
            if obj is None:
                raise RagdollError(f"No object named '{self.load}' to carry")
        else:
            meshes = [o for o in context.selected_objects if o.type == "MESH"]
            if len(meshes) != 1:
                raise RagdollError("Select exactly one mesh to carry (with the armature), or "
                                   "name it in the operator's Load field")
            obj = meshes[0]
        if obj.type != "MESH":
            raise RagdollError(f"'{obj.name}' is a {obj.type.lower()}: a load must be a mesh")
        settings = source.active_ragdoll.load
        settings.object = obj
        settings.load_mass_kg = self.load_mass_kg
        self.report({"INFO"}, f"'{source.name}' carries '{obj.name}' ({self.load_mass_kg:g} "
                              "kg): key its Grab switch on at the frame the hands reach it")
        return {"FINISHED"}
