"""ragdoll.throw: set up a ball thrown at the character during the bake."""

import bpy

from ..physics import RagdollError
from .target import RagdollOperatorMixin


class RAGDOLL_OT_throw(RagdollOperatorMixin, bpy.types.Operator):
    """Throw a ball at a bone of the character (simulated in the bake and live preview)"""

    bl_idname = "ragdoll.throw"
    bl_label = "Throw Ball"
    bl_options = {"REGISTER", "UNDO"}

    mass_kg: bpy.props.FloatProperty(name="Mass", default=0.5, min=0.001, unit="MASS")
    radius_m: bpy.props.FloatProperty(name="Radius", default=0.1, min=0.005, unit="LENGTH")
    speed_ms: bpy.props.FloatProperty(name="Speed", default=8.0, min=0.0, unit="VELOCITY")
    launch_frame: bpy.props.IntProperty(name="Launch Frame", default=-1,
                                        description="-1: the current frame")
    target_bone: bpy.props.StringProperty(name="Target Bone", default="",
                                          description="Empty: the active bone, else 'chest'")
    distance_m: bpy.props.FloatProperty(name="Distance", default=2.0, min=0.1, unit="LENGTH")

    def run(self, context, source):
        bone = self.target_bone or (source.data.bones.active.name if source.data.bones.active
                                    else "chest")
        if bone not in source.data.bones:
            raise RagdollError(f"Armature '{source.name}' has no bone '{bone}' to aim at")
        ball = source.active_ragdoll.ball
        ball.enabled = True
        ball.mass_kg, ball.radius_m, ball.speed_ms = self.mass_kg, self.radius_m, self.speed_ms
        ball.launch_frame = context.scene.frame_current if self.launch_frame < 0 else \
            self.launch_frame
        ball.target_bone, ball.distance_m = bone, self.distance_m
        self.report({"INFO"}, f"A {self.mass_kg:g} kg ball at {self.speed_ms:g} m/s will hit "
                              f"'{bone}' at frame {ball.launch_frame}: bake to see it")
        return {"FINISHED"}
