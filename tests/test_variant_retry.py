"""A variant whose bake process dies is baked again, once (variants.run_local)."""

import json
import signal
import threading
import time

import psutil
import pytest

from active_ragdoll.addon.variants import run_local
from conftest import WALK_BLEND


def bake_processes():
    """This process's running variant bakes (children running the extension's bake)."""
    return [child for child in psutil.Process().children(recursive=True)
            if "bake" in child.cmdline()]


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
