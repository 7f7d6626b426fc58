"""Ragdoll settings stored on armature objects and pose bones (saved with the .blend)."""

import bpy

from ..physics.config import SETTINGS, RagdollConfig
from ..physics.recognition import OVERRIDE_ROLES
from .load_settings import RagdollLoadSettings
from .world_settings import (RagdollBallSettings, RagdollWorldSettings,
                             register_collider_toggle, unregister_collider_toggle)


def _on_live_toggle(self, context):
    from . import live

    live.refresh_live_set()


def _on_role_change(self, context):
    from . import live

    live.forget(self.id_data.name)


AUTO_ROLE = "AUTO"
ROLE_ITEMS = [(AUTO_ROLE, "Auto", "Use the role detected from the bone's name and the skeleton")]
ROLE_ITEMS += [("none", "Not Simulated", "No rigid body: the bone copies the animation")
               if role == "none" else
               (role, role.replace("_", " ").title(), f"Simulate this bone as a {role} segment")
               for role in OVERRIDE_ROLES]


def _setting_property(setting):
    # Soft limits only: a value typed or scripted outside the range reaches the validation
    # in RagdollConfig and gets a clear error, instead of being clamped silently.
    return bpy.props.FloatProperty(
        name=setting.label,
        description=f"{setting.description} ({setting.unit})" if setting.unit
        else setting.description,
        default=setting.default,
        soft_min=setting.minimum,
        soft_max=setting.maximum,
    )


class RagdollSettings(bpy.types.PropertyGroup):
    """Per-armature ragdoll settings (``object.active_ragdoll``)."""

    __annotations__ = {setting.name: _setting_property(setting) for setting in SETTINGS}
    __annotations__.update(
        live=bpy.props.BoolProperty(
            name="Live Preview",
            description="Simulate while the timeline plays; any jump resets to the animation",
            default=False, update=_on_live_toggle),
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
        load=bpy.props.PointerProperty(type=RagdollLoadSettings),
        world=bpy.props.PointerProperty(type=RagdollWorldSettings),
        ball=bpy.props.PointerProperty(type=RagdollBallSettings),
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


CLASSES = (RagdollLoadSettings, RagdollWorldSettings, RagdollBallSettings, RagdollSettings,
           RagdollBoneSettings)


def config_from_object(obj):
    """RagdollConfig from an armature's settings and its bones' settings (validated)."""
    settings = obj.active_ragdoll
    values = {setting.name: float(getattr(settings, setting.name)) for setting in SETTINGS}
    gains, pins = {}, {}
    for pose_bone in obj.pose.bones:
        bone_settings = pose_bone.active_ragdoll
        if bone_settings.gain_multiplier != 1.0:
            gains[pose_bone.name] = float(bone_settings.gain_multiplier)
        if bone_settings.pin_weight > 0.0:
            pins[pose_bone.name] = float(bone_settings.pin_weight)
    return RagdollConfig(bone_gain=gains, bone_pin=pins, **values)


def role_overrides(obj):
    """{bone name: role} of the bones whose role the artist set (everything but Auto)."""
    return {pose_bone.name: pose_bone.active_ragdoll.role for pose_bone in obj.pose.bones
            if pose_bone.active_ragdoll.role != AUTO_ROLE}


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.active_ragdoll = bpy.props.PointerProperty(type=RagdollSettings)
    bpy.types.PoseBone.active_ragdoll = bpy.props.PointerProperty(type=RagdollBoneSettings)
    register_collider_toggle()


def unregister():
    unregister_collider_toggle()
    del bpy.types.PoseBone.active_ragdoll
    del bpy.types.Object.active_ragdoll
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
