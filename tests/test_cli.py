"""The command line, run as a user runs it (a separate process)."""

import json
import os
import subprocess
import sys

import mujoco
import pytest

from conftest import REPO, WALK_BLEND
from slow_cases import all_but_first_slow


def run_cli(*args, script=False):
    """Run ``python -m active_ragdoll ARGS`` (or addon/cli/main.py as a Blender --python
    script)."""
    entry = ([os.path.join(REPO, "addon", "cli", "main.py"), "--"] if script
             else ["-m", "active_ragdoll"])
    return subprocess.run([sys.executable, *entry, *args], capture_output=True, text=True,
                          cwd=REPO, timeout=300)


def test_bake_writes_blend_and_report(tmp_path):
    out, report_path = tmp_path / "baked.blend", tmp_path / "report.json"
    result = run_cli("bake", WALK_BLEND, "--start", "1", "--end", "48", "--out", str(out),
                     "--report", str(report_path), "--set", "kp=500", "--set", "physics_hz=480")
    assert result.returncode == 0, result.stderr
    assert out.is_file() and "Baked 48 frames" in result.stdout
    report = json.loads(report_path.read_text())
    for key in ("armature", "frame_start", "frame_end", "fps", "substeps", "physics_dt_s",
                "bodies", "dofs", "timing_s", "tracking", "root_height_m", "fell",
                "fall_frame", "output_action"):
        assert key in report
    for key in ("total", "physics", "blender", "keys"):
        assert report["timing_s"][key] >= 0
    assert len(report["tracking"]["per_frame_mean_joint_error_rad"]) == 48
    assert report["settings"]["kp"] == 500 and report["substeps"] == 20
    assert report["output_action"] == "Humanoid_physics"
    assert "bake:" in result.stderr, "progress is shown on stderr"


def test_script_entry_point_as_blender_runs_it(tmp_path):
    out = tmp_path / "baked.blend"
    result = run_cli("bake", WALK_BLEND, "--end", "30", "--out", str(out), script=True)
    assert result.returncode == 0, result.stderr
    assert out.is_file()


def test_export_mjcf_loads_in_mujoco(tmp_path):
    out = tmp_path / "model.xml"
    result = run_cli("export-mjcf", WALK_BLEND, "--out", str(out))
    assert result.returncode == 0, result.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nbody == 22 and model.njnt == 21


# Each case is a CLI process (about 1 s): make test runs the first two.
@pytest.mark.parametrize("args, message", all_but_first_slow([
    (("bake", "missing.blend"), "does not exist"),
    (("bake", WALK_BLEND, "--armature", "Nobody"), "No armature named 'Nobody'"),
    (("bake", WALK_BLEND, "--set", "stiffness=3"), "Unknown setting 'stiffness'"),
    (("bake", WALK_BLEND, "--set", "kp=-4"), "between"),
    (("bake", WALK_BLEND, "--set", "kd=nan"), "finite"),
    (("bake", WALK_BLEND, "--set", "kp"), "KEY=VALUE"),
    (("bake", WALK_BLEND, "--start", "20", "--end", "10"), "must be after"),
    (("bake", os.path.join(REPO, "pyproject.toml")), "Cannot open"),
]))
def test_bad_input_fails_clearly_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "baked.blend"
    result = run_cli(*args, "--out", str(out))
    assert result.returncode != 0
    assert message in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error:")
    assert not out.exists() and not list(tmp_path.iterdir())


def test_unwritable_output_is_refused_before_baking(tmp_path):
    result = run_cli("bake", WALK_BLEND, "--out", str(tmp_path / "no" / "such" / "x.blend"))
    assert result.returncode == 1
    assert "does not exist" in result.stderr


@pytest.mark.slow
def test_overlapping_armatures_are_refused_unless_one_is_named(tmp_path):
    scene = tmp_path / "two.blend"
    code = f"""
import bpy
bpy.ops.wm.open_mainfile(filepath={WALK_BLEND!r})
copy = bpy.data.objects['Humanoid'].copy()
copy.name = 'Other'
bpy.context.scene.collection.objects.link(copy)
bpy.ops.wm.save_as_mainfile(filepath={str(scene)!r})
"""
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    result = run_cli("bake", str(scene), "--end", "10", "--out", str(tmp_path / "out.blend"))
    assert result.returncode == 1
    assert "'Humanoid' and 'Other' start inside each other" in result.stderr
    assert not (tmp_path / "out.blend").exists()
    named = run_cli("bake", str(scene), "--armature", "Other", "--end", "10",
                    "--out", str(tmp_path / "out.blend"))
    assert named.returncode == 0, named.stderr
    twice = run_cli("bake", str(scene), "--armature", "Other", "--armature", "Other")
    assert twice.returncode == 2 and "more than once" in twice.stderr


@pytest.mark.slow
def test_every_armature_bakes_together_and_plots(tmp_path):
    two = os.path.join(REPO, "sample_scenes", "two_walkers.blend")
    report_path, plot_path = tmp_path / "two.json", tmp_path / "two.png"
    result = run_cli("bake", two, "--end", "60", "--out", str(tmp_path / "two.blend"),
                     "--report", str(report_path))
    assert result.returncode == 0, result.stderr
    assert "'Bystander'" in result.stdout and "'Humanoid'" in result.stdout
    report = json.loads(report_path.read_text())
    assert report["armatures"] == ["Bystander", "Humanoid"]
    assert [r["shared_world"]["shared"] for r in report["characters"]] == [True, True]
    named = run_cli("bake", two, "--armature", "Humanoid", "--armature", "Bystander",
                    "--end", "60", "--out", str(tmp_path / "named.blend"))
    assert named.returncode == 0, named.stderr
    plotted = run_cli("plot", str(report_path), "--out", str(plot_path))
    assert plotted.returncode == 0, plotted.stderr
    assert "2 reports" in plotted.stdout
    mjcf = tmp_path / "two.xml"
    exported = run_cli("export-mjcf", two, "--out", str(mjcf))
    assert exported.returncode == 0, exported.stderr
    text = mjcf.read_text()
    assert 'name="Humanoid/hips"' in text and 'name="Bystander/hips"' in text
    sheet = tmp_path / "sheet.png"
    rendered = run_cli("render", str(tmp_path / "two.blend"), "--armature", "Humanoid",
                       "--frames", "1,40", "--out", str(sheet))
    assert rendered.returncode == 0, rendered.stderr
    assert "with 'Bystander'" in rendered.stdout


@pytest.mark.slow
def test_render_contact_sheet(tmp_path):
    baked, sheet = tmp_path / "baked.blend", tmp_path / "sheet.png"
    assert run_cli("bake", WALK_BLEND, "--end", "40", "--out", str(baked)).returncode == 0
    result = run_cli("render", str(baked), "--frames", "1,20,40", "--out", str(sheet))
    assert result.returncode == 0, result.stderr
    data = sheet.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (3 * 320, 2 * 240)
    outside = run_cli("render", str(baked), "--frames", "1,9999", "--out", str(sheet))
    assert outside.returncode == 2 and "outside" in outside.stderr
    side = tmp_path / "side.png"
    result = run_cli("render", str(baked), "--frames", "1,20,40", "--view", "side", "--out",
                     str(side))
    assert result.returncode == 0, result.stderr
    assert side.read_bytes()[16:24] == data[16:24] and side.read_bytes() != data
    unknown = run_cli("render", str(baked), "--view", "top", "--out", str(side))
    assert unknown.returncode == 2 and "--view" in unknown.stderr


@pytest.mark.slow
def test_ball_settings_from_the_command_line(tmp_path):
    ball_hit = os.path.join(REPO, "sample_scenes", "ball_hit.blend")
    report_path = tmp_path / "report.json"
    result = run_cli("bake", ball_hit, "--out", str(tmp_path / "hit.blend"), "--report",
                     str(report_path), "--set", "ball_mass_kg=10", "--set", "ball_speed_ms=10",
                     "--set", "balance_threshold_ns=20")
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    assert report["impacts"][0]["broke_balance"] and report["fell"]
    refused = run_cli("bake", ball_hit, "--out", str(tmp_path / "no.blend"),
                      "--set", "balance_threshold_ns=-1")
    assert refused.returncode == 2 and "balance_threshold_ns" in refused.stderr
    assert not (tmp_path / "no.blend").exists()


@pytest.mark.slow
def test_bake_to_chooses_the_source_rigs_ragdoll_track_or_the_physics_rig_only(tmp_path):
    import bpy

    tracks = {}
    for choice in ("source", "physics"):
        out = tmp_path / f"{choice}.blend"
        result = run_cli("bake", WALK_BLEND, "--start", "1", "--end", "12", "--out", str(out),
                         "--bake-to", choice)
        assert result.returncode == 0, result.stderr
        bpy.ops.wm.open_mainfile(filepath=str(out))
        source = bpy.data.objects["Humanoid"]
        tracks[choice] = [track.name for track in source.animation_data.nla_tracks]
        assert source.active_ragdoll.bake_to == choice.upper(), "the file says what was baked"
        assert bpy.data.objects["Humanoid_ragdoll"].animation_data.action.name == (
            "Humanoid_physics")
    assert "Ragdoll" in tracks["source"] and "Ragdoll" not in tracks["physics"]
    assert run_cli("bake", WALK_BLEND, "--bake-to", "mesh", "--out",
                   str(tmp_path / "x.blend")).returncode == 2
