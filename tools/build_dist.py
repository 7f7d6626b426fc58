"""Build the installable extension: one zip per platform, with MuJoCo's wheels inside.

    python tools/build_dist.py [--out dist] [--platform linux-x64 ...] [--cache .cache/wheels]

For each platform this downloads (once, into the cache) the unmodified PyPI wheels that
``import mujoco`` needs for every Python that Blender ships (3.11 for 4.5 LTS and 5.0, 3.13
for 5.1+), stages a copy of the extension with a manifest that declares that one platform and
its wheels, builds it with Blender's own builder (``blender_ext.py build --split-platforms``,
inside the bpy module), validates the zip with Blender's validator and checks that its wheels
match the declared platform. numpy is not bundled: Blender ships it.

When every platform is built, the output folder is also an extension repository that Blender
can install and update from: ``index.json`` (and an ``index.html`` listing) written by Blender's
own generator (``blender_ext.py server-generate``) for the zips in it. Serve the folder from any
static web host and add the URL of its ``index.json`` in Blender (see the README).

Only ``mujoco-core`` is bundled: since MuJoCo 4 the ``mujoco`` wheel holds metadata only, and
its other requirements (glfw, pyopengl, mujoco-studio) are for MuJoCo's own viewer.

Every platform is attempted; the exit status is 1 if any could not be built, and the message
names the platform and the wheel that is missing. Then no index is written (an old one is
removed when the run starts), so a folder with missing platforms is never published as a
repository.
"""

import argparse
import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Blender platform -> the pip platform tag of the newest system Blender 4.5+ supports there.
PLATFORM_TAGS = {
    "linux-x64": "manylinux_2_28_x86_64",
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_11_0_arm64",
    "macos-x64": "macosx_11_0_x86_64",
}
# Blender's Python versions: 4.5 LTS and 5.0 use 3.11, 5.1 and newer 3.13.
PYTHON_VERSIONS = ("3.11", "3.13")
# Copied into the staging folder; everything else in the manifest's exclude list is left out
# by Blender's builder anyway, these are just too big to copy.
STAGE_IGNORE = (".git", ".venv", ".venvs", ".cache", "dist", "out", "__pycache__",
                "*.egg-info", ".pytest_cache")
# What Blender's generator writes into the repository folder.
INDEX_FILES = ("index.json", "index.html")


class DistError(Exception):
    """A platform that cannot be built, with the reason."""


def mujoco_version():
    """The MuJoCo version the project pins in pyproject.toml (``mujoco==X``)."""
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as stream:
        dependencies = tomllib.load(stream)["project"]["dependencies"]
    for requirement in dependencies:
        match = re.fullmatch(r"mujoco\s*==\s*([\w.]+)", requirement)
        if match:
            return match.group(1)
    raise DistError("pyproject.toml does not pin mujoco (expected 'mujoco==X.Y.Z')")


def blender_ext_path():
    """Blender's extension builder/validator, shipped inside the bpy module of this Python."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise DistError(f"the bpy module is not installed for {sys.executable}")
    bpy_dir = spec.submodule_search_locations[0]
    for version in sorted(os.listdir(bpy_dir), reverse=True):
        path = os.path.join(bpy_dir, version, "scripts", "addons_core", "bl_pkg", "cli",
                            "blender_ext.py")
        if os.path.isfile(path):
            return path
    raise DistError(f"Blender's extension tool (blender_ext.py) not found under {bpy_dir}")


def load_blender_ext(path):
    """Blender's builder as a module, for its own wheel -> platform mapping."""
    spec = importlib.util.spec_from_file_location("_blender_ext", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _wheel_name(filename):
    """(normalised distribution name, version, python tag, abi tag, platform tags)."""
    parts = filename[:-len(".whl")].split("-")
    name, version, python_tag, abi_tag, platform_tag = parts[0], parts[1], *parts[-3:]
    return name.lower().replace("-", "_"), version, python_tag, abi_tag, platform_tag.split(".")


def fetch_wheel(platform, python_version, requirement, cache):
    """Path of the PyPI wheel for ``requirement`` on ``platform``/``python_version``.

    Looks in ``cache`` first, downloads with pip otherwise. Raises DistError naming the
    platform if PyPI has no such wheel.
    """
    name, _, version = requirement.partition("==")
    abi = "cp" + python_version.replace(".", "")
    folder = os.path.join(cache, platform, abi)
    prefix = f"{name.lower().replace('-', '_')}-{version}-"
    cached = sorted(f for f in os.listdir(folder) if f.lower().startswith(prefix)
                    and f.endswith(".whl")) if os.path.isdir(folder) else []
    if cached:
        return os.path.join(folder, cached[0])
    os.makedirs(folder, exist_ok=True)
    command = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps",
               "--disable-pip-version-check", "--only-binary=:all:",
               "--platform", PLATFORM_TAGS[platform], "--python-version", python_version,
               "--implementation", "cp", "--abi", abi, "--dest", folder, requirement]
    result = subprocess.run(command, capture_output=True, text=True)
    downloaded = [f for f in os.listdir(folder) if f.lower().startswith(prefix)]
    if result.returncode != 0 or not downloaded:
        detail = result.stderr.strip().splitlines()
        raise DistError(
            f"no wheel '{requirement}' on PyPI for {platform} (Python {python_version}, "
            f"pip platform {PLATFORM_TAGS[platform]}, ABI {abi})"
            + (f": {detail[-1]}" if detail else ""))
    return os.path.join(folder, downloaded[0])


def stage_source(stage, platform, wheels):
    """Copy the extension to ``stage`` with a manifest declaring ``platform`` and ``wheels``."""
    shutil.copytree(REPO, stage, ignore=shutil.ignore_patterns(*STAGE_IGNORE))
    wheel_dir = os.path.join(stage, "wheels")
    os.makedirs(wheel_dir, exist_ok=True)
    for wheel in wheels:
        shutil.copy2(wheel, wheel_dir)
    manifest_path = os.path.join(stage, "blender_manifest.toml")
    with open(manifest_path, encoding="utf-8") as stream:
        lines = stream.read().splitlines(keepends=True)
    with open(manifest_path, "rb") as stream:
        if {"platforms", "wheels"} & set(tomllib.load(stream)):
            raise DistError("blender_manifest.toml must not declare platforms or wheels: "
                            "tools/build_dist.py adds them per platform")
    first_table = next(i for i, line in enumerate(lines) if line.startswith("["))
    listed = "".join(f'  "./wheels/{os.path.basename(w)}",\n' for w in wheels)
    added = (f'# Added by tools/build_dist.py for this zip.\nplatforms = ["{platform}"]\n'
             f"wheels = [\n{listed}]\n\n")
    lines.insert(first_table, added)
    with open(manifest_path, "w", encoding="utf-8") as stream:
        stream.writelines(lines)


def run_blender_ext(blender_ext, *args):
    result = subprocess.run([sys.executable, blender_ext, *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise DistError(f"blender_ext.py {args[0]} failed:\n{result.stdout}{result.stderr}")
    return result.stdout


def check_zip(archive, platform, wheels, blender_ext_module):
    """The zip declares ``platform``, holds exactly ``wheels`` unmodified, and they fit it."""
    with zipfile.ZipFile(archive) as package:
        manifest = tomllib.loads(package.read("blender_manifest.toml").decode("utf-8"))
        if manifest.get("platforms") != [platform]:
            raise DistError(f"{archive}: declares platforms {manifest.get('platforms')}, "
                            f"expected ['{platform}']")
        listed = sorted(os.path.basename(w) for w in manifest.get("wheels", []))
        inside = sorted(os.path.basename(n) for n in package.namelist() if n.endswith(".whl"))
        expected = sorted(os.path.basename(w) for w in wheels)
        if not listed == inside == expected:
            raise DistError(f"{archive}: wheels listed {listed}, inside {inside}, "
                            f"expected {expected}")
        for wheel in wheels:
            data = package.read("wheels/" + os.path.basename(wheel))
            with open(wheel, "rb") as stream:
                if hashlib.sha256(data).digest() != hashlib.sha256(stream.read()).digest():
                    raise DistError(f"{archive}: {os.path.basename(wheel)} differs from PyPI's")
    abis = set()
    for filename in inside:
        _, _, _, abi_tag, platform_tags = _wheel_name(filename)
        fits = {p for tag in platform_tags if tag != "any"
                for p in blender_ext_module.blender_platforms_from_wheel_platform(tag)}
        if "any" not in platform_tags and platform not in fits:
            raise DistError(f"{archive}: {filename} is for {sorted(fits)}, not {platform}")
        abis.add(abi_tag)
    missing = {"cp" + v.replace(".", "") for v in PYTHON_VERSIONS} - abis
    if missing:
        raise DistError(f"{archive}: no MuJoCo wheel for {sorted(missing)} on {platform}")


def build_platform(platform, out, cache, blender_ext, blender_ext_module, requirement):
    """Build, validate and check the zip of one platform; returns its path."""
    wheels = [fetch_wheel(platform, v, requirement, cache) for v in PYTHON_VERSIONS]
    with tempfile.TemporaryDirectory(prefix="ragdoll-dist-") as temporary:
        stage = os.path.join(temporary, "src")
        stage_source(stage, platform, wheels)
        built = os.path.join(temporary, "out")
        os.makedirs(built)
        run_blender_ext(blender_ext, "build", "--source-dir", stage, "--output-dir", built,
                        "--split-platforms")
        (name,) = os.listdir(built)
        archive = os.path.join(out, name)
        shutil.move(os.path.join(built, name), archive)
    run_blender_ext(blender_ext, "validate", archive)
    check_zip(archive, platform, wheels, blender_ext_module)
    return archive


def _zip_version(archive):
    """(id, version) from the manifest inside an extension zip; None if it is not one."""
    try:
        with zipfile.ZipFile(archive) as package:
            manifest = tomllib.loads(package.read("blender_manifest.toml").decode("utf-8"))
        return manifest["id"], manifest["version"]
    except (zipfile.BadZipFile, KeyError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None


def remove_index(out):
    """Remove the repository index from ``out`` (a folder that must not be published)."""
    for name in INDEX_FILES:
        path = os.path.join(out, name)
        if os.path.exists(path):
            os.remove(path)


def write_index(out, archives, blender_ext):
    """Write ``out``'s repository index with Blender's generator; returns its path.

    ``archives`` are the zips this run built. The index lists every zip in ``out``, so any
    other zip there (another version, which Blender would offer as an update or reject as a
    duplicate, or no extension at all) raises DistError, as does any error or warning of the
    generator.
    """
    package_id, version = _zip_version(archives[0])
    stale = sorted(name for name in os.listdir(out) if name.endswith(".zip")
                   and _zip_version(os.path.join(out, name)) != (package_id, version))
    if stale:
        raise DistError(f"{out} holds zips that are not {package_id} {version}: "
                        f"{', '.join(stale)}; remove them (make dist does) so the repository "
                        "index lists one version")
    output = run_blender_ext(blender_ext, "server-generate", "--repo-dir", out, "--html",
                             "--output-type", "JSON")
    messages = [json.loads(line) for line in output.splitlines() if line.strip()]
    problems = [f"{kind}: {message}" for kind, message in messages if kind != "STATUS"]
    if problems:
        raise DistError("Blender's repository generator refused the folder:\n"
                        + "\n".join(problems))
    return os.path.join(out, INDEX_FILES[0])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=os.path.join(REPO, "dist"), help="output folder")
    parser.add_argument("--cache", default=os.path.join(REPO, ".cache", "wheels"),
                        help="downloaded wheels (reused when present)")
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORM_TAGS),
                        help="build only these platforms (default: all)")
    args = parser.parse_args(argv)
    platforms = args.platform or list(PLATFORM_TAGS)
    os.makedirs(args.out, exist_ok=True)
    # An old index must not outlive the zips it describes, whatever stops this run.
    remove_index(args.out)
    try:
        requirement = f"mujoco-core=={mujoco_version()}"
        blender_ext = blender_ext_path()
        module = load_blender_ext(blender_ext)
    except DistError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    failed = []
    archives = []
    for platform in platforms:
        try:
            archive = build_platform(platform, args.out, args.cache, blender_ext, module,
                                     requirement)
        except DistError as error:
            failed.append(platform)
            print(f"error: {platform}: {error}", file=sys.stderr)
            continue
        archives.append(archive)
        size_mb = os.path.getsize(archive) / 1e6
        print(f"{platform}: {os.path.relpath(archive)} ({size_mb:.1f} MB), validated")
    if failed:
        print(f"error: not built: {', '.join(failed)}; no repository index written",
              file=sys.stderr)
        return 1
    try:
        index = write_index(args.out, archives, blender_ext)
    except DistError as error:
        remove_index(args.out)
        print(f"error: repository index not written: {error}", file=sys.stderr)
        return 1
    print(f"repository: {os.path.relpath(index)} and index.html, for the zips in "
          f"{os.path.relpath(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
