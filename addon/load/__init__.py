"""The carried load on the Blender side: its settings (property_group), reading, keying and
showing (io), panel and operators (panel, ops), and the Load panel's Bake Variants
(variants)."""

from ..feature_registry import BlenderFeature
from .io import (grab_input, key_load, load_features, load_signature, read_load_feature,
                 sheet_colours, show_load, update_load_settings)
from .ops import RAGDOLL_OT_add_load, RAGDOLL_OT_bake_variants, RAGDOLL_OT_cancel_variants
from .panel import VIEW3D_PT_active_ragdoll_load
from .property_group import RagdollLoadSettings

FEATURE = BlenderFeature(
    "load", RagdollLoadSettings, read=read_load_feature, features=load_features,
    classes=(VIEW3D_PT_active_ragdoll_load, RAGDOLL_OT_add_load, RAGDOLL_OT_bake_variants,
             RAGDOLL_OT_cancel_variants),
    signature=load_signature, live_update=update_load_settings, key=key_load, show=show_load,
    frame_inputs=grab_input, sweep_shorthands=(("--load-mass", "load_mass_kg"),),
    sheet_colours=sheet_colours,
    old_names=(("mass_kg", "load_mass_kg"), ("break_force_n", "load_break_force_n"),
               ("grab_distance_m", "load_grab_distance_m")))
