"""Load settings of an armature (``object.active_ragdoll.load``), saved with the .blend."""

import bpy

from ..physics.load import DEFAULT_BREAK_FORCE_N, GRAB_DISTANCE_M


def _is_mesh(self, obj):
    return obj.type == "MESH"


class RagdollLoadSettings(bpy.types.PropertyGroup):
    """The object the character carries, and how it holds it."""

    object: bpy.props.PointerProperty(
        name="Load", type=bpy.types.Object, poll=_is_mesh,
        description="Mesh object the hands grab (simulated as a box or its convex hull)")
    mass_kg: bpy.props.FloatProperty(
        name="Mass", description="Mass of the load (kg); 0 carries nothing",
        default=10.0, soft_min=0.0, soft_max=100.0, unit="MASS")
    grab: bpy.props.BoolProperty(
        name="Grab", default=False,
        description="Animatable: while on, both hands that touch the load hold it")
    break_force_n: bpy.props.FloatProperty(
        name="Break Force", default=DEFAULT_BREAK_FORCE_N, soft_min=0.0, soft_max=5000.0,
        description="Force (N) the hands hold the load with (its mass times its acceleration "
                    "against gravity) above which the hold breaks and the load drops")
    grab_distance_m: bpy.props.FloatProperty(
        name="Reach", default=GRAB_DISTANCE_M, soft_min=0.0, soft_max=0.2, unit="LENGTH",
        description="How close both hands must come to the load to grab it")
    use_box: bpy.props.BoolProperty(
        name="Box Shape", default=True,
        description="Simulate the load as a box of its dimensions (off: its convex hull)")
    posture: bpy.props.EnumProperty(
        name="Posture", default="whole_body",
        items=(("whole_body", "Whole-Body COM",
                "Lean the trunk so body plus load stay balanced over the feet"),
               ("hip_offset", "Hip/Spine COM Offset",
                "The thesis' method: shift the hip's centre of mass toward the load"),
               ("none", "None", "No posture change for the load")))


CLASSES = (RagdollLoadSettings,)
