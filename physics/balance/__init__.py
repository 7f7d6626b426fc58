"""The weak balance: hits that make a character limp and fall (weak_balance), how it lies
(fallen), the get-up through its limbs (get_up, get_up_motions) and the rejoin of the
animation where it stands again (rejoin); its hooks (feature) and report section (report)."""

from ..features import FeatureKind
from .get_up import GET_UP_SETTING, GET_UP_SETTINGS
from .report import balance_report
from .weak_balance import BALANCE_SETTINGS, STAY_DOWN_SETTING

FEATURE = FeatureKind("balance", BALANCE_SETTINGS + (STAY_DOWN_SETTING,) + GET_UP_SETTINGS
                      + (GET_UP_SETTING,), report=balance_report)
