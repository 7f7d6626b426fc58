"""One declaration per setting: its Blender property, validation, --set, report and docs."""

import json
import os

import bpy
import pytest

from conftest import REPO, WALK_BLEND
from active_ragdoll.addon.cli import commands
from active_ragdoll.addon.settings_io import read_settings, settings_group, write_setting
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.balance.get_up import GetUpSettings
from active_ragdoll.physics.balance.weak_balance import BalanceSettings
from active_ragdoll.physics.feet.foot_placement import FootPlacementSettings
from active_ragdoll.physics.feature_registry import feature_kinds
from active_ragdoll.physics.load.hold import LOAD_SETTINGS
from active_ragdoll.physics.setting_tables import (ALL_SETTINGS, FEATURE_OF, FEATURE_SETTINGS,
                                                   settings_markdown)


def test_docs_settings_table_is_current():
    with open(os.path.join(REPO, "docs", "SETTINGS.md"), encoding="utf-8") as stream:
        assert stream.read() == settings_markdown(), "run make docs"


def test_every_setting_has_one_unique_name_a_source_and_a_default_in_range():
    names = [setting.name for setting in ALL_SETTINGS]
    assert len(names) == len(set(names))
    for setting in ALL_SETTINGS:
        assert setting.source and setting.description and setting.label, setting.name
        assert setting.check(setting.default) == setting.default


@pytest.mark.parametrize("setting", ALL_SETTINGS, ids=lambda s: s.name)
def test_each_setting_is_a_blender_property_of_its_name_and_default(walk_scene, setting):
    source = bpy.data.objects["Humanoid"]
    group = settings_group(source, setting.name)
    prop = group.bl_rna.properties[setting.name]
    if setting.kind == "number":
        assert prop.default == pytest.approx(setting.default)
        assert getattr(group, setting.name) == pytest.approx(setting.default)
    else:
        assert prop.type == {"switch": "BOOLEAN", "choice": "ENUM"}[setting.kind]
        assert prop.default == setting.default == getattr(group, setting.name)
    assert prop.name == setting.label


def test_physics_defaults_come_from_the_tables():
    tables = dict(FEATURE_SETTINGS)
    balance, get_up, feet = BalanceSettings(), GetUpSettings(), FootPlacementSettings()
    switches = {"stay_down": balance.stay_down, "get_up": get_up.enabled,
                "foot_placement": feet.enabled}
    for setting in tables["balance"] + tables["feet"]:
        value = switches[setting.name] if setting.name in switches else next(
            getattr(held, setting.name) for held in (balance, get_up, feet)
            if hasattr(held, setting.name))
        assert value == setting.default, setting.name


def test_out_of_range_values_are_refused_by_name(walk_scene):
    source = bpy.data.objects["Humanoid"]
    with pytest.raises(RagdollError, match="load_mass_kg"):
        write_setting(source, "load_mass_kg", -1.0)
    source.active_ragdoll.load.load_mass_kg = -2.0
    with pytest.raises(RagdollError, match="'load_mass_kg' is -2 kg"):
        read_settings(source, LOAD_SETTINGS)
    with pytest.raises(RagdollError, match="above 0"):
        write_setting(source, "ball_speed_ms", 0.0)


def test_every_registered_feature_has_its_settings_in_a_group_of_its_name(walk_scene):
    source = bpy.data.objects["Humanoid"]
    assert set(FEATURE_OF.values()) == {"ragdoll"} | {kind.name for kind in feature_kinds()
                                                      if kind.settings}
    for name, feature in FEATURE_OF.items():
        group = settings_group(source, name)
        assert group == (source.active_ragdoll if feature == "ragdoll"
                         else getattr(source.active_ragdoll, feature)), name


def test_set_reaches_the_switches_and_choices(tmp_path):
    out = tmp_path / "out.blend"
    status = commands.run(["bake", WALK_BLEND, "--start", "1", "--end", "3", "--out", str(out),
                           "--set", "stay_down=1", "--set", "foot_placement=off",
                           "--set", "posture=hip_offset"])
    assert status == 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    settings = bpy.data.objects["Humanoid"].active_ragdoll
    assert settings.balance.stay_down and not settings.feet.foot_placement
    assert settings.load.posture == "hip_offset"
    assert commands.run(["bake", WALK_BLEND, "--set", "posture=sideways"]) == 2


def test_set_is_written_into_the_baked_file_and_the_report(tmp_path):
    out, report_path = tmp_path / "out.blend", tmp_path / "report.json"
    status = commands.run(["bake", WALK_BLEND, "--start", "1", "--end", "6", "--out", str(out),
                           "--report", str(report_path), "--set", "kp=500",
                           "--set", "load_mass_kg=5", "--set", "balance_threshold_ns=33"])
    assert status == 0
    report = json.loads(report_path.read_text())
    assert set(report["settings"]) == {setting.name for setting in ALL_SETTINGS}
    assert report["settings"]["kp"] == 500 and report["settings"]["load_mass_kg"] == 5
    bpy.ops.wm.open_mainfile(filepath=str(out))
    settings = bpy.data.objects["Humanoid"].active_ragdoll
    assert settings.kp == 500.0
    assert settings.load.load_mass_kg == 5.0
    assert settings.balance.balance_threshold_ns == 33.0


def _changed(setting):
    """A value of ``setting`` in its range and unlike its default (a small step from it; a
    switch turned over; another choice)."""
    if setting.kind == "switch":
        return not setting.default
    if setting.kind == "choice":
        return next(name for name, _, _ in setting.choices if name != setting.default)
    if setting.integer:
        up = setting.default + 1
        return up if up <= setting.maximum else setting.default - 1
    up = setting.default * 1.1 if setting.default else 0.01
    return up if up <= setting.maximum else setting.default * 0.9


def test_set_writes_every_setting_into_the_baked_files_objects(tmp_path):
    """The saved file says what was baked: every --set key, of every feature's group, is on
    the armature of OUT.blend and in the report."""
    values = {setting.name: _changed(setting) for setting in ALL_SETTINGS}
    assert all(values[s.name] != s.default for s in ALL_SETTINGS)
    out, report_path = tmp_path / "out.blend", tmp_path / "report.json"
    sets = [part for name, value in values.items()
            for part in ("--set", f"{name}={value if isinstance(value, str) else repr(value)}")]
    status = commands.run(["bake", WALK_BLEND, "--start", "1", "--end", "4", "--out", str(out),
                           "--report", str(report_path)] + sets)
    assert status == 0
    report = json.loads(report_path.read_text())
    numbers = {name for name, value in values.items() if not isinstance(value, (bool, str))}
    assert {name: report["settings"][name] for name in numbers} == pytest.approx(
        {name: values[name] for name in numbers})
    assert all(report["settings"][name] == values[name] for name in values
               if name not in numbers)
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source = bpy.data.objects["Humanoid"]
    saved = {name: getattr(settings_group(source, name), name) for name in values}
    assert all(saved[name] == pytest.approx(values[name]) if name in numbers
               else saved[name] == values[name] for name in values)


def test_set_refuses_an_old_name_and_lists_the_known_ones(capsys):
    assert commands.run(["bake", WALK_BLEND, "--set", "balance_threshold=20"]) == 2
    error = capsys.readouterr().err
    assert "Unknown setting 'balance_threshold'" in error and "balance_threshold_ns" in error


def test_a_file_saved_under_the_old_names_keeps_its_values(walk_scene, tmp_path):
    source = bpy.data.objects["Humanoid"]
    # What a file saved before the rename holds: ID properties under the group's old names.
    source.active_ragdoll.load["mass_kg"] = 7.5
    source.active_ragdoll.ball["speed_ms"] = 11.0
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.data.objects["Humanoid"].active_ragdoll
    assert settings.load.load_mass_kg == 7.5 and "mass_kg" not in settings.load.keys()
    assert settings.ball.ball_speed_ms == 11.0 and "speed_ms" not in settings.ball.keys()



def test_a_file_saved_with_the_old_world_group_keeps_its_values(walk_scene, tmp_path):
    """Balance, get-up, drag and feet settings were one ``world`` group: a file saved then
    has them moved into the groups that hold them now."""
    source = bpy.data.objects["Humanoid"]
    action = bpy.data.actions.new("OldGetUp")
    action.use_fake_user = True
    source.active_ragdoll["world"] = {"balance_threshold_ns": 33.0, "stay_down": 1,
                                      "drag_coefficient": 2.0, "max_step_m": 0.2,
                                      "get_up_back_action": action}
    path = str(tmp_path / "old_world.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    settings = bpy.data.objects["Humanoid"].active_ragdoll
    assert settings.balance.balance_threshold_ns == 33.0 and settings.balance.stay_down
    assert settings.drag.drag_coefficient == 2.0
    assert settings.feet.max_step_m == pytest.approx(0.2)
    assert settings.balance.get_up_back_action.name == "OldGetUp"
    assert settings.get("world") is None
