"""Sweeps on a real Dask cluster: a scheduler and two workers on 127.0.0.1, started here."""

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import bpy
import psutil
import pytest
from distributed import Client

from conftest import REPO, WALK_BLEND
from test_sweep import fingerprints

DASK = os.path.join(os.path.dirname(sys.executable), "dask")
SWEEP = ["--end", "40", "--sweep", "kp=600,700,800,900"]
# Even with --no-dashboard, schedulers and workers serve HTTP (health, metrics) on 0.0.0.0.
LOCAL_HTTP = "127.0.0.1:0"


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    """(scheduler address, [worker processes]); every process is stopped after the test."""
    address = f"tcp://127.0.0.1:{free_port()}"
    logs = open(tmp_path / "dask.log", "w")
    processes = [subprocess.Popen(
        [DASK, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
         "--dashboard-address", LOCAL_HTTP], stdout=logs, stderr=logs)]
    workers = [subprocess.Popen(
        [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
         "--dashboard-address", LOCAL_HTTP], stdout=logs, stderr=logs) for _ in range(2)]
    processes += workers
    try:
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers
    finally:
        stop(processes)
        logs.close()


def stop(processes):
    """Terminate ``processes`` (scheduler and workers), newest first; kill any that linger."""
    for process in reversed(processes):
        if process.poll() is None:
            process.terminate()
    for process in processes:
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


class ProgressReader:
    """The progress lines of a process's stderr, read as they come (a thread)."""

    def __init__(self, process):
        self.process, self.text = process, ""
        self.thread = threading.Thread(target=self.read, daemon=True)
        self.thread.start()

    def read(self):
        for chunk in iter(lambda: self.process.stderr.read(1), ""):
            self.text += chunk

    def running_counts(self, since=0):
        """The running counts the line showed, from character ``since`` of the text on."""
        return [int(count) for count in re.findall(r"(\d+) running", self.text[since:])]

    def wait_for(self, pattern, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, self.text):
                return
            assert self.process.poll() is None, self.text
            time.sleep(0.1)
        raise AssertionError(f"no '{pattern}' within {timeout_s} s: {self.text!r}")


def busy_worker(workers, process, timeout_s=300):
    """(psutil.Process of the first worker seen running a bake, its bake processes).

    Either worker may get the first variant: the scheduler chooses, so wait for whichever
    starts a bake child process first (a fresh machine can take a minute to start Blender).
    """
    deadline = time.monotonic() + timeout_s
    watched = [psutil.Process(worker.pid) for worker in workers]
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()[1]
        for worker in watched:
            bakes = worker.children(recursive=True)
            if bakes:
                return worker, bakes
        time.sleep(0.1)
    raise AssertionError(f"no worker started a bake within {timeout_s} s")


def victim_process(workers, victim):
    """The Popen of the worker ``victim`` (a psutil.Process)."""
    return next(worker for worker in workers if worker.pid == victim.pid)


def sweep(out, *extra):
    return subprocess.Popen([sys.executable, "-m", "active_ragdoll", "bake", WALK_BLEND,
                             "--out", str(out), *SWEEP, *extra], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


@pytest.mark.slow
def test_cluster_sweep_gives_the_local_pools_keys(cluster, tmp_path):
    address, _ = cluster
    local, remote = sweep(tmp_path / "local.blend"), sweep(tmp_path / "remote.blend",
                                                          "--scheduler", address)
    for process in (local, remote):
        _, stderr = process.communicate(timeout=600)
        assert process.returncode == 0, stderr
    expected = fingerprints(tmp_path / "local.blend")
    assert len(expected) == 4
    assert fingerprints(tmp_path / "remote.blend") == expected


@pytest.mark.slow
def test_a_killed_worker_loses_no_variant(cluster, tmp_path):
    address, workers = cluster
    process = sweep(tmp_path / "remote.blend", "--scheduler", address)
    progress = ProgressReader(process)
    victim, bakes = busy_worker(workers, process)
    for child in [victim] + bakes:
        try:
            child.send_signal(signal.SIGKILL)
        except psutil.NoSuchProcess:
            pass  # a bake's child process that ended between the look and the kill
    assert victim_process(workers, victim).wait(timeout=10) == -signal.SIGKILL
    time.sleep(3)  # the scheduler removes the worker and tells the client
    after_kill = len(progress.text)
    process.wait(timeout=600)
    progress.thread.join(timeout=10)
    assert process.returncode == 0, progress.text
    # One worker of one thread is left: the line counts at most one bake running.
    assert max(progress.running_counts(since=after_kill)) <= 1, progress.text
    baked = fingerprints(tmp_path / "remote.blend")
    assert sorted(baked) == [f"Humanoid_physics kp={kp}" for kp in (600, 700, 800, 900)]
    assert sorted(os.listdir(tmp_path)) == ["dask.log", "remote.blend", "remote_sweep.json",
                                           "remote_sweep_v1.json", "remote_sweep_v2.json",
                                           "remote_sweep_v3.json", "remote_sweep_v4.json"]
    assert bpy.data.objects["Humanoid_ragdoll"].animation_data.nla_tracks[0].name == "kp=600"
