"""bake --sweep: variants in parallel processes, merged into one .blend."""

import json
import os
import signal
import subprocess
import sys
import time

import bpy
import pytest

from conftest import REPO
from key_hashes import action_fingerprint

from active_ragdoll.addon.variants import (MAX_VARIANTS_UNASKED, SweepUsageError, check_count,
                                           expand, label, parse_sweeps)

LIFT = os.path.join(REPO, "sample_scenes", "lift_carry.blend")
MASSES = (0, 5, 15, 30)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "active_ragdoll", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=600)


def fingerprints(path):
    """{action name: fingerprint} of every baked action in the .blend ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return {action.name: action_fingerprint(action) for action in bpy.data.actions
            if "_physics" in action.name}


def test_sweeps_make_the_cartesian_product_in_order():
    sweeps = parse_sweeps(["load_mass_kg=0,5", "kp=400, 800 ,1200"])
    variants = expand(sweeps)
    assert len(variants) == 6
    assert variants[0] == {"load_mass_kg": 0.0, "kp": 400.0}
    assert variants[-1] == {"load_mass_kg": 5.0, "kp": 1200.0}
    assert label(variants[1]) == "load_mass_kg=0 kp=800"


@pytest.mark.parametrize("pairs, message", [
    (["load_mass_kg="], "has no values"),
    (["load_mass_kg= , "], "has no values"),
    (["load_mass_kg=1", "load_mass_kg=2"], "more than once"),
    (["not_a_setting=1,2"], "unknown setting 'not_a_setting'"),
    (["load_mass_kg"], "takes KEY=V1,V2"),
    (["load_mass_kg=1,-5"], "load_mass_kg"),
])
def test_bad_sweeps_are_refused(pairs, message):
    with pytest.raises(SweepUsageError, match=message):
        parse_sweeps(pairs)


def test_more_than_a_thousand_variants_need_yes():
    sweeps = parse_sweeps([f"kp={','.join(str(v) for v in range(100, 200))}",
                           f"kd={','.join(str(v) for v in range(1, 101))}"])
    with pytest.raises(SweepUsageError, match="10000 variants.*--yes"):
        check_count(len(expand(sweeps)), confirmed=False)
    check_count(10000, confirmed=True)
    check_count(MAX_VARIANTS_UNASKED, confirmed=False)


def test_cli_refuses_a_bad_sweep_before_baking(tmp_path):
    out = tmp_path / "s.blend"
    done = cli("bake", LIFT, "--out", str(out), "--load-mass", "0,5",
               "--sweep", "load_mass_kg=1")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: --sweep load_mass_kg is given "
                                                           "more than once")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_sweep_gives_the_keys_of_separate_bakes_in_one_file(tmp_path):
    singles = [subprocess.Popen(
        [sys.executable, "-m", "active_ragdoll", "bake", LIFT, "--out",
         str(tmp_path / f"single{kg}.blend"), "--set", f"load_mass_kg={kg}",
         "--bake-to", "physics"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for kg in MASSES]
    assert all(process.wait(timeout=600) == 0 for process in singles)
    out = tmp_path / "sweep.blend"
    done = cli("bake", LIFT, "--out", str(out), "--load-mass", ",".join(map(str, MASSES)))
    assert done.returncode == 0, done.stderr
    table = done.stdout.splitlines()
    assert table[-6].split()[:3] == ["variant", "mean", "err"]
    assert [line.split()[0] for line in table[-5:-1]] == [f"load_mass_kg={kg}" for kg in MASSES]

    merged = fingerprints(out)
    rig = bpy.data.objects["Humanoid_ragdoll"]
    tracks = rig.animation_data.nla_tracks
    assert rig.animation_data.action is None
    assert [(t.name, t.mute) for t in tracks] == [
        (f"load_mass_kg={kg}", kg != MASSES[0]) for kg in MASSES]
    assert [t.strips[0].action.name for t in tracks] == [
        f"Humanoid_physics load_mass_kg={kg}" for kg in MASSES]
    for kg in MASSES:
        single = fingerprints(tmp_path / f"single{kg}.blend")
        assert "Humanoid_physics" in single
        for name, fingerprint in single.items():
            assert merged[f"{name} load_mass_kg={kg}"] == fingerprint, (name, kg)
    assert len(merged) == 4 + 3  # the rig's four, and the box copy's of the three loads

    with open(tmp_path / "sweep_sweep.json", encoding="utf-8") as stream:
        summary = json.load(stream)
    assert [row["variant"] for row in summary["variants"]] == [
        f"load_mass_kg={kg}" for kg in MASSES]
    assert summary["variants"][0]["held_frames"] is None
    assert all(row["held_frames"] > 0 for row in summary["variants"][1:])
    with open(tmp_path / summary["variants"][2]["report"], encoding="utf-8") as stream:
        report = json.load(stream)
    assert report["settings"]["load_mass_kg"] == 15
    assert report["output_action"] == "Humanoid_physics load_mass_kg=15"
    assert report["load"]["output_action"] == "Box_physics load_mass_kg=15"

    plot = cli("plot", str(tmp_path / "sweep_sweep.json"), "--out", str(tmp_path / "p.png"))
    assert plot.returncode == 0, plot.stderr
    assert "4 reports" in plot.stdout


@pytest.mark.slow
def test_terminated_sweep_stops_its_bakes_and_writes_nothing(tmp_path):
    import psutil

    # PYTHONFAULTHANDLER: a sweep that never starts a bake is sent SIGABRT below, and prints
    # where each of its threads stood.
    process = subprocess.Popen(
        [sys.executable, "-m", "active_ragdoll", "bake", LIFT, "--out", str(tmp_path / "s.blend"),
         "--load-mass", "0,5,15,30", "--jobs", "2"], cwd=REPO, text=True,
        env=dict(os.environ, PYTHONFAULTHANDLER="1"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    parent = psutil.Process(process.pid)
    deadline = time.monotonic() + 300
    while (not parent.children() and process.poll() is None
           and time.monotonic() < deadline):
        time.sleep(0.1)
    bakes = parent.children()
    if not bakes:
        process.send_signal(signal.SIGABRT)
        try:
            _, stderr = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            _, stderr = process.communicate(timeout=60)
        busy = sorted(psutil.process_iter(["pid", "cpu_times", "cmdline"]),
                      key=lambda p: -sum(p.info["cpu_times"] or (0,)))[:5]
        pytest.fail(f"the sweep started no bake in 300 s (exit {process.returncode}); its "
                    f"stderr: {stderr[-4000:]!r}; the busiest processes: "
                    f"{[(p.info['pid'], p.info['cmdline']) for p in busy]}")
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 143
    assert stderr.strip().splitlines()[-1].endswith("error: terminated")
    assert not [bake for bake in bakes if bake.is_running()]
    assert list(tmp_path.iterdir()) == []


def test_scheduler_without_a_sweep_is_refused(tmp_path):
    done = cli("bake", LIFT, "--out", str(tmp_path / "x.blend"), "--scheduler",
               "tcp://127.0.0.1:1")
    assert done.returncode == 2
    assert "--scheduler bakes the variants of a sweep" in done.stderr
    assert list(tmp_path.iterdir()) == []
