"""The command line never destroys an input, never leaves half an output, and always ends
with one error line: run as a user runs it (separate processes, real files, real signals)."""

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

from conftest import REPO, WALK_BLEND
from slow_cases import all_but_first_slow

from active_ragdoll.physics.setting_tables import ALL_SETTINGS

BAKE_RANGE = ("--start", "1", "--end", "10")
TEMPORARY = re.compile(r"\.[^/]+\.[a-z0-9_]{8}\.tmp(\.\w+)?@?")
LOCK = re.compile(r"\.[^/]+\.lock")


def command(*args):
    return [sys.executable, "-m", "active_ragdoll", *args]


def cli(*args, cwd=REPO):
    return subprocess.run(command(*args), capture_output=True, text=True, cwd=cwd, timeout=300)


def popen(*args):
    return subprocess.Popen(command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=REPO)


def error_lines(stderr):
    return [line for line in stderr.splitlines() if line.startswith("error:")]


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def assert_consistent_pair(blend, report_path):
    """The report describes exactly this .blend (its checksum), or neither file exists."""
    if not blend.exists() and not report_path.exists():
        return None
    report = json.loads(report_path.read_text())
    assert report["output_blend"] == str(blend)
    assert report["output_blend_sha256"] == sha256(blend)
    return report


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "IN.blend"
    shutil.copy(WALK_BLEND, path)
    return path


def same_path_cases(tmp_path, scene):
    report = tmp_path / "R.json"
    report.write_text("{}")
    (tmp_path / "link.blend").symlink_to(scene)
    os.link(scene, tmp_path / "hard.blend")
    return {
        "bake --out": (["bake", str(scene), "--out", str(scene)], scene, scene),
        "bake --report": (["bake", str(scene), "--report", str(scene)], scene, scene),
        "bake --report is --out": (["bake", str(scene), "--out", str(tmp_path / "X.blend"),
                                    "--report", str(tmp_path / "X.blend")], None, None),
        "bake symlink": (["bake", str(scene), "--out", str(tmp_path / "link.blend")],
                         scene, tmp_path / "link.blend"),
        "bake hard link": (["bake", str(scene), "--out", str(tmp_path / "hard.blend")],
                           scene, tmp_path / "hard.blend"),
        "bake relative": (["bake", "IN.blend", "--out", "./sub/../IN.blend"], scene, None),
        "bake --sweep": (["bake", str(scene), "--sweep", "kp=500,900", "--out", str(scene)],
                         scene, scene),
        "export-mjcf": (["export-mjcf", str(scene), "--out", str(scene)], scene, scene),
        "render": (["render", "IN.blend", "--out", str(scene)], scene, scene),
        "plot": (["plot", str(report), "--out", "R.json"], report, report),
    }


@pytest.mark.parametrize("case", ["bake --out", "bake symlink", *(
    pytest.param(case, marks=pytest.mark.slow) for case in (
        "bake --report", "bake --report is --out", "bake hard link", "bake relative",
        "bake --sweep", "export-mjcf", "render", "plot"))])
def test_an_output_that_is_an_input_or_another_output_is_refused(tmp_path, scene, case):
    (tmp_path / "sub").mkdir()
    args, kept, named = same_path_cases(tmp_path, scene)[case]
    before = {path.name: path.read_bytes() for path in tmp_path.iterdir() if path.is_file()}
    result = cli(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = error_lines(result.stderr)
    assert len(lines) == 1 and "is the same file as" in lines[0], result.stderr
    if named is not None:
        assert str(named) in lines[0] or os.path.basename(named) in lines[0]
    assert {path.name: path.read_bytes() for path in tmp_path.iterdir()
            if path.is_file()} == before, "nothing was written or changed"
    if kept is not None:
        assert kept.read_bytes() == before[kept.name]


def _tree(folder):
    """{relative path: bytes} of every file under ``folder``."""
    return {os.path.relpath(os.path.join(root, name), folder):
            open(os.path.join(root, name), "rb").read()
            for root, _, names in os.walk(folder) for name in names}


@pytest.mark.parametrize("layout", ["own scene", "another job's scene"])
def test_batch_refuses_an_output_that_is_a_scene_before_baking(tmp_path, layout):
    """A scene kept under --out as NAME/NAME.blend is where the job NAME writes its bake:
    the batch once baked over it (exit 0)."""
    (tmp_path / "out" / "walk").mkdir(parents=True)
    shutil.copy(WALK_BLEND, tmp_path / "out" / "walk" / "walk.blend")
    jobs = '[[job]]\nscene = "out/walk/walk.blend"\nend = 5\n'
    if layout == "another job's scene":
        shutil.copy(WALK_BLEND, tmp_path / "other.blend")
        jobs = ('[[job]]\nname = "walk"\nscene = "other.blend"\nend = 5\n\n'
                '[[job]]\nname = "second"\nscene = "out/walk/walk.blend"\nend = 5\n')
    (tmp_path / "jobs.toml").write_text(jobs)
    before = _tree(tmp_path)
    result = cli("batch", str(tmp_path / "jobs.toml"), "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stdout + result.stderr
    [line] = error_lines(result.stderr)
    scene_of = "walk" if layout == "own scene" else "second"
    assert (f"an output of job 'walk' '{tmp_path / 'out' / 'walk' / 'walk.blend'}' is the "
            f"same file as the scene of job '{scene_of}'") in line
    assert _tree(tmp_path) == before, "nothing was baked, written or changed"


def test_a_scene_named_like_a_temporary_file_survives_its_bake(tmp_path):
    scene = tmp_path / "foo.part.blend"
    shutil.copy(WALK_BLEND, scene)
    original = scene.read_bytes()
    result = cli("bake", str(scene), *BAKE_RANGE, "--out", str(tmp_path / "foo.blend"))
    assert result.returncode == 0, result.stderr
    assert scene.read_bytes() == original
    assert sorted(os.listdir(tmp_path)) == ["foo.blend", "foo.part.blend"]


@pytest.mark.slow
def test_two_bakes_to_one_out_leave_one_runs_consistent_pair(tmp_path):
    blend, report_path = tmp_path / "out.blend", tmp_path / "out.json"
    runs = {kp: popen("bake", WALK_BLEND, *BAKE_RANGE, "--out", str(blend), "--report",
                      str(report_path), "--set", f"kp={kp}") for kp in (500, 900)}
    finished = {kp: (run.wait(timeout=300), run.stderr.read()) for kp, run in runs.items()}
    winners = [kp for kp, (status, _) in finished.items() if status == 0]
    losers = [kp for kp, (status, _) in finished.items() if status != 0]
    assert winners, finished
    for kp in losers:
        status, stderr = finished[kp]
        assert status == 1 and error_lines(stderr) == [
            line for line in stderr.splitlines() if "is writing" in line], stderr
        assert "another bake" in stderr and str(blend) in stderr
    report = assert_consistent_pair(blend, report_path)
    assert report["settings"]["kp"] in winners
    if losers:
        assert report["settings"]["kp"] == winners[0]
    assert sorted(os.listdir(tmp_path)) == ["out.blend", "out.json"]


def _signal_during_save(tmp_path, signum):
    """Start a bake, send ``signum`` once its first output file appears (the save), and
    return (exit status, stderr, the folder's names)."""
    blend, report_path = tmp_path / "out.blend", tmp_path / "out.json"
    run = popen("bake", WALK_BLEND, *BAKE_RANGE, "--out", str(blend), "--report",
                str(report_path))
    deadline = time.monotonic() + 120
    while not [name for name in os.listdir(tmp_path) if not LOCK.fullmatch(name)]:
        assert run.poll() is None, "the bake ended before it wrote anything"
        assert time.monotonic() < deadline
        time.sleep(0.001)
    run.send_signal(signum)
    _, stderr = run.communicate(timeout=120)
    return run.returncode, stderr, sorted(os.listdir(tmp_path))


@pytest.mark.slow
@pytest.mark.parametrize("signum, status, message", [
    (signal.SIGINT, 130, "error: interrupted"), (signal.SIGTERM, 143, "error: terminated")])
def test_sigint_and_sigterm_during_the_save_exit_cleanly_and_leave_nothing(
        tmp_path, signum, status, message):
    code, stderr, names = _signal_during_save(tmp_path, signum)
    assert code == status, stderr
    assert error_lines(stderr) == [message] and "Traceback" not in stderr
    assert stderr.splitlines()[-1] == message
    assert names in ([], ["out.blend", "out.json"])
    assert_consistent_pair(tmp_path / "out.blend", tmp_path / "out.json")


@pytest.mark.slow
def test_sigkill_during_the_save_leaves_only_hidden_temporaries_then_a_bake_clears_them(
        tmp_path):
    code, _, names = _signal_during_save(tmp_path, signal.SIGKILL)
    assert code == -signal.SIGKILL
    visible = [name for name in names if not name.startswith(".")]
    assert visible in ([], ["out.blend", "out.json"])
    assert_consistent_pair(tmp_path / "out.blend", tmp_path / "out.json")
    assert all(TEMPORARY.fullmatch(name) or LOCK.fullmatch(name)
               for name in names if name.startswith(".")), names
    again = cli("bake", WALK_BLEND, *BAKE_RANGE, "--out", str(tmp_path / "out.blend"),
                "--report", str(tmp_path / "out.json"))
    assert again.returncode == 0, again.stderr
    assert sorted(os.listdir(tmp_path)) == ["out.blend", "out.json"]


@pytest.mark.slow
@pytest.mark.parametrize("moment", ["importing", "loading", "simulating"])
def test_ctrl_c_at_any_moment_exits_130_with_one_line(tmp_path, moment):
    run = popen("bake", os.path.join(REPO, "sample_scenes", "lift_carry.blend"),
                "--out", str(tmp_path / "out.blend"), "--report", str(tmp_path / "out.json"))
    if moment == "simulating":
        seen = ""
        while "simulating" not in seen:
            character = run.stderr.read(1)
            assert character, f"the bake ended first: {seen}"
            seen += character
    else:
        time.sleep(0.3 if moment == "importing" else 0.7)
    assert run.poll() is None
    run.send_signal(signal.SIGINT)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 130, stderr
    assert error_lines(stderr) == ["error: interrupted"] and "Traceback" not in stderr
    assert stderr.splitlines()[-1] == "error: interrupted"
    assert os.listdir(tmp_path) == []


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs mounted in tmp_path (skipped where this process may not mount)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {made.stderr.strip()}")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def _fill(disk, free_bytes):
    """Fill ``disk`` up to ``free_bytes`` (rounded up to whole pages) of free space."""
    total = shutil.disk_usage(disk).free
    pages = -(-free_bytes // 4096)
    (disk / "filler").write_bytes(b"\0" * (total - pages * 4096))


@pytest.mark.slow
@pytest.mark.parametrize("failing", ["blend", "report"])
def test_disk_full_gives_one_error_line_and_leaves_nothing(tmp_path, small_disk, failing):
    """The blend (about 350 KB) or the report (about 16 KB) does not fit on the small disk.
    For the report the blend goes to the roomy disk: Blender 4.5 writes the same bake's blend
    a few KB larger or smaller from run to run, so a disk left room for one measured blend
    and not for the report was sometimes too small for the blend itself."""
    args = ("bake", WALK_BLEND, "--start", "1", "--end", "30")
    _fill(small_disk, 100_000 if failing == "blend" else 4096)
    folder = small_disk if failing == "blend" else tmp_path
    blend, report_path = folder / "out.blend", small_disk / "out.json"
    result = cli(*args, "--out", str(blend), "--report", str(report_path))
    assert result.returncode == 1, result.stderr
    named = blend if failing == "blend" else report_path
    assert error_lines(result.stderr) == [
        f"error: Cannot write '{named}': disk full: free some space or write elsewhere"]
    assert "Traceback" not in result.stderr
    assert os.listdir(small_disk) == ["filler"]
    assert not blend.exists(), "no blend without its report"


# Each case is a CLI process (about 1 s): make test runs the first two.
@pytest.mark.parametrize("setting, message", all_but_first_slow([
    ("ball_speed_ms=0", "Setting 'ball_speed_ms' is 0 m/s: it must be above 0"),
    ("ball_radius_m=-1", "it must be above 0"),
    ("load_mass_kg=-1", "Setting 'load_mass_kg' is -1 kg: it must be between 0 and 10000"),
    ("ball_launch_frame=2.5", "it must be a whole number"),
    ("balance_threshold_ns=x", "it must be a number"),
    ("kp=-4", "between"),
    ("kd=inf", "finite"),
]))
def test_every_bad_set_value_is_a_usage_error(tmp_path, setting, message):
    out = tmp_path / "out.blend"
    result = cli("bake", WALK_BLEND, *BAKE_RANGE, "--out", str(out), "--set", setting)
    assert result.returncode == 2, result.stderr
    assert len(error_lines(result.stderr)) == 1 and message in result.stderr
    assert not list(tmp_path.iterdir())


def test_the_unknown_setting_message_lists_every_key():
    result = cli("bake", WALK_BLEND, "--set", "stiffness=3")
    assert result.returncode == 2
    [line] = error_lines(result.stderr)
    listed = line.split("known settings: ")[1].split(" (see --help)")[0].split(", ")
    assert listed == [setting.name for setting in ALL_SETTINGS]
    assert {"kp", "physics_hz", "ball_speed_ms", "load_mass_kg", "drag_coefficient"} <= set(listed)


@pytest.mark.slow
def test_an_unexpected_error_is_one_line_and_debug_shows_its_traceback(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    result = cli("plot", str(deep), "--out", str(tmp_path / "plot.png"))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "error: RecursionError: maximum recursion depth exceeded while decoding a JSON array "
        "from a unicode string"]
    for args in (("--debug", "plot", str(deep)), ("plot", str(deep), "--debug")):
        debug = cli(*args, "--out", str(tmp_path / "plot.png"))
        assert debug.returncode == 1
        assert "Traceback (most recent call last)" in debug.stderr
        assert debug.stderr.strip().splitlines()[-1].startswith("RecursionError")
    assert sorted(os.listdir(tmp_path)) == ["deep.json"]


def _write_text(text):
    def write(path):
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(text)
    return write


@pytest.mark.parametrize("before", ["file", "symlink", "nothing"])
def test_a_failed_second_rename_puts_the_first_output_back(tmp_path, before):
    from active_ragdoll.addon.safe_output import OutputFiles
    from active_ragdoll.physics import RagdollError

    blend, report = tmp_path / "out.blend", tmp_path / "out.json"
    if before == "file":
        blend.write_text("old blend")
    elif before == "symlink":
        (tmp_path / "elsewhere.blend").write_text("old blend")
        blend.symlink_to("elsewhere.blend")
    with OutputFiles([blend, report], "bake") as files:
        files.write(blend, _write_text("new blend"))
        files.write(report, _write_text("new report"))
        report.mkdir()
        (report / "inside").write_text("")
        with pytest.raises(RagdollError, match=f"Cannot write '{report}'"):
            files.commit()
    names = sorted(os.listdir(tmp_path))
    if before == "nothing":
        assert names == ["out.json"]
    else:
        assert blend.read_text() == "old blend" and blend.is_symlink() == (before == "symlink")
        assert names == (["elsewhere.blend"] if before == "symlink" else []) + [
            "out.blend", "out.json"]


def test_a_second_writer_of_an_output_is_refused_at_once(tmp_path):
    from active_ragdoll.addon.safe_output import OutputFiles
    from active_ragdoll.physics import RagdollError

    out = tmp_path / "out.png"
    with OutputFiles([out], "render"):
        with pytest.raises(RagdollError, match=rf"another render \(process {os.getpid()}\) "
                                               rf"is writing '{out}'"):
            with OutputFiles([out], "plot"):
                pass
    with OutputFiles([out], "plot") as files:
        files.write(out, _write_text("picture"))
        files.commit()
    assert out.read_text() == "picture" and os.listdir(tmp_path) == ["out.png"]
