"""ragdoll.bake: simulate the frame range and key the physics rig."""

import bpy

from ..addon import modal_bake
from ..addon.bake import bake, bake_together
from ..addon.physics_rig import ragdoll_sources, source_of
from ..addon.report_json import strict_json
from ..addon.summary import summary_line
from ..physics import RagdollError
from ..addon.operator_base import RagdollOperatorMixin, resolve_armature


class ModalBakeMixin:
    """From the UI (``invoke``) the bake runs as a modal operator: timer ticks drive an
    addon.modal_bake.ModalBake, the panel and the status bar show its progress, Esc or the
    panel's Cancel stops it. In background mode, or called with ``execute`` (scripts), it
    bakes at once. The operator gives ``bake_inputs(context)`` -> (sources, frame_start,
    frame_end) and ``show_reports(sources, reports)``."""

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            sources, frame_start, frame_end = self.bake_inputs(context)
            self.bake = modal_bake.start(sources, context.scene, frame_start, frame_end)
        except RagdollError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.sources = sources
        window_manager = context.window_manager
        self.timer = window_manager.event_timer_add(modal_bake.TICK_INTERVAL_S,
                                                    window=context.window)
        window_manager.progress_begin(0, 100)
        window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        bake = self.bake
        if event.type == "ESC" and event.value == "PRESS":
            bake.cancel()
            handled = {"RUNNING_MODAL"}
        elif event.type == "TIMER":
            bake.tick()
            handled = {"PASS_THROUGH"}  # other operators' timers go on
        elif event.type in {"Z", "S"} and (event.ctrl or event.oskey):
            if event.value == "PRESS":  # an undo or a save would cancel the bake
                self.report({"INFO"}, "Wait for the bake to end (or cancel it with Esc)")
            return {"RUNNING_MODAL"}
        else:
            return {"PASS_THROUGH"}
        if bake.finished:
            return self.end(context)
        context.window_manager.progress_update(int(bake.fraction * 100))
        _show_status(context, f"Baking {', '.join(bake.source_names)}: {bake.status_text()}"
                              " (Esc cancels)")
        _redraw(context)
        return handled

    def cancel(self, context):
        """Blender ends the operator (a file load, closing the window): end the bake."""
        self.bake.cancel()
        self.end(context)

    def end(self, context):
        window_manager = context.window_manager
        window_manager.event_timer_remove(self.timer)
        window_manager.progress_end()
        _show_status(context, None)
        _redraw(context)
        bake = self.bake
        if bake.cancelled:
            self.report({"WARNING"}, "Bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if isinstance(bake.error, RagdollError):
            self.report({"ERROR"}, str(bake.error))
            return {"CANCELLED"}
        if bake.error is not None:
            raise bake.error
        self.show_reports(self.sources, bake.reports)
        return {"FINISHED"}

    def show_reports(self, sources, reports):
        for source, report in zip(sources, reports):
            show_report(self, source, report)


def _show_status(context, text):
    """Show ``text`` in the status bar (None: Blender's own hints again)."""
    if context.workspace is not None:
        context.workspace.status_text_set(text)


def _redraw(context):
    """Redraw the 3D Viewports (the panel's progress) and the status bar."""
    for area in context.screen.areas if context.screen else ():
        if area.type in {"VIEW_3D", "STATUSBAR"}:
            area.tag_redraw()


class RAGDOLL_OT_bake(ModalBakeMixin, RagdollOperatorMixin, bpy.types.Operator):
    """Simulate the frame range and key the result on a new action of the physics rig"""

    bl_idname = "ragdoll.bake"
    bl_label = "Bake Ragdoll"
    bl_options = {"REGISTER", "UNDO"}

    frame_start: bpy.props.IntProperty(
        name="Start", description="First frame (0 with End 0: the scene's or custom range)",
        default=0)
    frame_end: bpy.props.IntProperty(name="End", description="Last frame", default=0)

    def frames_given(self):
        """(frame_start, frame_end), or (None, None) for the default range."""
        use_given = not (self.frame_start == 0 and self.frame_end == 0)
        return (self.frame_start, self.frame_end) if use_given else (None, None)

    def bake_inputs(self, context):
        return ([resolve_armature(self, context)], *self.frames_given())

    def run(self, context, source):
        modal_bake.require_idle()
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            report = bake(source, context.scene, *self.frames_given(),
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


class RAGDOLL_OT_bake_together(ModalBakeMixin, bpy.types.Operator):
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

    def bake_inputs(self, context):
        sources = (selected_sources(context) if self.scope == "SELECTED"
                   else ragdoll_sources(context.scene))
        if not sources:
            raise RagdollError("No armature to bake together: select armatures, or bake "
                               "all of the scene's")
        return sources, None, None

    def execute(self, context):
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            modal_bake.require_idle()
            sources = self.bake_inputs(context)[0]
            reports = bake_together(sources, context.scene, progress=lambda fraction, text:
                                    window_manager.progress_update(int(fraction * 100)))
        except RagdollError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()
        self.show_reports(sources, reports)
        return {"FINISHED"}


class RAGDOLL_OT_cancel_bake(bpy.types.Operator):
    """Stop the running bake: the file stays as it was before it"""

    bl_idname = "ragdoll.cancel_bake"
    bl_label = "Cancel Bake"

    @classmethod
    def poll(cls, context):
        return modal_bake.running() is not None

    def execute(self, context):
        modal_bake.running().cancel()
        return {"FINISHED"}
