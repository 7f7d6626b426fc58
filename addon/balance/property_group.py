"""Balance settings of an armature (``object.active_ragdoll.balance``): the weak balance
(thesis 5.5), what follows a fall, and the artist's get-up actions; saved with the .blend."""

import bpy

from ...physics.balance import FEATURE
from ..settings_io import setting_properties


class RagdollBalanceSettings(bpy.types.PropertyGroup):
    """The weak balance and the get-up (settings: physics.balance; the artist's get-up
    actions: balance/get_up_io.py)."""

    __annotations__ = setting_properties(FEATURE.settings)
    __annotations__.update(
        get_up_back_action=bpy.props.PointerProperty(
            type=bpy.types.Action, name="Get Up From Back",
            description="The artist's own get-up for a fall onto the back: an action keyed on "
                        "this armature's bones, from lying to standing (empty: the built-in "
                        "get-up)"),
        get_up_front_action=bpy.props.PointerProperty(
            type=bpy.types.Action, name="Get Up From Front",
            description="The artist's own get-up for a fall onto the front: an action keyed "
                        "on this armature's bones, from lying to standing (empty: the "
                        "built-in get-up)"),
    )
