"""Each registered feature's subpanel, in the registry's order: its own
(addon/<feature>/panel.py), or, for a feature without one, a generic one that draws its
settings table. (Its operators register with the others, operators/__init__.py.)"""

import bpy

from ..addon.feature_registry import blender_features
from ..addon.operator_base import active_source
from ..addon.panel_base import RagdollSubpanelMixin, draw_settings


def settings_panel(feature):
    """A subpanel ``VIEW3D_PT_active_ragdoll_<name>`` drawing ``feature``'s settings."""
    def draw(self, context):
        layout = self.settings_layout()
        draw_settings(layout, getattr(active_source(context).active_ragdoll, feature.name),
                      feature.settings)

    return type(f"VIEW3D_PT_active_ragdoll_{feature.name}",
                (RagdollSubpanelMixin, bpy.types.Panel),
                {"bl_label": feature.name.replace("_", " ").title(), "draw": draw,
                 "__doc__": f"The {feature.name} settings."})


CLASSES = tuple(
    cls for feature in blender_features()
    for cls in ([cls for cls in feature.classes if not issubclass(cls, bpy.types.Operator)]
                or [settings_panel(feature)]))
