"""The one list of features. Each line names a module or folder of physics/ whose
``FEATURE`` (physics.features.FeatureKind) declares the feature's settings, its report
section and, for a feature made from its settings alone, its builder; the Blender side
(addon/feature_registry.py) finds its package under the same name.

From this list come the settings tables (physics.setting_tables: ``--set``, validation, the
report's ``settings``, docs/SETTINGS.md), the report's sections (physics.bake_run), the
Blender property groups, panels and the features each armature's session runs. A new
feature is its folder plus one line here; docs/DESIGN.md, "How to add a feature".
"""

import functools
import importlib

# In the order the features run on a character (the load first; the balls before the
# balance, which watches them; foot placement last, as it places the targets the others
# moved), and of the panels and docs/SETTINGS.md.
FEATURE_NAMES = (
    "load",
    "ball",
    "balance",
    "drag",
    "wind",
    "feet",
)


@functools.cache
def feature_kinds():
    """Every registered feature's physics.features.FeatureKind, in FEATURE_NAMES' order."""
    return tuple(importlib.import_module(f"{__package__}.{name}").FEATURE
                 for name in FEATURE_NAMES)
