"""One declaration per setting: its Blender property, validation, --set, report and docs."""

import json
import os

import bpy
import pytest

from conftest import REPO, WALK_BLEND
from active_ragdoll.addon.cli import commands
from active_ragdoll.addon.settings_io import (GROUP_OF_FEATURE, read_settings, settings_group,
                                              write_setting)
from active_ragdoll.physics import RagdollError
from active_ragdoll.physics.balance import BalanceSettings
from active_ragdoll.physics.foot_placement import FootPlacementSettings
from active_ragdoll.physics.load import LOAD_SETTINGS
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
    assert prop.default == pytest.approx(setting.default)
    assert getattr(group, setting.name) == pytest.approx(setting.default)
    assert prop.name == setting.label


def test_physics_defaults_come_from_the_tables():
    tables = dict(FEATURE_SETTINGS)
    balance, feet = BalanceSettings(), FootPlacementSettings()
    for setting in tables["balance"]:
        assert getattr(balance, setting.name) == setting.default
    for setting in tables["feet"]:
        assert getattr(feet, setting.name) == setting.default


def test_out_of_range_values_are_refused_by_name(walk_scene):
    source = bpy.data.objects["Humanoid"]
    with pytest.raises(RagdollError, match="load_mass_kg"):
        write_setting(source, "load_mass_kg", -1.0)
    source.active_ragdoll.load.load_mass_kg = -2.0
    with pytest.raises(RagdollError, match="'load_mass_kg' is -2 kg"):
        read_settings(source, LOAD_SETTINGS)
    with pytest.raises(RagdollError, match="above 0"):
        write_setting(source, "ball_speed_ms", 0.0)


def test_every_feature_names_the_group_it_lives_in():
    assert set(FEATURE_OF.values()) == set(GROUP_OF_FEATURE)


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
    assert settings.world.balance_threshold_ns == 33.0


def _changed(setting):
    """A value of ``setting`` in its range and unlike its default (a small step from it)."""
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
    sets = [part for name, value in values.items() for part in ("--set", f"{name}={value!r}")]
    status = commands.run(["bake", WALK_BLEND, "--start", "1", "--end", "4", "--out", str(out),
                           "--report", str(report_path)] + sets)
    assert status == 0
    report = json.loads(report_path.read_text())
    assert report["settings"] == pytest.approx(values)
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source = bpy.data.objects["Humanoid"]
    saved = {name: getattr(settings_group(source, name), name) for name in values}
    assert saved == pytest.approx(values)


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
