"""Sweeps: the variants of a bake (a cartesian product of settings), each baked in a process
of its own, on a local pool or a Dask cluster.

Nothing here imports bpy: a variant is a ``bake`` command run as a child process, so a
cluster worker needs only the project's environment, and the scene travels as bytes.
"""

import itertools
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

from ..physics import RagdollError
from ..physics.setting_tables import ALL_SETTINGS, ALL_SETTINGS_BY_NAME

MAX_VARIANTS_UNASKED = 1000
FOLDER_PREFIX = "ragdoll-variant-"
TOP_PACKAGE = __package__.rpartition(".")[0]
CLI_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cli", "main.py")
_running = set()
_stopping = threading.Event()


class SweepUsageError(RagdollError):
    """A bad --sweep (the command line turns it into exit status 2)."""


def parse_sweeps(pairs):
    """[(setting name, [values])] from KEY=V1,V2,... strings, each value checked by the
    setting's declaration; raises SweepUsageError naming the problem."""
    sweeps = []
    for pair in pairs:
        key, separator, text = (part.strip() for part in pair.partition("="))
        if not separator or not key:
            raise SweepUsageError(f"--sweep takes KEY=V1,V2,..., got '{pair}'")
        setting = ALL_SETTINGS_BY_NAME.get(key)
        if setting is None:
            known = ", ".join(s.name for s in ALL_SETTINGS)
            raise SweepUsageError(f"--sweep: unknown setting '{key}'; known settings: {known}")
        if any(key == done for done, _ in sweeps):
            raise SweepUsageError(f"--sweep {key} is given more than once: list all its values "
                                  "in one --sweep")
        texts = [value.strip() for value in text.split(",") if value.strip()]
        if not texts:
            raise SweepUsageError(f"--sweep {key}= has no values: give them as "
                                  f"{key}=V1,V2,...")
        try:
            values = [setting.parse(value) for value in texts]
        except RagdollError as error:
            raise SweepUsageError(f"--sweep {key}: {error}") from None
        sweeps.append((key, values))
    return sweeps


def variant_count(sweeps):
    """How many variants the sweeps make."""
    count = 1
    for _, values in sweeps:
        count *= len(values)
    return count


def expand(sweeps):
    """The variants: one {setting: value} per combination, the first sweep varying slowest."""
    keys = [key for key, _ in sweeps]
    return [dict(zip(keys, combination))
            for combination in itertools.product(*(values for _, values in sweeps))]


def check_count(count, confirmed):
    """Refuse more than MAX_VARIANTS_UNASKED variants unless ``confirmed``."""
    if count > MAX_VARIANTS_UNASKED and not confirmed:
        raise SweepUsageError(f"the sweep makes {count} variants (more than "
                              f"{MAX_VARIANTS_UNASKED}): add --yes to bake them all")


def label(values):
    """A variant's name: its settings as ``name=value`` pairs, e.g. ``kp=400 assist=0.2``."""
    return " ".join(f"{key}={value:g}" for key, value in values.items())


def set_arguments(values):
    """The ``--set`` arguments of a variant (values written exactly: repr round-trips)."""
    arguments = []
    for key, value in values.items():
        arguments += ["--set", f"{key}={value!r}"]
    return arguments


def bake_command():
    """The command line of a ``bake`` process: this Python with the bpy module, or inside a
    real Blender that Blender in the background running addon/cli/main.py."""
    app = getattr(sys.modules.get("bpy"), "app", None)
    if app is not None and app.binary_path:
        return [app.binary_path, "-b", "--factory-startup", "--python", CLI_SCRIPT, "--",
                "bake"]
    return [sys.executable, "-m", TOP_PACKAGE, "bake"]


def bake_variant(scene, arguments, scene_bytes=None):
    """Bake one variant in a child process; returns {"blend": bytes, "report": bytes,
    "seconds": float}.

    Args:
        scene: the scene's path, or with ``scene_bytes`` only its file name.
        arguments: bake arguments after the scene (``--armature``, ``--set``, ...).
        scene_bytes: the scene's content, for a worker without the file.

    Raises:
        RagdollError: the bake failed; the message is its ``error:`` line.
    """
    started = time.perf_counter()
    remove_orphaned_folders()
    with tempfile.TemporaryDirectory(prefix=f"{FOLDER_PREFIX}{os.getpid()}-") as folder:
        if scene_bytes is not None:
            scene = os.path.join(folder, os.path.basename(scene))
            with open(scene, "wb") as stream:
                stream.write(scene_bytes)
        out, report = os.path.join(folder, "variant.blend"), os.path.join(folder, "variant.json")
        # A sweep's variants are NLA tracks on the physics rig (see sweep_merge).
        command = bake_command() + [scene, "--out", out, "--report", report,
                                    "--bake-to", "physics"] + list(arguments)
        if _stopping.is_set():
            raise RagdollError("the sweep was stopped")
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   stdin=subprocess.DEVNULL, text=True)
        _running.add(process)
        try:
            if _stopping.is_set():
                process.terminate()
            _, stderr = process.communicate()
        finally:
            _running.discard(process)
        if process.returncode != 0:
            lines = [line for line in stderr.splitlines() if line.startswith("error:")]
            detail = lines[-1].removeprefix("error: ") if lines else \
                f"the bake process ended with status {process.returncode}"
            raise RagdollError(detail)
        with open(out, "rb") as stream:
            blend = stream.read()
        with open(report, "rb") as stream:
            content = stream.read()
    return {"blend": blend, "report": content, "seconds": time.perf_counter() - started}


def remove_orphaned_folders(root=None):
    """Remove the temporary folders of variant bakes whose process is gone (a worker killed
    mid-bake cannot remove its own); their names carry the pid that made them."""
    root = root or tempfile.gettempdir()
    for name in os.listdir(root):
        if not name.startswith(FOLDER_PREFIX):
            continue
        pid = name[len(FOLDER_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)


def _alive(pid):
    """Whether a process ``pid`` exists (one we may not signal counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def bake_with_retry(scene, arguments, scene_bytes=None):
    """bake_variant, tried a second time if the first fails."""
    try:
        return bake_variant(scene, arguments, scene_bytes)
    except RagdollError:
        if _stopping.is_set():
            raise
        return bake_variant(scene, arguments, scene_bytes)


def run_local(tasks, jobs, on_done=None):
    """Run ``tasks`` ([(scene, arguments)]) with at most ``jobs`` bakes at once, a failed one
    tried again once; returns one result or RagdollError per task, in order.
    ``on_done(index, result)`` is called as each ends."""
    results = [None] * len(tasks)
    _stopping.clear()
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {pool.submit(bake_with_retry, scene, arguments): index
                   for index, (scene, arguments) in enumerate(tasks)}
        try:
            for future in as_completed(futures):
                index = futures[future]
                try:
                    results[index] = future.result()
                except RagdollError as error:
                    results[index] = error
                if on_done:
                    on_done(index, results[index])
        except BaseException:
            for future in futures:
                future.cancel()
            stop_running()
            raise
    return results


def stop_running():
    """Terminate this process's running variant bakes and start no more (they remove their
    own temporary files)."""
    _stopping.set()
    for process in list(_running):
        process.terminate()


def default_jobs():
    """One bake per core."""
    return os.cpu_count() or 1
