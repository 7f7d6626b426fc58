"""A prop is two new files: the example crate (tests/example_prop, docs/DESIGN.md "How to add
a prop") dropped into a copy of the extension gets its settings on every armature, in the
panel's table, in ``--set``, in the docs and the report, and its physics in the bake, with no
line changed anywhere else."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from conftest import REPO

EXAMPLE = os.path.join(REPO, "tests", "example_prop")
SKIPPED = {".git", ".venv", ".venvs", "out", "dist", "build", "__pycache__", ".pytest_cache"}

SCRIPT = textwrap.dedent("""
    import atexit, json, os, subprocess, sys, traceback


    def check():
        import bpy

        import active_ragdoll
        assert active_ragdoll.__file__.startswith(sys.argv[1]), active_ragdoll.__file__
        from active_ragdoll.physics.setting_tables import ALL_SETTINGS_BY_NAME, settings_markdown
        from active_ragdoll.addon.bake import bake
        active_ragdoll.register()
        bpy.ops.wm.open_mainfile(filepath=os.path.join(sys.argv[1], "sample_scenes", "walk.blend"))
        source = bpy.data.objects["Humanoid"]
        crate = source.active_ragdoll.crate
        assert crate.crate_mass_kg == 20.0 and "crate_mass_kg" in ALL_SETTINGS_BY_NAME
        assert "| `crate_mass_kg` | 20 |" in settings_markdown()
        source.active_ragdoll.bake_to = "PHYSICS"
        report = bake(source, bpy.context.scene, 1, 12)
        assert "crate" not in report, "off until enabled"
        crate.enabled = True
        report = bake(source, bpy.context.scene, 1, 48)
        print("PUSHED", report["crate"]["pushed_m"])
        assert report["crate"]["mass_kg"] == 20.0 and report["crate"]["pushed_m"] > 0.05
        scene = os.path.join(sys.argv[2], "crate.blend")
        bpy.ops.wm.save_as_mainfile(filepath=scene, copy=True)
        out, report_path = (os.path.join(sys.argv[2], name) for name in ("out.blend", "out.json"))
        done = subprocess.run([sys.executable, "-m", "active_ragdoll", "bake", scene, "--end", "12",
                               "--set", "crate_mass_kg=7.5", "--out", out, "--report", report_path],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stdout + done.stderr
        with open(report_path) as stream:
            written = json.load(stream)
        assert written["crate"]["mass_kg"] == 7.5 and written["settings"]["crate_mass_kg"] == 7.5
        done = subprocess.run([sys.executable, "-m", "active_ragdoll", "bake", scene, "--set",
                               "crate_mass_kg=0", "--out", out], capture_output=True, text=True)
        assert done.returncode == 2 and "crate_mass_kg" in done.stderr, done.stderr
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
def test_a_prop_needs_two_new_files_and_no_other_change(tmp_path):
    package = tmp_path / "packages" / "active_ragdoll"
    shutil.copytree(REPO, package, ignore=lambda folder, names: [
        name for name in names if name in SKIPPED or name.endswith(".blend1")])
    shutil.copy(os.path.join(EXAMPLE, "physics", "crate.py"), package / "physics" / "crate.py")
    shutil.copytree(os.path.join(EXAMPLE, "addon", "crate"), package / "addon" / "crate")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "packages"))
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(package), str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=600, cwd=str(tmp_path))
    assert done.returncode == 0 and "OK" in done.stdout, done.stdout[-3000:] + done.stderr[-3000:]
    print(done.stdout[-300:])
