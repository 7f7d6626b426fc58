"""ragdoll.add_load: make a mesh object the load the armature carries."""

import bpy

from ..operator_base import RagdollOperatorMixin
from ...physics import RagdollError
from ...physics.load.hold import LOAD_SETTINGS_BY_NAME

MASS = LOAD_SETTINGS_BY_NAME["load_mass_kg"]
RUNNING = {}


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


class RAGDOLL_OT_bake_variants(RagdollOperatorMixin, bpy.types.Operator):
    """Bake one variant per load mass in background processes; each comes back as an NLA
    track of the physics rig (muted except the first). Esc cancels"""

    bl_idname = "ragdoll.bake_variants"
    bl_label = "Bake Variants"

    masses: bpy.props.StringProperty(name="Masses", description="Load masses in kg, e.g. 0,5,30 "
                                     "(default: the Load panel's Variant Masses)")

    def run(self, context, source):
        from .variants import VariantBake

        if source.name in RUNNING:
            raise RagdollError(f"Variants of '{source.name}' are already baking")
        masses = self.masses or source.active_ragdoll.load.variant_masses
        RUNNING[source.name] = self.bake = VariantBake(source, masses)
        self.source_name = source.name
        if bpy.app.background or context.window is None:
            return self.complete(context)  # no event loop: wait for it here
        self.timer = context.window_manager.event_timer_add(0.25, window=context.window)
        context.window_manager.progress_begin(0, self.bake.total)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        bake = self.bake
        if event.type == "ESC" or RUNNING.get(self.source_name) is not bake:
            bake.cancel()
            self.report({"WARNING"}, "Bake Variants cancelled")
            return self.end(context, {"CANCELLED"})
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(bake.done)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()
        if bake.poll() is None:
            return {"RUNNING_MODAL"}
        return self.end(context, self.complete(context))

    def complete(self, context):
        try:
            labels = self.bake.finish()
        except RagdollError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            RUNNING.pop(self.source_name, None)
        self.report({"INFO"}, f"Baked {len(labels)} variants of '{self.source_name}' as NLA "
                              f"tracks: {', '.join(labels)}")
        return {"FINISHED"}

    def end(self, context, result):
        RUNNING.pop(self.source_name, None)
        context.window_manager.event_timer_remove(self.timer)
        context.window_manager.progress_end()
        return result


class RAGDOLL_OT_cancel_variants(RagdollOperatorMixin, bpy.types.Operator):
    """Stop the variants baking in the background"""

    bl_idname = "ragdoll.cancel_variants"
    bl_label = "Cancel Variants"

    def run(self, context, source):
        bake = RUNNING.pop(source.name, None)
        if bake is None:
            raise RagdollError(f"No variants of '{source.name}' are baking")
        bake.cancel()
        return {"FINISHED"}
