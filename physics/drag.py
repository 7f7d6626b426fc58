"""Air drag on a character's bodies, as a feature: MuJoCo's fluid model, one density per world."""

from .config import AIR_DENSITY_KG_M3
from .features import Feature, FeatureKind
from .settings import Setting

DRAG_SETTINGS = (
    Setting("drag_coefficient", 0.0, 0.0, 1e5, "", "Air Drag",
            "Air drag on the bodies: 0 off, 1 still air (1.2 kg/m^3), higher values act like "
            "a strong head wind",
            source="off: still air pushes a walker with under 1 N, and MuJoCo's drag model "
                   "doubles the cost of a step", soft_maximum=5000.0),
)


class DragFeature(Feature):
    """Air drag on the character's bodies (MuJoCo's fluid model, one density per world).

    Args:
        coefficient: 0 none, 1 still air; a world shared by characters uses the strongest.
    """

    def __init__(self, coefficient):
        self.coefficient = float(coefficient)

    def add_to_spec(self, spec, layout, prefix, context):
        spec.option.density = max(spec.option.density, AIR_DENSITY_KG_M3 * self.coefficient)


def drag_features(values):
    """[DragFeature] when ``drag_coefficient`` is above 0, else none."""
    coefficient = values["drag_coefficient"]
    return [DragFeature(coefficient)] if coefficient > 0 else []


FEATURE = FeatureKind("drag", DRAG_SETTINGS, build=drag_features)
