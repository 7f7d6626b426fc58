"""The ball's rows of the World subpanel: the Throw Ball button and the ball's settings."""

from ...physics.projectile import BALL_SETTINGS
from ..panel_base import draw_settings


def draw_ball(layout, source):
    """Draw the ball's button and settings of armature ``source`` into ``layout``."""
    ball = source.active_ragdoll.ball
    layout.operator("ragdoll.throw", icon="SPHERE").armature = source.name
    column = layout.column(heading="Ball")
    column.prop(ball, "enabled")
    sub = column.column()
    sub.active = ball.enabled
    draw_settings(sub, ball, BALL_SETTINGS)
    sub.prop(ball, "target_bone")
