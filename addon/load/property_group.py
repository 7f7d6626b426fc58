"""Load settings of an armature (``object.active_ragdoll.load``), saved with the .blend."""

import bpy

from ...physics.load import GRAB, LOAD_SETTINGS, USE_BOX
from ...physics.posture import DEFAULT_POSTURE
from ..settings_io import setting_properties


def _is_mesh(self, obj):
    return obj.type == "MESH"


class RagdollLoadSettings(bpy.types.PropertyGroup):
    """The object the character carries, and how it holds it (numbers: LOAD_SETTINGS)."""

    __annotations__ = setting_properties(LOAD_SETTINGS)
    __annotations__.update(
        object=bpy.props.PointerProperty(
            name="Load", type=bpy.types.Object, poll=_is_mesh,
            description="Mesh object the hands grab (simulated as a box or its convex hull)"),
        grab=bpy.props.BoolProperty(
            name="Grab", default=GRAB,
            description="Animatable: while on, both hands that touch the load hold it"),
        use_box=bpy.props.BoolProperty(
            name="Box Shape", default=USE_BOX,
            description="Simulate the load as a box of its dimensions (off: its convex hull)"),
        posture=bpy.props.EnumProperty(
            name="Posture", default=DEFAULT_POSTURE,
            items=(("whole_body", "Whole-Body COM",
                    "Lean the trunk so body plus load stay balanced over the feet"),
                   ("whole_body_legs", "Whole-Body COM, Legs",
                    "As Whole-Body COM, with the hips' shift made by the legs: the pelvis "
                    "target goes back and down, the knees bend, the feet stay planted"),
                   ("hip_offset", "Hip/Spine COM Offset",
                    "The thesis' method: shift the hip's centre of mass toward the load"),
                   ("none", "None", "No posture change for the load"))),
        variant_masses=bpy.props.StringProperty(
            name="Variant Masses", default="0,5,15,30",
            description="Load masses (kg, comma-separated) that Bake Variants bakes, each as "
                        "an NLA track of the physics rig"),
    )


CLASSES = (RagdollLoadSettings,)
