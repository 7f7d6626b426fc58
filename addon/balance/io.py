"""Read the armature's balance settings and get-up actions into physics.balance's settings."""

from ...physics.balance.feature import BalanceFeature
from ...physics.balance.get_up import GET_UP_SETTINGS, GetUpSettings
from ...physics.balance.weak_balance import BALANCE_SETTINGS, BalanceSettings
from ..settings_io import read_settings
from .get_up_io import get_up_clips


def balance_settings(source, bridge, fps):
    """BalanceSettings of the armature (validated), with its get-up actions sampled (through
    its ArmatureBridge ``bridge`` at ``fps``) where a get-up can use them.

    Raises:
        RagdollError: a setting out of range, or a get-up action for another rig.
    """
    balance = source.active_ragdoll.balance
    enabled = bool(balance.get_up)
    clips = get_up_clips(source, bridge, fps) if enabled and not balance.stay_down else {}
    get_up = GetUpSettings(enabled, **read_settings(source, GET_UP_SETTINGS), **clips)
    return BalanceSettings(**read_settings(source, BALANCE_SETTINGS),
                           stay_down=bool(balance.stay_down), get_up=get_up)


def read_balance_feature(source, session):
    """The armature's BalanceSettings, for its session."""
    return balance_settings(source, session.bridge, session.fps)


def balance_features(settings, colliders):
    """[BalanceFeature] of BalanceSettings."""
    return [BalanceFeature(settings)]
