"""What every sidebar panel shares (3D Viewport > Sidebar > Ragdoll), and drawing a settings
table's rows."""

from .modal_bake import running as running_bake
from .operator_base import active_source


class RagdollPanelMixin:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Ragdoll"

    def settings_layout(self):
        """The panel's layout for settings: greyed out while a bake runs (its settings must
        not change under it), labels beside the fields."""
        layout = self.layout
        layout.enabled = running_bake() is None
        layout.use_property_split = True
        return layout


class RagdollSubpanelMixin(RagdollPanelMixin):
    """A closed-by-default subpanel of the main panel, shown while an armature is active."""

    bl_parent_id = "VIEW3D_PT_active_ragdoll"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return active_source(context) is not None


def draw_settings(layout, group, table):
    """One row per setting of ``table`` (physics settings), on property group ``group``."""
    for setting in table:
        layout.prop(group, setting.name)
