"""The thrown ball on the Blender side: its settings (property_group), reading, keying and
showing (io), panel and operator (panel, ops)."""

from ..feature_registry import BlenderFeature
from .io import ball_features, key_ball, read_ball_feature, sheet_colours, show_ball
from .ops import RAGDOLL_OT_throw
from .panel import VIEW3D_PT_active_ragdoll_ball
from .property_group import RagdollBallSettings

FEATURE = BlenderFeature(
    "ball", RagdollBallSettings, read=read_ball_feature, features=ball_features,
    classes=(VIEW3D_PT_active_ragdoll_ball, RAGDOLL_OT_throw), key=key_ball, show=show_ball,
    sheet_colours=sheet_colours,
    old_names=(("mass_kg", "ball_mass_kg"), ("radius_m", "ball_radius_m"),
               ("speed_ms", "ball_speed_ms"), ("launch_frame", "ball_launch_frame"),
               ("distance_m", "ball_distance_m")))
