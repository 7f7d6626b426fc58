"""ragdoll.live: toggle the live preview of an armature."""

import bpy

from ..addon import live
from ..addon.operator_base import RagdollOperatorMixin


class RAGDOLL_OT_live(RagdollOperatorMixin, bpy.types.Operator):
    """Simulate the ragdoll while the timeline plays (toggle)"""

    bl_idname = "ragdoll.live"
    bl_label = "Live Preview"
    bl_options = {"REGISTER", "UNDO"}

    def run(self, context, source):
        settings = source.active_ragdoll
        if settings.live:
            settings.live = False
            live.refresh_live_set()
            self.report({"INFO"}, f"Live preview of '{source.name}' off")
        else:
            live.start(source, context.scene)
            self.report({"INFO"}, f"Live preview of '{source.name}' on: play the timeline")
        return {"FINISHED"}
