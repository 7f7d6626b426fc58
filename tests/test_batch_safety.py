"""batch never writes outside --out, keeps what finished when it is stopped, refuses a sweep
that explodes before it takes memory, and fails a job with a field of the wrong type alone."""

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc

import pytest

from conftest import REPO, WALK_BLEND

from active_ragdoll.addon.cli import batch
from active_ragdoll.addon.cli.batch import (MANIFEST, bake_jobs, job_outputs,
                                            keep_blend_in_file, output_list, plan_job,
                                            read_jobs, run_batch)
from active_ragdoll.addon.cli.command_base import UsageError
from active_ragdoll.addon.cli.commands import build_parser
from active_ragdoll.addon.cli.options import BatchOptions
from active_ragdoll.addon.variants import FOLDER_PREFIX, SweepUsageError

TEMPORARY = re.compile(r"\.[^/]+\.[a-z0-9_]{8}\.tmp(\.\w+)?@?")
LOCK = re.compile(r"\.[^/]+\.lock")
NAME_PIECES = ["walk", "a", "B", " ", "-", "_", "~", "*", "?", "$HOME", "%s", ":", "..", ".",
               "/", "\\", "C:", "//", "\x00", "\n", "\t", "\x1b", "\x7f", "\x85", "é", "名前",
               "😀", "\u202e", "\u200b", "manifest.json", "keep"]


def toml_string(text):
    """``text`` as a TOML basic string, every character that TOML could refuse escaped."""
    return '"' + "".join(
        c if " " <= c <= "~" and c not in '"\\' else f"\\U{ord(c):08X}" for c in text) + '"'


def random_names(seed, count, victim):
    """``count`` names from a seeded generator: separators, '..', absolute paths (into
    ``victim``), drive letters, control characters, unicode, empty and long ones."""
    generator = random.Random(seed)
    pieces = NAME_PIECES + [str(victim) + "/keep", str(victim), "/" + "x" * 5]
    names = []
    for _ in range(count):
        if generator.random() < 0.05:
            names.append(generator.choice(["a", "é", "."]) * generator.randint(150, 260))
        else:
            names.append("".join(generator.choice(pieces)
                                 for _ in range(generator.randint(0, 4))))
    return names


def is_plain(name):
    """The rule, written out independently of the code: a plain file name."""
    return (name not in ("", ".", "..") and not name.startswith(".")
            and "/" not in name and "\\" not in name
            and not any(ord(c) < 0x20 or 0x7f <= ord(c) <= 0x9f for c in name)
            and not (len(name) > 1 and name[1] == ":")
            and len(name.encode("utf-8")) <= 200 and name.casefold() != MANIFEST)


def write_jobs(path, jobs):
    """A jobs file of ``jobs`` ([{key: TOML text}])."""
    path.write_text("".join("[[job]]\n" + "".join(f"{key} = {value}\n"
                                                   for key, value in job.items()) + "\n"
                            for job in jobs), encoding="utf-8")


def tree(folder):
    """{relative path: bytes} of every file under ``folder`` (symlinks as their target)."""
    found = {}
    for root, folders, names in os.walk(folder):
        for name in names + [f for f in folders if os.path.islink(os.path.join(root, f))]:
            path = os.path.join(root, name)
            found[os.path.relpath(path, folder)] = (
                "-> " + os.readlink(path) if os.path.islink(path) else open(path, "rb").read())
    return found


def batch_args(jobs_file, out, **more):
    return BatchOptions(jobs_file=str(jobs_file), out=str(out), jobs=1, **more)


@pytest.fixture
def layout(tmp_path):
    """(jobs file, --out, victim folder): the scene beside the jobs file, a victim folder
    with files a bad name once overwrote, --out nested so that '..' has places to go."""
    shutil.copy(WALK_BLEND, tmp_path / "a.blend")
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.blend").write_bytes(b"the user's own .blend")
    (victim / "keep.json").write_text("{}")
    out = tmp_path / "deep" / "er" / "out"
    out.mkdir(parents=True)
    return tmp_path / "jobs.toml", out, victim


def test_every_job_name_that_is_not_a_plain_file_name_is_refused(layout):
    """Property over random names: read_jobs accepts exactly the plain file names, refuses the
    others naming the job, and an accepted name's outputs all resolve inside --out."""
    jobs_file, out, victim = layout
    names = random_names(26, 600, victim)
    assert sum(map(is_plain, names)) > 50 and sum(not is_plain(n) for n in names) > 300
    for name in names:
        write_jobs(jobs_file, [{"name": toml_string(name), "scene": '"a.blend"'}])
        if not is_plain(name):
            with pytest.raises(UsageError, match=r"Job 1 of .* has the name .*not a plain file"):
                read_jobs(str(jobs_file))
            continue
        [job] = read_jobs(str(jobs_file))
        assert job["name"] == name
        for swept, count in ((False, 1), (True, 3)):
            for path in output_list(job_outputs(str(out), name, swept, count)):
                resolved = os.path.realpath(path)
                assert os.path.commonpath([str(out), resolved]) == str(out), (name, path)
                assert os.path.dirname(os.path.dirname(resolved)) == str(out), (name, path)


@pytest.mark.parametrize("name, problem", [
    ("../victim/keep", "it has a path separator"), ("VICTIM/keep", "it is an absolute path"),
    ("..", "'..' is a folder"), (".", "'.' is a folder"), ("", "it is empty"),
    ("a\nb", r"it has a control character \(U\+000A\)"),
    ("C:keep", r"it starts with a drive \(C:\)"),
    ("manifest.json", "it is the name of the batch's manifest")])
def test_the_names_that_once_wrote_outside_out_are_refused_before_baking(layout, name,
                                                                        problem):
    jobs_file, out, victim = layout
    name = name.replace("VICTIM", str(victim))
    write_jobs(jobs_file, [{"name": toml_string(name), "scene": '"a.blend"', "end": 3},
                           {"name": '"fine"', "scene": '"a.blend"', "end": 3}])
    before = tree(jobs_file.parent)
    with pytest.raises(UsageError, match=rf"Job 1 of .* has the name .*: {problem}"):
        run_batch(batch_args(jobs_file, out))
    assert tree(jobs_file.parent) == before


def test_a_default_name_from_the_scene_is_checked_too(layout):
    jobs_file, out, _ = layout
    shutil.copy(WALK_BLEND, jobs_file.parent / "..blend")
    write_jobs(jobs_file, [{"scene": '"..blend"'}])
    with pytest.raises(UsageError, match=r"Job 1 .* gets from its scene the name '..blend'.*"
                                         r"starts with '\.'"):
        read_jobs(str(jobs_file))


@pytest.mark.parametrize("link", ["job folder", "output file", "manifest"])
def test_an_output_that_a_symlink_leads_outside_out_is_refused_before_baking(layout, link):
    jobs_file, out, victim = layout
    write_jobs(jobs_file, [{"name": '"keep"', "scene": '"a.blend"', "end": 3}])
    if link == "job folder":
        os.symlink(victim, out / "keep")
    elif link == "output file":
        (out / "keep").mkdir()
        os.symlink(victim / "keep.blend", out / "keep" / "keep.blend")
    else:
        os.symlink(victim / "keep.json", out / MANIFEST)
    before = tree(jobs_file.parent)
    with pytest.raises(UsageError, match=r"leads to '.*victim.*', outside --out"):
        run_batch(batch_args(jobs_file, out))
    assert tree(jobs_file.parent) == before


@pytest.mark.slow
def test_no_random_job_name_writes_outside_out(layout):
    """Property, end to end: a batch of each random name is refused before it bakes, or it
    bakes; either way nothing outside --out is created or changed, and every file it wrote
    resolves inside --out."""
    jobs_file, out, victim = layout
    root = jobs_file.parent
    neighbours = sorted(os.listdir(root.parent))
    inside = os.path.relpath(out, root) + os.sep

    def outside_out():
        return {path: data for path, data in tree(root).items()
                if not path.startswith(inside) and path != jobs_file.name}
    before = outside_out()
    accepted = ["名前 😀", "x..y", "a b", "walk\u202e"]
    for name in random_names(2026, 150, victim):
        write_jobs(jobs_file, [{"name": toml_string(name), "scene": '"a.blend"', "end": 3}])
        if is_plain(name):
            accepted.append(name)
            continue
        with pytest.raises(UsageError, match="not a plain file name"):
            run_batch(batch_args(jobs_file, out))
        assert outside_out() == before and not os.listdir(out), name
    accepted = list({name.casefold(): name for name in reversed(accepted)}.values())[-6:]
    write_jobs(jobs_file, [{"name": toml_string(name), "scene": '"a.blend"', "end": 3}
                           for name in accepted])
    assert run_batch(batch_args(jobs_file, out)) == 0
    assert outside_out() == before
    assert sorted(os.listdir(root.parent)) == neighbours
    for path in tree(out):
        resolved = os.path.realpath(out / path)
        assert os.path.commonpath([str(out), resolved]) == str(out)
    assert sorted(os.listdir(out)) == sorted(accepted + [MANIFEST])
    for name in accepted:
        assert sorted(os.listdir(out / name)) == [f"{name}.blend", f"{name}.json"]


WRONG_FIELDS = [
    ({"name": "5"}, r"name must be text \(a plain file name\), got 5 \(a whole number\)"),
    ({"scene": "5"}, r"scene must be the path of a \.blend file \(text\), got 5"),
    ({"armatures": "5"}, r"armatures must be an armature name or a list of names"),
    ({"armatures": "[5]"}, r"armatures must be .*, got \[5\] \(a list\)"),
    ({"start": "true"}, r"start must be a frame number .*, got True \(true/false\)"),
    ({"end": '"10"'}, r"end must be a frame number .*, got '10' \(text\)"),
    ({"end": "1979-05-27"}, r"end must be a frame number .*\(a date\)"),
    ({"set": "5"}, r"set must be a table \(\[job\.set\] key = value\), got 5"),
    ({"sweep": '"kp"'}, r"sweep must be a table \(\[job\.sweep\] key = \[values\]\)"),
    ({"set": "{kp = \"x\"}"}, r"Setting 'kp' is 'x': it must be a finite number"),
    ({"sweep": "{kp = [700, \"x\"]}"}, r"Setting 'kp' is 'x': it must be a finite number"),
    ({"sweep": "{kp = []}"}, r"sweep kp = \[\] has no values"),
]


def test_a_field_of_the_wrong_type_fails_its_own_job_naming_the_field(layout):
    jobs_file, _, _ = layout
    jobs = [{"name": f'"job{index}"', "scene": '"a.blend"'} | fields
            for index, (fields, _) in enumerate(WRONG_FIELDS)]
    write_jobs(jobs_file, jobs + [{"name": '"good"', "scene": '"a.blend"', "end": 3}])
    read = read_jobs(str(jobs_file))
    for job, (fields, message) in zip(read, WRONG_FIELDS):
        with pytest.raises(Exception, match=message) as raised:
            plan_job(job)
        assert not isinstance(raised.value, (TypeError, AttributeError)), fields
    variants, swept, arguments = plan_job(read[-1])
    assert (variants, swept, arguments) == ([{}], False, ["--end", "3"])


@pytest.mark.slow
def test_a_batch_with_wrong_types_bakes_its_good_jobs(layout):
    jobs_file, out, _ = layout
    write_jobs(jobs_file, [{"name": "5", "scene": '"a.blend"'},
                           {"name": '"arms"', "scene": '"a.blend"', "armatures": "5"},
                           {"name": '"good"', "scene": '"a.blend"', "end": 3}])
    result = subprocess.run([sys.executable, "-m", "active_ragdoll", "batch", str(jobs_file),
                             "--out", str(out)], capture_output=True, text=True, cwd=REPO,
                            timeout=300)
    assert result.returncode == 1, result.stderr
    lines = result.stdout.splitlines()
    assert "job 1: failed (name must be text (a plain file name), got 5 (a whole number))" in lines
    assert any(line.startswith("arms: failed (armatures must be") for line in lines)
    assert "good: ok (1 variant(s))" in lines
    assert sorted(os.listdir(out / "good")) == ["good.blend", "good.json"]


def test_a_sweep_that_explodes_is_refused_from_its_lengths_before_memory_is_used(layout):
    jobs_file, _, _ = layout
    axis = "[" + ", ".join(str(400 + index) for index in range(100)) + "]"
    write_jobs(jobs_file, [{"scene": '"a.blend"',
                            "sweep": f"{{kp = {axis}, kd = {axis.replace('4', '1')}, "
                                     f"max_torque_nm = {axis}}}"}])
    [job] = read_jobs(str(jobs_file))
    tracemalloc.start()
    started = time.perf_counter()
    try:
        with pytest.raises(SweepUsageError, match=r"1000000 variants .*add --yes"):
            plan_job(job)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5_000_000 and time.perf_counter() - started < 2


def test_a_batch_job_of_more_than_1000_variants_needs_yes(layout):
    jobs_file, _, _ = layout
    write_jobs(jobs_file, [{"scene": '"a.blend"',
                            "sweep": "{kp = [%s], kd = [%s], max_torque_nm = [100, 200, 300, "
                                     "350, 400, 450, 500, 550, 600, 650, 700]}"
                                     % (", ".join(str(500 + i) for i in range(10)),
                                        ", ".join(str(5 + i) for i in range(10)))}])
    [job] = read_jobs(str(jobs_file))
    with pytest.raises(SweepUsageError, match=r"1100 variants"):
        plan_job(job)
    variants, swept, _ = plan_job(job, confirmed=True)
    assert swept and len(variants) == 1100
    args = build_parser().parse_args(["batch", str(jobs_file), "--out", "o", "--yes"])
    assert args.yes


def test_a_finished_variant_waits_in_a_file_not_in_memory(tmp_path):
    result = {"blend": b"B" * 1000, "report": b"{}", "seconds": 1.0}
    keep_blend_in_file(result, str(tmp_path / "v.blend"))
    assert "blend" not in result
    assert open(result["blend_file"], "rb").read() == b"B" * 1000


@pytest.mark.slow
def test_the_parent_holds_no_finished_job_in_memory(layout, monkeypatch):
    """While it bakes, the batch's own process (traced by tracemalloc) holds no more than
    about one variant's .blend: each is in a file as soon as it is baked, and in --out as its
    job ends (it once kept every job's bytes until the end)."""
    jobs_file, out, _ = layout
    names = [f"shot{index}" for index in range(5)]
    write_jobs(jobs_file, [{"name": f'"{name}"', "scene": '"a.blend"', "end": 3}
                           for name in names])
    baking = {}

    def traced(*args):
        tracemalloc.reset_peak()
        baking["start"] = tracemalloc.get_traced_memory()[0]
        bake_jobs(*args)
        baking["peak"] = tracemalloc.get_traced_memory()[1] - baking["start"]
    monkeypatch.setattr(batch, "bake_jobs", traced)
    tracemalloc.start()
    try:
        assert run_batch(batch_args(jobs_file, out)) == 0
    finally:
        tracemalloc.stop()
    blend_bytes = max(os.path.getsize(out / name / f"{name}.blend") for name in names)
    assert baking["peak"] < 2.5 * blend_bytes, (baking, blend_bytes)


def _batch_process(jobs_file, out):
    return subprocess.Popen([sys.executable, "-m", "active_ragdoll", "batch", str(jobs_file),
                             "--out", str(out), "--jobs", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)


def _finished(out):
    try:
        with open(out / MANIFEST, encoding="utf-8") as stream:
            jobs = json.load(stream)["jobs"]
    except (OSError, ValueError):
        return {}
    return {name: entry for name, entry in jobs.items() if entry["status"] == "ok"}


@pytest.mark.slow
@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_a_stopped_batch_keeps_its_finished_jobs_and_resumes(layout, signum, status):
    jobs_file, out, _ = layout
    names = [f"shot{index}" for index in range(5)]
    jobs = [{"name": f'"{name}"', "scene": '"a.blend"', "end": 4} for name in names]
    jobs[1]["sweep"] = "{kp = [700, 900]}"
    write_jobs(jobs_file, jobs)
    scene = (jobs_file.parent / "a.blend").read_bytes()

    process = _batch_process(jobs_file, out)
    deadline = time.monotonic() + 240
    while len(_finished(out)) < 2 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == status, stdout + stderr
    assert "batch: stopped;" in stderr and "run the same command again" in stderr

    finished = _finished(out)
    assert 2 <= len(finished) < len(names), stderr
    for name, entry in finished.items():
        assert all((out / path).is_file() for path in entry["outputs"])
        report = json.loads((out / name / f"{name}.json").read_text()) if name != "shot1" else \
            json.loads((out / name / f"{name}_sweep.json").read_text())
        assert report["output_blend"] == str(out / name / f"{name}.blend")
    for name in set(names) - set(finished):
        assert not (out / name).exists() or not os.listdir(out / name), name
    left = [path for path in tree(out) if TEMPORARY.search(path) or LOCK.search(path)]
    assert not left, left
    assert not [entry for entry in os.listdir(tempfile.gettempdir())
                if entry.startswith(f"{FOLDER_PREFIX}{process.pid}-")]
    assert (jobs_file.parent / "a.blend").read_bytes() == scene
    kept = {path: os.stat(out / path).st_mtime_ns
            for entry in finished.values() for path in entry["outputs"]}

    again = _batch_process(jobs_file, out)
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, stdout + stderr
    assert f"{len(finished)} job(s) finished earlier" in stdout
    lines = stdout.splitlines()
    for name in names:
        status = "skipped" if name in finished else "ok"
        assert any(line.startswith(f"{name}: {status} (") for line in lines), (name, stdout)
    assert {path: os.stat(out / path).st_mtime_ns for path in kept} == kept
    assert sorted(_finished(out)) == names
