"""Variants on a Dask distributed cluster (``--scheduler tcp://HOST:8786``).

Each task carries its scene's bytes, so workers need the project's environment but no shared
folder. A worker lost mid-bake is no lost variant: the scheduler runs its task again on
another worker. A task that fails is tried once more.
"""

import os

from ..physics import RagdollError
from .variants import bake_variant

CONNECT_TIMEOUT_S = 20


def run_on_cluster(address, tasks, on_done=None):
    """Run ``tasks`` ([(scene path, arguments)]) on the cluster at ``address``; returns one
    result or exception per task, in order, like variants.run_local."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RagdollError("--scheduler needs the 'distributed' package: "
                           "pip install -e '.[cluster]'") from None
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as error:
        raise RagdollError(f"Cannot reach the Dask scheduler at {address}: {error}") from None
    scenes, futures = {}, {}
    try:
        for index, (scene, arguments) in enumerate(tasks):
            if scene not in scenes:
                with open(scene, "rb") as stream:
                    scenes[scene] = stream.read()
            future = client.submit(bake_variant, os.path.basename(scene), arguments,
                                   scenes[scene], pure=False, retries=1)
            futures[future] = index
        results = [None] * len(tasks)
        for future in as_completed(futures):
            index = futures[future]
            error = future.exception()
            results[index] = future.result() if error is None else _as_error(error)
            if on_done:
                on_done(index, results[index])
        return results
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        client.close()


def _as_error(error):
    """A task's exception as a RagdollError (a worker's own errors name their type)."""
    if isinstance(error, RagdollError):
        return error
    return RagdollError(f"{type(error).__name__}: {error}")
