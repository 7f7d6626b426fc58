"""The load the hands grab and carry: the hold (hold), the posture that balances it
(posture), the levelling grip (grip), and its hooks and recorder (feature)."""

from ..features import FeatureKind
from .hold import LOAD_SETTINGS, USE_BOX_SETTING
from .posture import POSTURE_SETTING

FEATURE = FeatureKind("load", LOAD_SETTINGS + (USE_BOX_SETTING, POSTURE_SETTING),
                      needs=(("load_posture", (("pelvis", ""), ("spine", ""))),))
