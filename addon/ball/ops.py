"""ragdoll.throw: set up a ball thrown at the character during the bake."""

import bpy

from ..operator_base import RagdollOperatorMixin
from ...physics import RagdollError
from ...physics.ball.projectile import BALL_SETTINGS, BALL_SETTINGS_BY_NAME, BALL_TARGET_BONE
from ..settings_io import setting_properties, write_setting

SETTINGS = tuple(s for s in BALL_SETTINGS if s.name != "ball_launch_frame")
LAUNCH = BALL_SETTINGS_BY_NAME["ball_launch_frame"]


class RAGDOLL_OT_throw(RagdollOperatorMixin, bpy.types.Operator):
    """Throw a ball at a bone of the character (simulated in the bake and live preview)"""

    bl_idname = "ragdoll.throw"
    bl_label = "Throw Ball"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = setting_properties(SETTINGS)
    __annotations__.update(
        ball_launch_frame=bpy.props.IntProperty(name=LAUNCH.label, default=-1,
                                                description="-1: the current frame"),
        target_bone=bpy.props.StringProperty(
            name="Target Bone", default="",
            description=f"Empty: the active bone, else '{BALL_TARGET_BONE}'"),
    )

    def run(self, context, source):
        bone = self.target_bone or (source.data.bones.active.name if source.data.bones.active
                                    else BALL_TARGET_BONE)
        if bone not in source.data.bones:
            raise RagdollError(f"Armature '{source.name}' has no bone '{bone}' to aim at")
        ball = source.active_ragdoll.ball
        values = {setting.name: setting.check(getattr(self, setting.name)) for setting in SETTINGS}
        values[LAUNCH.name] = LAUNCH.check(context.scene.frame_current if self.ball_launch_frame < 0
                                           else self.ball_launch_frame)
        for name, value in values.items():
            write_setting(source, name, value)
        ball.target_bone, ball.enabled = bone, True
        self.report({"INFO"}, f"A {ball.ball_mass_kg:g} kg ball at {ball.ball_speed_ms:g} m/s "
                              f"will hit '{bone}' at frame {ball.ball_launch_frame}: bake to "
                              "see it")
        return {"FINISHED"}
