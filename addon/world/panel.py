"""The World subpanel (balance, drag, feet, and the ball) and the Ragdoll Collider panel."""

import bpy

from ..modal_bake import running as running_bake
from ..operator_base import active_source
from ...physics.balance import BALANCE_SETTINGS
from ...physics.foot_placement import FOOT_SETTINGS
from ...physics.get_up import GET_UP_SETTINGS
from ...physics.model_builder import DRAG_SETTINGS
from ..ball.panel import draw_ball
from ..panel_base import RagdollPanelMixin, RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_world(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "World"

    def draw(self, context):
        layout = self.layout
        layout.enabled = running_bake() is None
        layout.use_property_split = True
        source = active_source(context)
        world = source.active_ragdoll.world
        column = layout.column(heading="Balance")
        draw_settings(column, world, BALANCE_SETTINGS)
        column.prop(world, "stay_down")
        column = layout.column(heading="Get Up")
        column.active = not world.stay_down
        column.prop(world, "get_up")
        sub = column.column()
        sub.active = world.get_up and not world.stay_down
        draw_settings(sub, world, GET_UP_SETTINGS)
        sub.prop(world, "get_up_back_action")
        sub.prop(world, "get_up_front_action")
        column = layout.column()
        draw_settings(column, world, DRAG_SETTINGS)
        column = layout.column(heading="Feet")
        column.prop(world, "foot_placement")
        sub = column.column()
        sub.active = world.foot_placement
        draw_settings(sub, world, FOOT_SETTINGS)
        draw_ball(layout, source)


class VIEW3D_PT_ragdoll_collider(RagdollPanelMixin, bpy.types.Panel):
    bl_label = "Ragdoll Collider"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def draw(self, context):
        self.layout.prop(context.active_object, "ragdoll_collider")
