"""A ball thrown at the character: its spec and throw (projectile), its hooks and recorder
(feature)."""

from ..features import FeatureKind
from .projectile import BALL_SETTINGS

FEATURE = FeatureKind("ball", BALL_SETTINGS)
