"""Load settings of an armature (``object.active_ragdoll.load``), saved with the .blend."""

import bpy

from ...physics.load import FEATURE
from ...physics.load.hold import GRAB
from ..settings_io import setting_properties


def _is_mesh(self, obj):
    return obj.type == "MESH"


class RagdollLoadSettings(bpy.types.PropertyGroup):
    """The object the character carries, and how it holds it (settings: physics.load)."""

    __annotations__ = setting_properties(FEATURE.settings)
    __annotations__.update(
        object=bpy.props.PointerProperty(
            name="Load", type=bpy.types.Object, poll=_is_mesh,
            description="Mesh object the hands grab (simulated as a box or its convex hull)"),
        grab=bpy.props.BoolProperty(
            name="Grab", default=GRAB,
            description="Animatable: while on, both hands that touch the load hold it"),
        variant_masses=bpy.props.StringProperty(
            name="Variant Masses", default="0,5,15,30",
            description="Load masses (kg, comma-separated) that Bake Variants bakes, each as "
                        "an NLA track of the physics rig"),
    )


CLASSES = (RagdollLoadSettings,)
