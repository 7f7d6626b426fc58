"""The Ball subpanel: the Throw Ball button and the ball's settings."""

import bpy

from ...physics.ball.projectile import BALL_SETTINGS
from ..operator_base import active_source
from ..panel_base import RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_ball(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Ball"

    def draw(self, context):
        layout = self.settings_layout()
        source = active_source(context)
        ball = source.active_ragdoll.ball
        layout.operator("ragdoll.throw", icon="SPHERE").armature = source.name
        column = layout.column(heading="Ball")
        column.prop(ball, "enabled")
        sub = column.column()
        sub.active = ball.enabled
        draw_settings(sub, ball, BALL_SETTINGS)
        sub.prop(ball, "target_bone")
