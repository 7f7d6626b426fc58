"""Sidebar panels (3D Viewport > Sidebar > Ragdoll)."""

import bpy

from ..addon.bone_roles import role_summary
from ..addon.modal_bake import running as running_bake
from ..addon.panel_base import RagdollPanelMixin, RagdollSubpanelMixin, draw_settings
from ..addon.physics_rig import ragdoll_sources
from ..addon.operator_base import active_source
from ..physics.config import SETTINGS


class VIEW3D_PT_active_ragdoll(RagdollPanelMixin, bpy.types.Panel):
    bl_label = "Active Ragdoll"

    def draw(self, context):
        layout = self.layout
        source = active_source(context)
        if source is None:
            layout.label(text="Select an animated armature", icon="INFO")
            return
        settings = source.active_ragdoll
        layout.label(text=source.name, icon="ARMATURE_DATA")
        layout = _draw_bake_progress(layout)
        row = layout.row(align=True)
        row.operator("ragdoll.create", icon="PHYSICS").armature = source.name
        row.operator("ragdoll.export_mjcf", text="", icon="EXPORT").armature = source.name
        row = layout.row(align=True)
        row.operator("ragdoll.live", text="Stop Live" if settings.live else "Live Preview",
                     icon="PAUSE" if settings.live else "PLAY",
                     depress=settings.live).armature = source.name
        row.operator("ragdoll.reset", text="", icon="LOOP_BACK").armature = source.name
        row.prop(settings, "live_on_character", text="", icon="ARMATURE_DATA")
        row = layout.row(align=True)
        row.operator("ragdoll.bake", icon="REC").armature = source.name
        row.prop(settings, "bake_to", text="")
        if settings.bake_to == "SOURCE":
            row = layout.row(align=True)
            row.prop(settings, "keep_previous_bakes")
            row.prop(settings, "skip_locked_channels")
        if len(ragdoll_sources(context.scene)) > 1:
            row = layout.row(align=True)
            row.label(text="Together:", icon="COMMUNITY")
            row.operator("ragdoll.bake_together", text="Selected").scope = "SELECTED"
            row.operator("ragdoll.bake_together", text="All").scope = "ALL"
        if settings.live_error and not settings.live:
            box = layout.box()
            for index, line in enumerate(_wrap(f"Live preview stopped: {settings.live_error}",
                                               42)):
                box.label(text=line, icon="ERROR" if index == 0 else "BLANK1")
        if settings.status:
            box = layout.box()
            for line in _wrap(settings.status, 42):
                box.label(text=line)


class VIEW3D_PT_active_ragdoll_settings(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Physics"
    bl_options = set()

    def draw(self, context):
        layout = self.settings_layout()
        settings = active_source(context).active_ragdoll
        draw_settings(layout, settings, SETTINGS)
        layout.prop(settings, "use_frame_range")
        if settings.use_frame_range:
            row = layout.row(align=True)
            row.prop(settings, "frame_start")
            row.prop(settings, "frame_end")


class VIEW3D_PT_active_ragdoll_bone(RagdollPanelMixin, bpy.types.Panel):
    bl_label = "Active Bone"
    bl_parent_id = "VIEW3D_PT_active_ragdoll"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        source = active_source(context)
        return source is not None and source.data.bones.active is not None

    def draw(self, context):
        layout = self.settings_layout()
        source = active_source(context)
        pose_bone = source.pose.bones[source.data.bones.active.name]
        layout.label(text=pose_bone.name, icon="BONE_DATA")
        layout.prop(pose_bone.active_ragdoll, "gain_multiplier")
        layout.prop(pose_bone.active_ragdoll, "pin_weight")


class RAGDOLL_UL_bone_roles(bpy.types.UIList):
    """Bones with their detected role and the artist's override."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0):
        summary = role_summary(data.id_data)
        row = layout.row(align=True)
        row.label(text=item.name, icon="BONE_DATA")
        row.label(text=summary.labels.get(item.name, ""))
        row.prop(item.active_ragdoll, "role", text="")
        row.prop_search(item.active_ragdoll, "bake_to_bone", data, "bones", text="",
                        icon="CON_ARMATURE")

    def filter_items(self, context, data, propname):
        bones = getattr(data, propname)
        flags = bpy.types.UI_UL_list.filter_items_by_name(
            self.filter_name, self.bitflag_filter_item, bones, "name") or [
            self.bitflag_filter_item] * len(bones)
        if not data.id_data.active_ragdoll.show_all_bones:
            hidden = role_summary(data.id_data).hidden
            flags = [0 if bone.name in hidden else flag for bone, flag in zip(bones, flags)]
        return flags, []


class VIEW3D_PT_active_ragdoll_roles(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Bone Roles"

    def draw(self, context):
        layout = self.layout
        layout.enabled = running_bake() is None
        source = active_source(context)
        summary = role_summary(source)
        if summary.error:
            for line in _wrap(summary.error, 42):
                layout.label(text=line, icon="ERROR")
            return
        if summary.pending:
            layout.label(text="Neutral pose: evaluating the animation...", icon="TIME")
            return
        kind = "Humanoid" if summary.humanoid else "Generic (not a humanoid)"
        layout.label(text=f"{kind}: {summary.bodies} bodies", icon="ARMATURE_DATA")
        neutral = "rest pose" if summary.neutral == "rest" else f"frame {summary.neutral}"
        layout.label(text=f"Neutral pose: {neutral}",
                     icon="ERROR" if summary.neutral_warning else "POSE_HLT")
        for line in _wrap(summary.neutral_warning, 42):
            layout.label(text=line)
        row = layout.row(align=True)
        row.prop(source.active_ragdoll, "use_neutral_frame")
        row.prop(source.active_ragdoll, "neutral_frame")
        for feature, state in summary.features.items():
            name = feature.replace("_", " ").capitalize()
            if state["available"]:
                layout.label(text=f"{name}: available", icon="CHECKMARK")
            else:
                layout.label(text=f"{name}: not available", icon="CANCEL")
        layout.prop(source.active_ragdoll, "show_all_bones")
        layout.template_list("RAGDOLL_UL_bone_roles", "", source.pose, "bones",
                             source.active_ragdoll, "bone_role_index", rows=8)


def _draw_bake_progress(layout):
    """The running bake's progress bar and Cancel button; returns the layout for the rest
    of the panel, disabled while a bake runs (its inputs must not change)."""
    bake = running_bake()
    if bake is None:
        return layout
    box = layout.box()
    box.progress(factor=bake.fraction, type="BAR", text=bake.status_text())
    row = box.row()
    row.label(text=f"Baking {', '.join(bake.source_names)}", icon="TIME")
    row.operator("ragdoll.cancel_bake", text="Cancel", icon="CANCEL")
    rest = layout.column()
    rest.enabled = False
    return rest


def _wrap(text, width):
    words, lines, line = text.split(), [], ""
    for word in words:
        if line and len(line) + len(word) + 1 > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + [line] if line else lines


# The main panel and its Physics subpanel, registered before the features' subpanels
# (panels/feature_panels.py), then the rest.
MAIN_CLASSES = (VIEW3D_PT_active_ragdoll, VIEW3D_PT_active_ragdoll_settings)
CLASSES = (VIEW3D_PT_active_ragdoll_bone, RAGDOLL_UL_bone_roles,
           VIEW3D_PT_active_ragdoll_roles)
