"""Ragdoll settings stored on armature objects and pose bones (saved with the .blend)."""

import bpy
from bpy.app.handlers import persistent

from ..physics.config import SETTINGS
from ..physics.recognition import OVERRIDE_ROLES
from .environment.property_group import register_collider_toggle, unregister_collider_toggle
from .feature_registry import blender_features
from .settings_io import AUTO_ROLE, rename_old_settings, setting_properties


def _on_live_toggle(self, context):
    from . import live

    live.refresh_live_set()


def _on_role_change(self, context):
    from . import live

    live.forget(self.id_data.name)


ROLE_ITEMS = [(AUTO_ROLE, "Auto", "Use the role detected from the bone's name and the skeleton")]
ROLE_ITEMS += [("none", "Not Simulated", "No rigid body: the bone copies the animation")
               if role == "none" else
               (role, role.replace("_", " ").title(), f"Simulate this bone as a {role} segment")
               for role in OVERRIDE_ROLES]


class RagdollSettings(bpy.types.PropertyGroup):
    """Per-armature ragdoll settings (``object.active_ragdoll``)."""

    __annotations__ = setting_properties(SETTINGS)
    __annotations__.update(
        live=bpy.props.BoolProperty(
            name="Live Preview",
            description="Simulate while the timeline plays; any jump resets to the animation",
            default=False, update=_on_live_toggle),
        live_on_character=bpy.props.BoolProperty(
            name="Preview on Character",
            description="While live preview runs, show the physics on this armature itself, "
                        "so the meshes it deforms move with it; stopping puts its pose back",
            default=False),
        bake_to=bpy.props.EnumProperty(
            name="Bake To",
            items=[("SOURCE", "Source Rig", "Key the physics on this armature as a 'Ragdoll' "
                    "NLA track above its animation (and on the physics rig)"),
                   ("PHYSICS", "Physics Rig", "Key the physics only on the physics rig")],
            default="SOURCE"),
        keep_previous_bakes=bpy.props.BoolProperty(
            name="Keep Previous Bakes",
            description="A new bake onto the source rig keeps the previous one as a muted, "
                        "numbered track",
            default=False),
        skip_locked_channels=bpy.props.BoolProperty(
            name="Skip Locked Channels",
            description="A bake onto the source rig leaves the bones' locked channels unkeyed "
                        "(off: they are keyed anyway, as the physics needs them, and named in a "
                        "warning)",
            default=False),
        use_frame_range=bpy.props.BoolProperty(
            name="Custom Range", description="Bake this range instead of the scene's",
            default=False),
        frame_start=bpy.props.IntProperty(name="Start", default=1),
        frame_end=bpy.props.IntProperty(name="End", default=250),
        status=bpy.props.StringProperty(
            name="Status", description="Last message of the live preview or bake"),
        live_error=bpy.props.StringProperty(
            name="Live Preview Error", description="Why live preview last turned itself off"),
        last_report=bpy.props.StringProperty(
            name="Last Bake", description="JSON summary of the last bake"),
        show_all_bones=bpy.props.BoolProperty(name="Show Rig Bones", description="List controls"),
        bone_role_index=bpy.props.IntProperty(name="Bone Roles Row", options={"SKIP_SAVE"}),
        use_neutral_frame=bpy.props.BoolProperty(
            name="Neutral Frame", description="Build the ragdoll in this frame's pose instead "
            "of the rest pose (or of the most upright frame when the rest pose does not stand)",
            default=False),
        neutral_frame=bpy.props.IntProperty(
            name="Frame", description="Frame whose pose is the standing neutral pose",
            default=1),
    )


class RagdollBoneSettings(bpy.types.PropertyGroup):
    """Per-bone ragdoll settings (``pose_bone.active_ragdoll``)."""

    gain_multiplier: bpy.props.FloatProperty(
        name="Strength", description="Multiplier of this joint's kp, kd and max torque",
        default=1.0, min=0.0, soft_max=10.0)
    pin_weight: bpy.props.FloatProperty(
        name="Pin Weight",
        description="Pull this bone's centre of mass toward the animation (0 = no pin)",
        default=0.0, min=0.0, soft_max=10.0)
    role: bpy.props.EnumProperty(
        name="Role", items=ROLE_ITEMS, default=AUTO_ROLE, update=_on_role_change,
        description="Body segment this bone stands for (sets its mass, size and joint range)")
    bake_to_bone: bpy.props.StringProperty(
        name="Bake To",
        description="Control bone that receives this bone's physics in a bake onto the source "
                    "rig, for control rigs whose deform bones follow controls by constraints "
                    "(empty: the bone itself, or its Rigify control)")


# Every feature's group on every armature (addon/feature_registry.py), registered before
# RagdollSettings; then the features' panels and operators.
FEATURES = blender_features()
RagdollSettings.__annotations__.update(
    {feature.name: bpy.props.PointerProperty(type=feature.property_group)
     for feature in FEATURES})
CLASSES = (*(feature.property_group for feature in FEATURES), RagdollSettings,
           RagdollBoneSettings)
# Settings a file saved under old names, by group (settings_io.rename_old_settings).
OLD_NAMES = {feature.name: dict(feature.old_names) for feature in FEATURES if feature.old_names}


@persistent
def _rename_old_settings(*_args):
    """load_post handler: a file saved before settings had one name keeps its values."""
    rename_old_settings(bpy.data.objects, OLD_NAMES)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.active_ragdoll = bpy.props.PointerProperty(type=RagdollSettings)
    bpy.types.PoseBone.active_ragdoll = bpy.props.PointerProperty(type=RagdollBoneSettings)
    register_collider_toggle()
    bpy.app.handlers.load_post.append(_rename_old_settings)
    if isinstance(bpy.data, bpy.types.BlendData):
        rename_old_settings(bpy.data.objects, OLD_NAMES)


def unregister():
    while _rename_old_settings in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_rename_old_settings)
    unregister_collider_toggle()
    del bpy.types.PoseBone.active_ragdoll
    del bpy.types.Object.active_ragdoll
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
