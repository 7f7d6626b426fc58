"""The Balance subpanel: the weak balance, staying down, and the get-up."""

import bpy

from ...physics.balance.get_up import GET_UP_SETTINGS
from ...physics.balance.weak_balance import BALANCE_SETTINGS
from ..operator_base import active_source
from ..panel_base import RagdollSubpanelMixin, draw_settings


class VIEW3D_PT_active_ragdoll_balance(RagdollSubpanelMixin, bpy.types.Panel):
    bl_label = "Balance"

    def draw(self, context):
        layout = self.settings_layout()
        balance = active_source(context).active_ragdoll.balance
        column = layout.column(heading="Balance")
        draw_settings(column, balance, BALANCE_SETTINGS)
        column.prop(balance, "stay_down")
        column = layout.column(heading="Get Up")
        column.active = not balance.stay_down
        column.prop(balance, "get_up")
        sub = column.column()
        sub.active = balance.get_up and not balance.stay_down
        draw_settings(sub, balance, GET_UP_SETTINGS)
        sub.prop(balance, "get_up_back_action")
        sub.prop(balance, "get_up_front_action")
