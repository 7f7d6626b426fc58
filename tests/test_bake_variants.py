"""The Load panel's Bake Variants: load masses baked in background processes, brought back as
NLA tracks."""

import os
import time

import bpy
import pytest

from conftest import REPO
from key_hashes import action_fingerprint

from active_ragdoll.addon.load.ops import RUNNING
from active_ragdoll.addon.load.variants import VariantBake

LIFT = os.path.join(REPO, "sample_scenes", "lift_carry.blend")


@pytest.fixture
def lift_scene():
    bpy.ops.wm.open_mainfile(filepath=LIFT)
    yield bpy.context.scene
    for bake in RUNNING.values():
        bake.cancel()
    RUNNING.clear()


@pytest.mark.slow
def test_bake_variants_come_back_as_nla_tracks(lift_scene):
    result = bpy.ops.ragdoll.bake_variants(armature="Humanoid", masses="0,30")
    assert result == {"FINISHED"}
    assert not RUNNING
    rig = bpy.data.objects["Humanoid_ragdoll"]
    tracks = rig.animation_data.nla_tracks
    assert rig.animation_data.action is None
    assert [(t.name, t.mute) for t in tracks] == [("load_mass_kg=0", False),
                                                  ("load_mass_kg=30", True)]
    light, heavy = (t.strips[0].action for t in tracks)
    assert light.name == "Humanoid_physics load_mass_kg=0"
    assert action_fingerprint(light) != action_fingerprint(heavy)
    box = bpy.data.objects.get("Box_physics")
    assert box is None or [t.name for t in box.animation_data.nla_tracks] == ["load_mass_kg=30"]

    again = bpy.ops.ragdoll.bake_variants(armature="Humanoid", masses="0,30")
    assert again == {"FINISHED"}
    assert [t.name for t in rig.animation_data.nla_tracks] == ["load_mass_kg=0",
                                                               "load_mass_kg=30"]
    assert "Humanoid_physics load_mass_kg=0.001" not in bpy.data.actions


def test_cancelled_variants_stop_and_add_nothing(lift_scene):
    source = bpy.data.objects["Humanoid"]
    bake = VariantBake(source, "5,15", jobs=2)
    time.sleep(0.5)
    assert bake.poll() is None
    bake.cancel()
    assert bake.poll() is not None
    assert not os.path.exists(bake.folder)
    assert not [a for a in bpy.data.actions if "load_mass_kg" in a.name]


def test_bad_masses_are_refused_before_anything_starts(lift_scene):
    with pytest.raises(RuntimeError, match="load_mass_kg.*-3"):
        bpy.ops.ragdoll.bake_variants(armature="Humanoid", masses="5,-3")
    assert not RUNNING


def test_the_load_panel_shows_progress_and_cancel_while_variants_bake(lift_scene):
    from test_panels import _context, _select, draw_panels

    source = bpy.data.objects["Humanoid"]
    RUNNING[source.name] = VariantBake(source, "5,15", jobs=2)
    _select(source)
    calls = draw_panels(_context())["VIEW3D_PT_active_ragdoll_load"]
    assert ("progress", "0/2 variants") in [(name, arguments.get("text"))
                                             for name, arguments in calls]
    operators = [arguments.get("operator") for name, arguments in calls if name == "operator"]
    assert "ragdoll.cancel_variants" in operators
    assert "ragdoll.bake_variants" not in operators
    assert bpy.ops.ragdoll.cancel_variants(armature="Humanoid") == {"FINISHED"}
    assert not RUNNING
    operators = [arguments.get("operator") for name, arguments in
                 draw_panels(_context())["VIEW3D_PT_active_ragdoll_load"] if name == "operator"]
    assert "ragdoll.bake_variants" in operators
