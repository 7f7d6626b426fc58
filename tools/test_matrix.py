"""Run the whole test suite, slow tests included, on every supported Blender: ``make test-matrix``.

    python tools/test_matrix.py [--only 4.5] [pytest args ...]

Each Blender version gets its own venv under ``.venvs/`` (created on first use, refreshed when
pyproject.toml changes) with ``bpy`` at that version, the project's pinned MuJoCo and pytest.
Every version runs even if an earlier one fails; a table of results and times ends the run,
and the exit status is 1 if any version failed.
"""

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (label, bpy requirement, Python). 4.5 is the LTS studios use, 5.0 the primary version
# (also .venv's), the last one the newest 5.x on PyPI: bump it when a new one is released.
MATRIX = (
    ("4.5", "bpy==4.5.15", "3.11"),
    ("5.0", "bpy==5.0.1", "3.11"),
    ("5.3", "bpy==5.3.0", "3.13"),
)
# A hung Blender process must fail the run, not use up CI's time. The whole suite took 765 s
# on 4.5 and 884 s on 5.3 here (2 cores, 758 tests).
SUITE_TIMEOUT_S = 1500
# pytest, then Python's exit handlers (bpy's own clean-up among them), then exit without the
# C++ static destructors: in Blender 4.5's bpy module they deadlock when a Python operator or
# handler (a test's, or a bundled add-on's) is still registered at exit.
RUN_PYTEST = """
import atexit, os, sys
import pytest
code = int(pytest.main(sys.argv[1:]))
atexit._run_exitfuncs()
sys.stdout.flush()
sys.stderr.flush()
os._exit(code)
"""


def find_python(version):
    """An interpreter for Python ``version`` ("3.13"): on PATH, or one pyenv installed."""
    candidates = [shutil.which(f"python{version}")]
    root = os.environ.get("PYENV_ROOT", os.path.expanduser("~/.pyenv"))
    candidates += sorted(glob.glob(os.path.join(root, "versions", f"{version}*", "bin",
                                                f"python{version}")), reverse=True)
    candidates += [f"/usr/bin/python{version}", f"/usr/local/bin/python{version}"]
    check = f"import sys; assert sys.version_info[:2] == {tuple(map(int, version.split('.')))}"
    for candidate in filter(None, candidates):
        if subprocess.run([candidate, "-c", check], capture_output=True).returncode == 0:
            return candidate
    raise SystemExit(f"error: Python {version} not found (needed for the Blender matrix)")


def dev_requirements():
    """pyproject.toml's ``dev`` and ``cluster`` extras without the bpy pin (each venv has its
    own bpy)."""
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as stream:
        extras = tomllib.load(stream)["project"]["optional-dependencies"]
    return [r for r in extras["dev"] + extras["cluster"] if not re.match(r"bpy\b", r)]


def ensure_venv(label, requirement, python_version):
    """The venv for one Blender version, installed if missing or older than pyproject.toml."""
    venv = os.path.join(REPO, ".venvs", f"bpy{label}")
    python = os.path.join(venv, "bin", "python")
    stamp = os.path.join(venv, ".installed")
    pyproject = os.path.join(REPO, "pyproject.toml")
    if os.path.exists(stamp) and os.path.getmtime(stamp) >= os.path.getmtime(pyproject):
        return python
    if not os.path.exists(python):
        subprocess.run([find_python(python_version), "-m", "venv", venv], check=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    "-e", REPO, requirement, *dev_requirements()], check=True)
    with open(stamp, "w", encoding="utf-8"):
        pass
    return python


def run_suite(label, python, pytest_args):
    """Run pytest under ``python``; returns (passed, seconds, last line of pytest's output)."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=os.path.join(os.path.dirname(
        os.path.dirname(python)), "blender-user"))
    start = time.monotonic()
    try:
        result = subprocess.run([python, "-c", RUN_PYTEST, "-q", "-p", "no:cacheprovider",
                                 *pytest_args], cwd=REPO, env=env, capture_output=True,
                                text=True, timeout=SUITE_TIMEOUT_S)
    except subprocess.TimeoutExpired as expired:
        sys.stdout.write((expired.stdout or b"").decode(errors="replace")[-6000:])
        return False, time.monotonic() - start, f"timed out after {SUITE_TIMEOUT_S} s"
    seconds = time.monotonic() - start
    sys.stdout.write(result.stdout[-6000:])
    sys.stderr.write(result.stderr[-2000:])
    lines = result.stdout.strip().splitlines()
    return result.returncode == 0, seconds, (lines[-1] if lines else "no output")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", action="append", choices=[m[0] for m in MATRIX],
                        help="run only these Blender versions")
    args, pytest_args = parser.parse_known_args(argv)
    results = []
    for label, requirement, python_version in MATRIX:
        if args.only and label not in args.only:
            continue
        print(f"=== Blender {label} ({requirement}, Python {python_version})", flush=True)
        start = time.monotonic()
        python = ensure_venv(label, requirement, python_version)
        setup_s = time.monotonic() - start
        passed, test_s, summary = run_suite(label, python, pytest_args)
        results.append((label, requirement, python_version, passed, setup_s, test_s, summary))
    print("\nBlender  bpy           Python  result  set-up   tests    pytest")
    for label, requirement, python_version, passed, setup_s, test_s, summary in results:
        print(f"{label:<8} {requirement:<13} {python_version:<7} {'pass' if passed else 'FAIL':<7} "
              f"{setup_s:6.0f} s {test_s:6.0f} s  {summary}")
    return 0 if all(r[3] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
