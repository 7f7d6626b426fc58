"""A variant whose bake process dies is baked again, once (variants.run_local)."""

import json
import os
import signal
import threading
import time

import psutil
import pytest

from active_ragdoll.addon.variants import run_local
from conftest import WALK_BLEND


def bake_processes():
    """This process's running variant bakes (children running the extension's bake). A child
    killed but not yet reaped (a zombie) or gone meanwhile is not running: asking a zombie
    for its command line raised psutil.ZombieProcess and failed a fresh-clone CI run."""
    running = []
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() != psutil.STATUS_ZOMBIE and "bake" in child.cmdline():
                running.append(child)
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return running


@pytest.mark.slow
def test_a_variant_whose_bake_process_is_killed_is_baked_again():
    results, started = {}, []

    def run():
        results["all"] = run_local([(WALK_BLEND, ["--end", "12", "--set", "kp=700"])], jobs=1)

    worker = threading.Thread(target=run)
    worker.start()
    deadline = time.monotonic() + 120
    while not bake_processes() and time.monotonic() < deadline:
        time.sleep(0.05)
    first = bake_processes()
    assert first, "the first bake never started"
    started += [process.pid for process in first]
    for process in first:
        process.send_signal(signal.SIGKILL)
    while worker.is_alive() and time.monotonic() < deadline:
        started += [process.pid for process in bake_processes() if process.pid not in started]
        time.sleep(0.05)
    worker.join(timeout=5)
    (result,) = results["all"]
    assert isinstance(result, dict), f"the retry failed: {result}"
    assert len(set(started)) >= 2, "a second bake process ran"
    report = json.loads(result["report"])
    assert report["settings"]["kp"] == 700.0 and report["frames"] == 12
    assert result["blend"][:4] in (b"BLEN", b"\x28\xb5\x2f\xfd"), "a .blend (or zstd-packed one)"


def test_a_dead_bakes_temporary_folder_is_removed_by_the_next(tmp_path):
    """A worker killed mid-bake leaves its temporary folder; the next bake on the machine
    removes it (its name carries the dead process's pid), and leaves the living ones."""
    import subprocess
    import sys

    from active_ragdoll.addon.variants import FOLDER_PREFIX, remove_orphaned_folders

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    dead = tmp_path / f"{FOLDER_PREFIX}{gone.pid}-abc"
    living = tmp_path / f"{FOLDER_PREFIX}{os.getpid()}-def"
    other = tmp_path / "something-else"
    for folder in (dead, living, other):
        folder.mkdir()
        (folder / "variant.blend").write_bytes(b"x")
    remove_orphaned_folders(str(tmp_path))
    assert not dead.exists()
    assert living.exists() and other.exists()
