"""The report says how high the animation's planted feet stand above its floor, measured with
the ragdoll's own soles: motion capture whose feet hover makes the pin hold the body up."""

import bpy

from active_ragdoll.addon.bake import bake
from active_ragdoll.addon.settings_io import config_from_object
from conftest import WALK_BLEND

RAISE_M = 0.05


def walk_bake(raise_m=0.0):
    """The report of the sample walk's first 48 frames, its armature raised ``raise_m``."""
    bpy.ops.wm.open_mainfile(filepath=WALK_BLEND)
    source = bpy.data.objects["Humanoid"]
    source.location.z += raise_m
    return bake(source, bpy.context.scene, 1, 48, config_from_object(source))


def test_feet_that_hover_above_the_floor_are_measured_and_leave_the_body_on_the_pin():
    on_floor, raised = walk_bake(), walk_bake(RAISE_M)
    standing = on_floor["feet"]["animation_sole_height_cm"]
    hovering = raised["feet"]["animation_sole_height_cm"]
    assert abs(standing["median"]) < 0.5, standing
    assert abs(hovering["median"] - standing["median"] - 100.0 * RAISE_M) < 0.3, hovering
    assert hovering["p10"] > 0.8 * 100.0 * RAISE_M, "every planted frame hovers"
    pin, lifted_pin = (report["external_help"]["mean_fraction_of_weight"]
                       for report in (on_floor, raised))
    assert lifted_pin > pin + 0.05, "the pin holds the body up toward the raised feet"
