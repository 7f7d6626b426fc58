"""The feet: placed on stairs and terrain (foot_placement, feature), and how physical the
bake was underfoot, reported for every character (feet_report, planted_feet)."""

from ..features import FeatureKind
from .feet_report import feet_report, height_warnings
from .foot_placement import FOOT_PLACEMENT_SETTING, FOOT_SETTINGS

FEATURE = FeatureKind("feet", FOOT_SETTINGS + (FOOT_PLACEMENT_SETTING,), report=feet_report,
                      warnings=height_warnings,
                      needs=(("foot_ik", tuple((role, side) for side in "LR"
                                               for role in ("thigh", "shin", "foot"))),))
