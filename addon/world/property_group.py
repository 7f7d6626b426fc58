"""World settings of an armature (``object.active_ragdoll.world``): weak balance (thesis 5.5),
air drag, and feet placed on stairs and terrain (5.2); and the collider toggle any mesh has
(``object.ragdoll_collider``)."""

import bpy

from ...physics.balance import BALANCE_SETTINGS, STAY_DOWN
from ...physics.foot_placement import FOOT_PLACEMENT_ENABLED, FOOT_SETTINGS
from ...physics.get_up import GET_UP_ENABLED, GET_UP_SETTINGS
from ...physics.model_builder import DRAG_SETTINGS
from ..settings_io import setting_properties


class RagdollWorldSettings(bpy.types.PropertyGroup):
    """Balance, get-up, drag and foot placement (numbers: BALANCE_, GET_UP_, DRAG_ and
    FOOT_SETTINGS; the artist's get-up actions: world/get_up_io.py)."""

    __annotations__ = setting_properties(BALANCE_SETTINGS + GET_UP_SETTINGS + DRAG_SETTINGS
                                         + FOOT_SETTINGS)
    __annotations__.update(
        stay_down=bpy.props.BoolProperty(
            name="Stay Down", default=STAY_DOWN,
            description="After a fall the character stays limp instead of recovering"),
        get_up=bpy.props.BoolProperty(
            name="Get Up", default=GET_UP_ENABLED,
            description="After a fall a humanoid gets up through a get-up motion done by its "
                        "limbs (off: it recovers where it lies, lifted by the root pin)"),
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
        foot_placement=bpy.props.BoolProperty(
            name="Foot Placement", default=FOOT_PLACEMENT_ENABLED,
            description="Place the feet on colliders (stairs, terrain) by ray casts and leg IK"),
    )


CLASSES = (RagdollWorldSettings,)


def register_collider_toggle():
    bpy.types.Object.ragdoll_collider = bpy.props.BoolProperty(
        name="Ragdoll Collider", default=False,
        description="Ragdolls collide with this mesh (static, or following its animation)")


def unregister_collider_toggle():
    del bpy.types.Object.ragdoll_collider
