"""The built linux zip, installed the way a user installs it, works and leaves nothing behind.

Each check runs this file as a script in a fresh Blender process (``python test_install.py
STEP ...``) with a clean Blender user directory: the test session's own registration of the
development package would clash with the installed extension's classes.
"""

import importlib.machinery
import os
import site
import subprocess
import sys
import tomllib
import zipfile

import bpy
import pytest

TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(TESTS)
PKG_ID = "active_ragdoll"
MODULE = f"bl_ext.user_default.{PKG_ID}"
WALK_BLEND = os.path.join(REPO, "sample_scenes", "walk.blend")


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    """The linux-x64 zip, built by tools/build_dist.py with this Blender's own builder."""
    if sys.platform != "linux":
        pytest.skip("the install test installs the linux-x64 zip")
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, os.path.join(REPO, "tools", "build_dist.py"),
                             "--platform", "linux-x64", "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    (archive,) = out.glob("*.zip")
    return archive


def _run_step(step, tmp_path, *args):
    """Run ``step`` of this file in a fresh process with an empty Blender user directory."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender-user"))
    result = subprocess.run([sys.executable, os.path.abspath(__file__), step, *map(str, args)],
                            capture_output=True, text=True, env=env, cwd=tmp_path,
                            timeout=300)
    return result


def test_zip_bundles_mujoco_for_blenders_pythons_and_not_numpy(linux_zip):
    with zipfile.ZipFile(linux_zip) as package:
        names = package.namelist()
        manifest = tomllib.loads(package.read("blender_manifest.toml").decode("utf-8"))
    wheels = sorted(os.path.basename(n) for n in names if n.endswith(".whl"))
    assert manifest["platforms"] == ["linux-x64"]
    assert [w.split("-")[0] for w in wheels] == ["mujoco_core", "mujoco_core"]
    assert {w.split("-")[2] for w in wheels} == {"cp311", "cp313"}
    assert not [n for n in names if "numpy" in n.lower()]
    assert not [n for n in names if n.startswith(("tests/", "tools/", "sample_scenes/", "."))]


def test_missing_mujoco_wheel_fails_the_build_naming_the_platform(tmp_path):
    """No wheel to be found (an empty index here) stops the build with the platform named."""
    empty = tmp_path / "no-wheels"
    empty.mkdir()
    env = dict(os.environ, PIP_NO_INDEX="1", PIP_FIND_LINKS=str(empty))
    result = subprocess.run([sys.executable, os.path.join(REPO, "tools", "build_dist.py"),
                             "--platform", "windows-x64", "--out", str(tmp_path / "dist"),
                             "--cache", str(tmp_path / "cache")],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 1
    assert "error: windows-x64: no wheel 'mujoco-core==" in result.stderr, result.stderr
    assert "not built: windows-x64" in result.stderr
    assert not list((tmp_path / "dist").glob("*.zip"))


def test_install_enable_bake_disable_remove(linux_zip, tmp_path):
    result = _run_step("install", tmp_path, linux_zip, WALK_BLEND)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert "install ok" in result.stdout.splitlines(), result.stdout[-4000:]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_blender_older_than_the_minimum_refuses(linux_zip, tmp_path):
    """Blender refuses the zip with its own message when the manifest's minimum is above it."""
    future = tmp_path / "future.zip"
    with zipfile.ZipFile(linux_zip) as source, zipfile.ZipFile(future, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "blender_manifest.toml":
                text = data.decode("utf-8")
                assert 'blender_version_min = "4.5.0"' in text
                data = text.replace('blender_version_min = "4.5.0"',
                                    'blender_version_min = "99.0.0"').encode("utf-8")
            target.writestr(item, data)
    result = _run_step("refused", tmp_path, future)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    output = result.stdout + result.stderr
    assert "doesn't meet the minimum supported version (99.0.0)" in output, output[-4000:]


# --- the steps, run in a fresh Blender process ---------------------------------------------

class _HideOtherMujoco:
    """Let ``import mujoco`` find only the bundled wheel, not this venv's mujoco."""

    blocked = {os.path.realpath(p) for p in site.getsitepackages()}

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if path is not None or name not in ("mujoco", "mujoco_core"):
            return None
        allowed = [p for p in sys.path if os.path.realpath(p or ".") not in cls.blocked]
        spec = importlib.machinery.PathFinder.find_spec(name, allowed)
        if spec is None:
            raise ModuleNotFoundError(f"No module named {name!r} outside {sorted(cls.blocked)}")
        return spec


def _registered_names():
    """Everything the extension could leave registered: classes, properties, handlers."""
    types = sorted(n for n in dir(bpy.types) if "ragdoll" in n.lower())
    handlers = {name: sorted(getattr(f, "__module__", "") or "" for f in getattr(
        bpy.app.handlers, name)) for name in ("frame_change_post", "load_post")}
    return types, hasattr(bpy.types.Object, "active_ragdoll"), handlers


def _files_under(folder):
    return sorted(os.path.relpath(os.path.join(d, f), folder)
                  for d, dirs, files in os.walk(folder) if "__pycache__" not in d
                  for f in files)


def _step_install(archive, scene_path):
    import addon_utils

    sys.meta_path.insert(0, _HideOtherMujoco)
    before = _registered_names()
    repo_dir = bpy.utils.user_resource("EXTENSIONS", path="user_default")
    bpy.ops.extensions.package_install_files(filepath=archive, repo="user_default",
                                             enable_on_install=True)
    assert MODULE in bpy.context.preferences.addons, "the extension is enabled"
    assert addon_utils.check(MODULE)[1], "and loaded"
    extension_dir = os.path.join(repo_dir, PKG_ID)
    installed_files = _files_under(extension_dir)
    assert "blender_manifest.toml" in installed_files

    import mujoco

    local = os.path.realpath(bpy.utils.user_resource("EXTENSIONS", path=".local"))
    assert os.path.realpath(mujoco.__file__).startswith(local + os.sep), mujoco.__file__
    world = sys.modules[f"{MODULE}.physics.world"]
    assert world.mujoco is mujoco, "the installed extension uses the bundled mujoco"
    print("bundled mujoco", mujoco.__version__, "at", mujoco.__file__)

    bpy.ops.wm.open_mainfile(filepath=scene_path)
    (armature,) = [o for o in bpy.data.objects if o.type == "ARMATURE"
                   and not o.name.endswith("_ragdoll")]
    assert bpy.ops.ragdoll.bake(armature=armature.name, frame_start=1,
                                frame_end=24) == {"FINISHED"}
    rig = bpy.data.objects[f"{armature.name}_ragdoll"]
    assert rig.animation_data.action.name == f"{armature.name}_physics"
    assert _files_under(extension_dir) == installed_files, "nothing written into its folder"

    bpy.ops.preferences.addon_disable(module=MODULE)
    bpy.ops.extensions.package_uninstall(repo_directory=repo_dir, pkg_id=PKG_ID)
    assert MODULE not in bpy.context.preferences.addons
    assert not os.path.exists(extension_dir), "the extension's folder is removed"
    assert _registered_names() == before, (_registered_names(), before)
    print("install ok")


def _step_refused(archive):
    repo_dir = bpy.utils.user_resource("EXTENSIONS", path="user_default")
    try:
        bpy.ops.extensions.package_install_files(filepath=archive, repo="user_default",
                                                 enable_on_install=True)
    except RuntimeError as error:
        print(error)
    assert not os.path.exists(os.path.join(repo_dir, PKG_ID)), "nothing installed"
    assert MODULE not in bpy.context.preferences.addons


if __name__ == "__main__":
    {"install": _step_install, "refused": _step_refused}[sys.argv[1]](*sys.argv[2:])
