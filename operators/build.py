"""ragdoll.create and ragdoll.reset."""

import bpy

from ..addon import live
from ..addon.physics_rig import ensure_physics_rig
from ..addon.session import RagdollSession
from ..addon.operator_base import RagdollOperatorMixin


class RAGDOLL_OT_create(RagdollOperatorMixin, bpy.types.Operator):
    """Build (or rebuild) the physics rig and MuJoCo ragdoll of an armature"""

    bl_idname = "ragdoll.create"
    bl_label = "Build Ragdoll"
    bl_options = {"REGISTER", "UNDO"}

    def run(self, context, source):
        session = RagdollSession(source, context.scene)
        ensure_physics_rig(source)
        live.forget(source.name)
        layout = session.layout
        kind = "humanoid" if layout.humanoid else "generic (not recognised as humanoid)"
        message = (f"Ragdoll of '{source.name}': {len(layout.bones)} bodies of "
                   f"{len(session.bridge.names)} bones, {layout.masses_kg.sum():.1f} kg, {kind}, "
                   f"{session.ragdoll.substeps} physics steps per frame")
        source.active_ragdoll.status = message
        self.report({"INFO"}, message)
        return {"FINISHED"}


class RAGDOLL_OT_reset(RagdollOperatorMixin, bpy.types.Operator):
    """Put the live ragdoll back on the animation at the current frame"""

    bl_idname = "ragdoll.reset"
    bl_label = "Reset Ragdoll"
    bl_options = {"REGISTER", "UNDO"}

    def run(self, context, source):
        live.step_live(source, context.scene, context.evaluated_depsgraph_get(), reset=True)
        self.report({"INFO"}, f"Ragdoll of '{source.name}' reset to frame "
                              f"{context.scene.frame_current}")
        return {"FINISHED"}
