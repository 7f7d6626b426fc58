"""Foot placement on the Blender side: its settings (property_group), their reading (io) and
the Feet panel (panel)."""

from ..feature_registry import BlenderFeature
from .io import feet_features, read_feet_feature
from .panel import VIEW3D_PT_active_ragdoll_feet
from .property_group import RagdollFeetSettings

FEATURE = BlenderFeature("feet", RagdollFeetSettings, read=read_feet_feature,
                         features=feet_features, classes=(VIEW3D_PT_active_ragdoll_feet,))
