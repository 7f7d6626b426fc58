"""Read the armature's foot placement settings into physics.feet's."""

from ...physics.feet.feature import FootPlacementFeature
from ...physics.feet.foot_placement import FOOT_SETTINGS, FootPlacementSettings
from ..settings_io import read_settings


def foot_settings(source):
    """FootPlacementSettings of the armature (validated)."""
    return FootPlacementSettings(bool(source.active_ragdoll.feet.foot_placement),
                                 **read_settings(source, FOOT_SETTINGS))


def read_feet_feature(source, session):
    """The armature's FootPlacementSettings, for its session."""
    return foot_settings(source)


def feet_features(settings, colliders):
    """[FootPlacementFeature] where the scene's ``colliders`` (ColliderSpec) are not all flat
    floors, else none."""
    if any(not collider.is_floor() for collider in colliders):
        return [FootPlacementFeature(settings)]
    return []
