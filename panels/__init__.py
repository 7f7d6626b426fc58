"""Sidebar panels of the 3D viewport."""

import bpy

from ..addon.environment import panel as environment
from . import diagnostics, feature_panels, sidebar

CLASSES = (sidebar.MAIN_CLASSES + feature_panels.CLASSES + sidebar.CLASSES
           + environment.CLASSES + diagnostics.CLASSES)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
