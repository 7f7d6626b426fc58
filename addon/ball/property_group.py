"""Ball settings of an armature (``object.active_ragdoll.ball``), saved with the .blend."""

import bpy

from ...physics.ball.projectile import BALL_SETTINGS, BALL_TARGET_BONE
from ..settings_io import setting_properties


class RagdollBallSettings(bpy.types.PropertyGroup):
    """A ball thrown at the character during the bake (numbers: BALL_SETTINGS)."""

    __annotations__ = setting_properties(BALL_SETTINGS)
    __annotations__.update(
        enabled=bpy.props.BoolProperty(name="Throw Ball", default=False),
        target_bone=bpy.props.StringProperty(name="Target Bone", default=BALL_TARGET_BONE,
                                             description="Bone the ball is aimed at"),
    )


CLASSES = (RagdollBallSettings,)
