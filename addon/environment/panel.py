"""The Ragdoll Collider panel of a mesh."""

import bpy

from ..panel_base import RagdollPanelMixin


class VIEW3D_PT_ragdoll_collider(RagdollPanelMixin, bpy.types.Panel):
    bl_label = "Ragdoll Collider"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def draw(self, context):
        self.layout.prop(context.active_object, "ragdoll_collider")


CLASSES = (VIEW3D_PT_ragdoll_collider,)
