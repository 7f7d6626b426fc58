"""The folder ``make dist`` writes is a repository Blender installs and upgrades the extension from.

tools/build_dist.py builds the linux-x64 zip of version N (the manifest's) into a served
folder and of version N+1 (a copy of the source with the manifest's patch version raised) into
another. A fresh Blender process with an empty user folder (this file run as a script, so the
test session's own registration does not clash) adds the served folder by the ``file://`` URL
of its index.json, lists and installs the extension with Blender's own extension operators,
then the N+1 folder is published over the served one and Blender syncs and upgrades to it.
"""

import contextlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib

import pytest

# Two builds of the zip, a served folder and a Blender process that installs and upgrades: a
# long scenario (about 10 s); test_install.py builds and installs a zip in make test.
pytestmark = pytest.mark.slow

TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(TESTS)
PKG_ID = "active_ragdoll"
REPO_NAME = "Ragdoll Builds"
# Left out of the source copy that builds version N+1: not in the zip, or not needed to build.
COPY_IGNORE = (".git", ".venv", ".venvs", ".cache", "dist", "out", "__pycache__", "*.egg-info",
               ".pytest_cache", "tests", "sample_scenes", "docs", "bench")


def _manifest_version(source):
    with open(os.path.join(source, "blender_manifest.toml"), "rb") as stream:
        return tomllib.load(stream)["version"]


def _next_version(version):
    major, minor, patch = map(int, version.split("."))
    return f"{major}.{minor}.{patch + 1}"


def _build(source, out):
    """Build the linux-x64 zip and the repository index of ``source`` into ``out``."""
    result = subprocess.run([sys.executable, os.path.join(source, "tools", "build_dist.py"),
                             "--platform", "linux-x64", "--out", str(out),
                             "--cache", os.path.join(REPO, ".cache", "wheels")],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return result


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """(served folder with version N, folder with version N+1, N, N+1)."""
    if sys.platform != "linux":
        pytest.skip("the repository test installs the linux-x64 zip")
    root = tmp_path_factory.mktemp("repository")
    version = _manifest_version(REPO)
    _build(REPO, root / "served")
    source = root / "source-next"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*COPY_IGNORE))
    manifest = source / "blender_manifest.toml"
    text = manifest.read_text(encoding="utf-8")
    bumped = re.sub(r'(?m)^version = "[^"]+"$', f'version = "{_next_version(version)}"', text)
    assert bumped != text
    manifest.write_text(bumped, encoding="utf-8")
    _build(source, root / "next")
    return root / "served", root / "next", version, _next_version(version)


def test_dist_folder_is_a_repository_index_of_its_zips(builds):
    served, _, version, _ = builds
    (archive,) = served.glob("*.zip")
    with open(served / "index.json", encoding="utf-8") as stream:
        index = json.load(stream)
    (entry,) = index["data"]
    assert (entry["id"], entry["version"], entry["platforms"]) == (PKG_ID, version, ["linux-x64"])
    assert entry["archive_url"] == f"./{archive.name}"
    assert entry["archive_size"] == archive.stat().st_size
    assert entry["python_versions"] == ["3.11", "3.13"]
    assert archive.name in (served / "index.html").read_text(encoding="utf-8")


def test_a_zip_of_another_version_in_the_folder_stops_the_index(builds, tmp_path):
    """A stale zip would be offered as an update or clash: no index, and the zip is named."""
    served, following, _, next_version = builds
    out = tmp_path / "dist"
    shutil.copytree(served, out)
    (stale,) = following.glob("*.zip")
    shutil.copy2(stale, out)
    result = subprocess.run([sys.executable, os.path.join(REPO, "tools", "build_dist.py"),
                             "--platform", "linux-x64", "--out", str(out),
                             "--cache", os.path.join(REPO, ".cache", "wheels")],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 1
    assert "repository index not written" in result.stderr, result.stderr
    assert stale.name in result.stderr
    assert not (out / "index.json").exists() and not (out / "index.html").exists()


def test_a_platform_that_fails_leaves_no_index(builds, tmp_path):
    """The old index goes as the run starts: it must not outlive the zips it lists."""
    served, _, _, _ = builds
    out = tmp_path / "dist"
    shutil.copytree(served, out)
    empty = tmp_path / "no-wheels"
    empty.mkdir()
    env = dict(os.environ, PIP_NO_INDEX="1", PIP_FIND_LINKS=str(empty))
    result = subprocess.run([sys.executable, os.path.join(REPO, "tools", "build_dist.py"),
                             "--platform", "windows-x64", "--out", str(out),
                             "--cache", str(tmp_path / "cache")],
                            capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 1
    assert "not built: windows-x64; no repository index written" in result.stderr, result.stderr
    assert not (out / "index.json").exists() and not (out / "index.html").exists()


def test_blender_installs_from_the_repository_and_upgrades(builds, tmp_path):
    served, following, version, next_version = builds
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender-user"))
    result = subprocess.run([sys.executable, os.path.abspath(__file__), str(served),
                             str(following), version, next_version],
                            capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    output = result.stdout[-4000:] + result.stderr[-4000:]
    assert result.returncode == 0, output
    assert "repository ok" in result.stdout.splitlines(), output


# --- run in a fresh Blender process ---------------------------------------------------------

def _listing():
    """What ``blender --command extension list`` prints: Blender's listing of the repositories."""
    from bl_pkg import bl_extension_cli

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert bl_extension_cli.subcmd_query.list(sync=False)
    return printed.getvalue()


def _listed(listing, status):
    return re.search(rf"^\s*{PKG_ID}{re.escape(status)}: \"Active Ragdoll\"", listing,
                     re.MULTILINE) is not None


def _installed_version(repo):
    with open(os.path.join(repo.directory, PKG_ID, "blender_manifest.toml"), "rb") as stream:
        return tomllib.load(stream)["version"]


def _quietly(operator, **properties):
    """Run an extension operator, keeping its download progress out of the output."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        result = operator(**properties)
    assert result == {"FINISHED"}, printed.getvalue()[-2000:]


def _publish(built, served):
    """Upload a new build: the served folder becomes what build_dist.py wrote."""
    shutil.rmtree(served)
    shutil.copytree(built, served)


def _step_repository(served, following, version, next_version):
    import bpy
    import addon_utils

    prefs = bpy.context.preferences
    assert not [r for r in prefs.extensions.repos if r.name == REPO_NAME], "a clean user folder"
    prefs.system.use_online_access = True
    url = "file://" + os.path.join(served, "index.json")
    assert bpy.ops.preferences.extension_repo_add(
        name=REPO_NAME, remote_url=url, type='REMOTE', use_sync_on_startup=True) == {"FINISHED"}
    repo_index = next(i for i, r in enumerate(prefs.extensions.repos) if r.remote_url == url)
    repo = prefs.extensions.repos[repo_index]
    module = f"bl_ext.{repo.module}.{PKG_ID}"

    _quietly(bpy.ops.extensions.repo_sync, repo_index=repo_index)
    assert _listed(_listing(), ""), _listing()
    _quietly(bpy.ops.extensions.package_install, repo_index=repo_index, pkg_id=PKG_ID,
             enable_on_install=True)
    assert module in prefs.addons and addon_utils.check(module)[1], "installed and enabled"
    assert _installed_version(repo) == version
    assert _listed(_listing(), " [installed]"), _listing()

    _publish(following, served)
    _quietly(bpy.ops.extensions.repo_sync, repo_index=repo_index)
    assert _listed(_listing(), f" [outdated: {version} -> {next_version}]"), _listing()
    _quietly(bpy.ops.extensions.package_upgrade_all)
    assert _installed_version(repo) == next_version
    assert module in prefs.addons and addon_utils.check(module)[1], "still enabled after it"
    assert _listed(_listing(), " [installed]"), _listing()

    bpy.ops.preferences.addon_disable(module=module)
    bpy.ops.extensions.package_uninstall(repo_directory=repo.directory, pkg_id=PKG_ID)
    assert not os.path.exists(os.path.join(repo.directory, PKG_ID))
    print("repository ok")


if __name__ == "__main__":
    _step_repository(*sys.argv[1:])
