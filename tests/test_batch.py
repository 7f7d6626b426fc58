"""batch JOBS.toml --out DIR: jobs on one pool, a manifest, unchanged jobs skipped."""

import json
import os
import shutil
import subprocess
import sys

import bpy
import pytest

from conftest import REPO, WALK_BLEND

from active_ragdoll.addon.cli.batch import plan_job, read_jobs

JOBS = """
[[job]]
name = "plain"
scene = "a.blend"
end = 30

[[job]]
name = "swept"
scene = "b.blend"
end = 30
[job.set]
kd = 14
[job.sweep]
kp = [700, 900]

[[job]]
name = "missing"
scene = "nowhere.blend"

[[job]]
name = "unknown"
scene = "a.blend"
[job.set]
not_a_setting = 1

[[job]]
name = "range"
scene = "a.blend"
[job.sweep]
load_mass_kg = [5, -1]

[[job]]
name = "no_such_armature"
scene = "a.blend"
end = 30
armatures = ["Nobody"]
"""


def batch(jobs_file, out):
    return subprocess.run([sys.executable, "-m", "active_ragdoll", "batch", str(jobs_file),
                           "--out", str(out)], capture_output=True, text=True, cwd=REPO,
                          timeout=600)


def outcomes(stdout):
    """{job: status} from the batch's summary lines."""
    found = {}
    for line in stdout.splitlines():
        name, separator, rest = line.partition(": ")
        if separator and rest.split(" ")[0] in ("ok", "skipped", "failed"):
            found[name] = rest.split(" ")[0]
    return found


def mtimes(folder):
    return {path: os.stat(path).st_mtime_ns for path in
            (os.path.join(root, name) for root, _, names in os.walk(folder) for name in names)
            if not path.endswith("manifest.json")}


def test_bad_jobs_are_named_before_anything_bakes(tmp_path):
    shutil.copy(WALK_BLEND, tmp_path / "a.blend")
    (tmp_path / "jobs.toml").write_text(JOBS)
    jobs = {job["name"]: job for job in read_jobs(str(tmp_path / "jobs.toml"))}
    variants, swept, arguments = plan_job(jobs["swept"] | {"scene": str(tmp_path / "a.blend")})
    assert swept and [v["kp"] for v in variants] == [700, 900]
    assert arguments == ["--end", "30", "--set", "kd=14.0"]
    for name, message in (("missing", "nowhere.blend' does not exist"),
                          ("unknown", "unknown setting 'not_a_setting'"),
                          ("range", "'load_mass_kg' is -1 kg: it must be between 0")):
        with pytest.raises(Exception, match=message):
            plan_job(jobs[name])


@pytest.mark.slow
def test_batch_skips_unchanged_jobs_and_fails_bad_ones_alone(tmp_path):
    for name in ("a", "b"):
        shutil.copy(WALK_BLEND, tmp_path / f"{name}.blend")
    jobs_file, out = tmp_path / "jobs.toml", tmp_path / "out"
    jobs_file.write_text(JOBS)

    first = batch(jobs_file, out)
    assert first.returncode == 1, first.stderr
    assert outcomes(first.stdout) == {"plain": "ok", "swept": "ok", "missing": "failed",
                                      "unknown": "failed", "range": "failed",
                                      "no_such_armature": "failed"}
    assert "No armature named 'Nobody'" in first.stdout
    assert "variants: 4/4 done" in first.stderr
    assert sorted(os.listdir(out)) == ["manifest.json", "plain", "swept"]
    assert sorted(os.listdir(out / "swept")) == ["swept.blend", "swept_sweep.json",
                                                 "swept_sweep_v1.json", "swept_sweep_v2.json"]
    with open(out / "manifest.json", encoding="utf-8") as stream:
        manifest = json.load(stream)["jobs"]
    assert manifest["plain"]["status"] == "ok"
    assert "does not exist" in manifest["missing"]["error"]
    baked = mtimes(out)

    second = batch(jobs_file, out)
    assert outcomes(second.stdout)["plain"] == outcomes(second.stdout)["swept"] == "skipped"
    assert "variants: 1/1 done" in second.stderr  # only the failed job runs again
    assert mtimes(out) == baked

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "b.blend"))
    bpy.context.scene["edited"] = 1
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "b.blend"))
    third = batch(jobs_file, out)
    assert outcomes(third.stdout)["plain"] == "skipped"
    assert outcomes(third.stdout)["swept"] == "ok"
    now = mtimes(out)
    assert all(now[path] == baked[path] for path in baked if "/plain/" in path)
    assert all(now[path] != baked[path] for path in baked if "/swept/" in path)
    assert not [name for _, _, names in os.walk(out) for name in names if ".tmp" in name]
