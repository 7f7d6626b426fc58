"""ragdoll.bake: simulate the frame range and key the physics rig."""

import bpy

from ..addon.bake import bake, bake_together
from ..addon.physics_rig import ragdoll_sources, source_of
from ..addon.report_json import strict_json
from ..addon.summary import summary_line
from ..physics import RagdollError
from ..addon.operator_base import RagdollOperatorMixin


class RAGDOLL_OT_bake(RagdollOperatorMixin, bpy.types.Operator):
    """Simulate the frame range and key the result on a new action of the physics rig"""

    bl_idname = "ragdoll.bake"
    bl_label = "Bake Ragdoll"
    bl_options = {"REGISTER", "UNDO"}

    frame_start: bpy.props.IntProperty(
        name="Start", description="First frame (0 with End 0: the scene's or custom range)",
        default=0)
    frame_end: bpy.props.IntProperty(name="End", description="Last frame", default=0)

    def run(self, context, source):
        window_manager = context.window_manager
        use_given = not (self.frame_start == 0 and self.frame_end == 0)
        window_manager.progress_begin(0, 100)
        try:
            report = bake(source, context.scene,
                          self.frame_start if use_given else None,
                          self.frame_end if use_given else None,
                          progress=lambda fraction, text: window_manager.progress_update(
                              int(fraction * 100)))
        finally:
            window_manager.progress_end()
        show_report(self, source, report)
        return {"FINISHED"}


def show_report(operator, source, report):
    """Keep a bake's report on its armature (Diagnostics panel) and tell the user."""
    compact = {key: value for key, value in report.items()
               if key not in ("tracking", "per_frame")}
    compact["tracking"] = {k: v for k, v in report["tracking"].items()
                           if not isinstance(v, list)}
    source.active_ragdoll.last_report = strict_json(compact)
    line = summary_line(report)
    source.active_ragdoll.status = line
    troubled = report["fell"] or report.get("diverged") or report["warnings"]
    operator.report({"WARNING"} if troubled else {"INFO"}, line)


def selected_sources(context):
    """The animated armatures of the selected objects (a physics rig stands for its source)."""
    sources = []
    for obj in context.selected_objects:
        source = source_of(obj)
        if source is not None and source.type == "ARMATURE" and source not in sources:
            sources.append(source)
    return sources


class RAGDOLL_OT_bake_together(bpy.types.Operator):
    """Simulate several armatures in one world, where they collide, and key each physics rig"""

    bl_idname = "ragdoll.bake_together"
    bl_label = "Bake Together"
    bl_options = {"REGISTER", "UNDO"}

    scope: bpy.props.EnumProperty(
        name="Armatures",
        items=[("SELECTED", "Selected", "The selected armatures (or their physics rigs)"),
               ("ALL", "All", "Every armature of the scene")],
        default="SELECTED")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        sources = (selected_sources(context) if self.scope == "SELECTED"
                   else ragdoll_sources(context.scene))
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            if not sources:
                raise RagdollError("No armature to bake together: select armatures, or bake "
                                   "all of the scene's")
            reports = bake_together(sources, context.scene, progress=lambda fraction, text:
                                    window_manager.progress_update(int(fraction * 100)))
        except RagdollError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()
        for source, report in zip(sources, reports):
            show_report(self, source, report)
        return {"FINISHED"}
