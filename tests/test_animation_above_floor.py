"""The report says how high the animation stands above its floor, measured with the ragdoll's
own capsules, and the bake warns when it is far off: motion capture whose feet hover makes the
pin hold the body up."""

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


def floor_warnings(report):
    return [warning for warning in report["warnings"] if "its floor" in warning]


def test_an_animation_that_hovers_is_measured_warned_of_and_leaves_the_body_on_the_pin():
    on_floor, raised = walk_bake(), walk_bake(RAISE_M)
    standing = on_floor["feet"]["animation_height_above_floor_cm"]
    hovering = raised["feet"]["animation_height_above_floor_cm"]
    assert abs(standing["median"]) < 0.5, standing
    assert abs(hovering["median"] - standing["median"] - 100.0 * RAISE_M) < 0.3, hovering
    assert hovering["p10"] > 0.8 * 100.0 * RAISE_M, "every standing frame hovers"
    pin, lifted_pin = (report["external_help"]["mean_fraction_of_weight"]
                       for report in (on_floor, raised))
    assert lifted_pin > pin + 0.05, "the pin holds the body up toward the raised feet"
    assert not floor_warnings(on_floor)
    [warning] = floor_warnings(raised)
    assert "5.0 cm above its floor" in warning and "move the armature down" in warning


def test_an_animation_below_its_floor_is_warned_of():
    sunk = walk_bake(-0.03)
    assert abs(sunk["feet"]["animation_height_above_floor_cm"]["median"] + 3.0) < 0.3
    [warning] = floor_warnings(sunk)
    assert "3.0 cm below its floor" in warning and "move the armature up" in warning
