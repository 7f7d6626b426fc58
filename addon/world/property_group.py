"""Settings for the ragdoll's world: balance, drag, foot placement and a thrown ball.

Stored per armature as ``object.active_ragdoll.world`` and ``object.active_ragdoll.ball``;
any mesh object can be a collider through ``object.ragdoll_collider``.
"""

import bpy


class RagdollWorldSettings(bpy.types.PropertyGroup):
    """Weak root balance (thesis 5.5), air drag, and feet placed on stairs and terrain (5.2)."""

    balance_threshold_ns: bpy.props.FloatProperty(
        name="Balance Threshold", default=20.0, soft_min=0.0, soft_max=500.0,
        description="Impulse (N*s) of a hit by something other than the ground or the load "
                    "above which the character goes limp and falls")
    limp_fraction: bpy.props.FloatProperty(
        name="Limp Strength", default=0.05, soft_min=0.0, soft_max=1.0, subtype="FACTOR",
        description="Fraction of the joint strengths kept while limp (the root pin drops to 0)")
    limp_time_s: bpy.props.FloatProperty(
        name="Limp Time", default=1.0, soft_min=0.0, soft_max=10.0, unit="TIME_ABSOLUTE",
        description="How long the character stays limp after a hit before it recovers (s)")
    recovery_s: bpy.props.FloatProperty(
        name="Recovery Time", default=2.0, soft_min=0.0, soft_max=10.0, unit="TIME_ABSOLUTE",
        description="Time over which the strengths come back after being limp (s)")
    stay_down: bpy.props.BoolProperty(
        name="Stay Down", default=False,
        description="After a fall the character stays limp instead of recovering")
    drag_coefficient: bpy.props.FloatProperty(
        name="Air Drag", default=0.0, soft_min=0.0, soft_max=5000.0,
        description="Air drag on the bodies: 0 off (default: still air pushes a walker with "
                    "under 1 N, and MuJoCo's drag model doubles the cost of a step), 1 still "
                    "air (1.2 kg/m^3), higher values act like a strong head wind")
    foot_placement: bpy.props.BoolProperty(
        name="Foot Placement", default=True,
        description="Place the feet on colliders (stairs, terrain) by ray casts and leg IK")
    foot_offset_m: bpy.props.FloatProperty(
        name="Foot Offset", default=0.0, soft_min=-0.1, soft_max=0.1, unit="LENGTH",
        description="Extra height of the placed feet above the surface")
    max_step_m: bpy.props.FloatProperty(
        name="Max Step Height", default=0.3, soft_min=0.0, soft_max=1.0, unit="LENGTH",
        description="Surfaces higher than this above the animation's floor are not stepped on")


class RagdollBallSettings(bpy.types.PropertyGroup):
    """A ball thrown at the character during the bake (set up with ragdoll.throw)."""

    enabled: bpy.props.BoolProperty(name="Throw Ball", default=False)
    mass_kg: bpy.props.FloatProperty(name="Mass", default=0.5, soft_min=0.01, soft_max=50.0,
                                     unit="MASS", description="Mass of the ball (kg)")
    radius_m: bpy.props.FloatProperty(name="Radius", default=0.1, soft_min=0.01, soft_max=1.0,
                                      unit="LENGTH", description="Radius of the ball (m)")
    speed_ms: bpy.props.FloatProperty(name="Speed", default=8.0, soft_min=0.0, soft_max=100.0,
                                      unit="VELOCITY", description="Launch speed (m/s)")
    launch_frame: bpy.props.IntProperty(name="Launch Frame", default=48,
                                        description="Frame at which the ball is thrown")
    target_bone: bpy.props.StringProperty(name="Target Bone", default="chest",
                                          description="Bone the ball is aimed at")
    distance_m: bpy.props.FloatProperty(
        name="Distance", default=2.0, soft_min=0.3, soft_max=20.0, unit="LENGTH",
        description="How far in front of the target bone the ball starts (m)")


CLASSES = (RagdollWorldSettings, RagdollBallSettings)


def register_collider_toggle():
    bpy.types.Object.ragdoll_collider = bpy.props.BoolProperty(
        name="Ragdoll Collider", default=False,
        description="Ragdolls collide with this mesh (static, or following its animation)")


def unregister_collider_toggle():
    del bpy.types.Object.ragdoll_collider
