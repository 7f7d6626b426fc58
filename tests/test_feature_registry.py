"""One list of features: a feature is its folder plus one line in physics/feature_registry.py.
The example, the wind (physics/wind/), has its Blender property, panel, ``--set`` keys, report
settings and docs rows from that line alone; a new feature added the same way to a copy of
the extension gets them too, with no other line changed."""

import json
import os
import shutil
import subprocess
import sys
import textwrap

import bpy
import pytest

from conftest import REPO, WALK_BLEND
from active_ragdoll.addon.cli import commands
from active_ragdoll.physics.wind import WIND_SETTINGS

SKIPPED = {".git", ".venv", ".venvs", "out", "dist", "build", "__pycache__", ".pytest_cache",
           ".cache"}


def test_the_wind_is_a_property_a_panel_a_set_key_and_docs_rows(tmp_path):
    with open(os.path.join(REPO, "docs", "SETTINGS.md"), encoding="utf-8") as stream:
        docs = stream.read()
    assert "## wind" in docs and "| `wind_force_n` | 0 |" in docs
    panel = getattr(bpy.types, "VIEW3D_PT_active_ragdoll_wind")
    assert panel.is_registered and panel.bl_parent_id == "VIEW3D_PT_active_ragdoll"
    out, report_path = tmp_path / "out.blend", tmp_path / "report.json"
    assert commands.run(["bake", WALK_BLEND, "--start", "1", "--end", "6", "--out", str(out),
                         "--report", str(report_path), "--set", "wind_force_n=40",
                         "--set", "wind_heading_deg=90"]) == 0
    report = json.loads(report_path.read_text())
    assert report["settings"]["wind_force_n"] == 40.0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    wind = bpy.data.objects["Humanoid"].active_ragdoll.wind
    assert (wind.wind_force_n, wind.wind_heading_deg) == (40.0, 90.0)
    assert [setting.name for setting in WIND_SETTINGS] == ["wind_force_n", "wind_heading_deg"]


SCRIPT = textwrap.dedent("""
    import atexit, json, os, subprocess, sys, traceback


    def check():
        import bpy

        import active_ragdoll
        assert active_ragdoll.__file__.startswith(sys.argv[1]), active_ragdoll.__file__
        from active_ragdoll.physics.setting_tables import ALL_SETTINGS_BY_NAME, settings_markdown
        active_ragdoll.register()
        bpy.ops.wm.open_mainfile(filepath=os.path.join(sys.argv[1], "sample_scenes", "walk.blend"))
        breeze = bpy.data.objects["Humanoid"].active_ragdoll.breeze
        assert breeze.breeze_force_n == 0.0 and "breeze_force_n" in ALL_SETTINGS_BY_NAME
        assert "| `breeze_force_n` | 0 |" in settings_markdown()
        assert bpy.types.VIEW3D_PT_active_ragdoll_breeze.is_registered
        out, report_path = (os.path.join(sys.argv[2], name) for name in ("out.blend", "out.json"))
        scene = os.path.join(sys.argv[1], "sample_scenes", "walk.blend")
        done = subprocess.run([sys.executable, "-m", "active_ragdoll", "bake", scene, "--end", "12",
                               "--set", "breeze_force_n=60", "--out", out, "--report", report_path],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stdout + done.stderr
        with open(report_path) as stream:
            assert json.load(stream)["settings"]["breeze_force_n"] == 60.0
        print("OK")


    # Exit without the C++ static destructors, where Blender 4.5's bpy deadlocks (as
    # tests/key_hashes.py does).
    try:
        check()
        code = 0
    except BaseException:
        traceback.print_exc()
        code = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
""")


@pytest.mark.slow
def test_a_new_feature_is_its_folder_and_one_registry_line(tmp_path):
    package = tmp_path / "packages" / "active_ragdoll"
    shutil.copytree(REPO, package, ignore=lambda folder, names: [
        name for name in names if name in SKIPPED or name.endswith(".blend1")])
    wind = (package / "physics" / "wind" / "__init__.py").read_text()
    (package / "physics" / "breeze").mkdir()
    (package / "physics" / "breeze" / "__init__.py").write_text(
        wind.replace("wind", "breeze").replace("Wind", "Breeze").replace("WIND", "BREEZE"))
    registry = package / "physics" / "feature_registry.py"
    text = registry.read_text()
    assert '    "wind",\n' in text
    registry.write_text(text.replace('    "wind",\n', '    "wind",\n    "breeze",\n'))
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "packages"))
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(package), str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=600, cwd=str(tmp_path))
    assert done.returncode == 0 and "OK" in done.stdout, done.stdout[-3000:] + done.stderr[-3000:]
