"""The weak balance on the Blender side: its settings and get-up actions (property_group),
their reading (io, get_up_io) and the Balance panel (panel)."""

from ..feature_registry import BlenderFeature
from .get_up_io import get_up_signature
from .io import balance_features, read_balance_feature
from .panel import VIEW3D_PT_active_ragdoll_balance
from .property_group import RagdollBalanceSettings

FEATURE = BlenderFeature(
    "balance", RagdollBalanceSettings, read=read_balance_feature, features=balance_features,
    classes=(VIEW3D_PT_active_ragdoll_balance,), signature=get_up_signature)
