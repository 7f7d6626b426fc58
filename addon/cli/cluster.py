"""Variants on a Dask distributed cluster (``--scheduler tcp://HOST:PORT`` or ``tls://``).

Each task carries its scene's bytes, so workers need the project's environment but no shared
folder. A worker lost mid-bake is no lost variant: the scheduler runs its task again on
another worker. A task that fails is tried once more.

Anyone who can reach a scheduler can run code on every worker: a ``tls://`` scheduler admits
only clients and workers whose certificates its CA signed (``Scheduler.security``).
"""

import asyncio
import os
import re
import threading
import uuid
from dataclasses import dataclass

from ...physics import RagdollError
from ..variants import bake_variant

CONNECT_TIMEOUT_S = 20
# How long a peer that accepted the connection may take to answer, past CONNECT_TIMEOUT_S
# (after which a connection that nothing accepted has failed on its own).
ANSWER_MARGIN_S = 2
POLL_S = 0.5
ADDRESS_FORM = "tcp://HOST:PORT or tls://HOST:PORT"
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):([0-9]{1,5})")


@dataclass(frozen=True)
class Scheduler:
    """A Dask scheduler to bake on: its address and, for ``tls://``, this client's TLS files
    (None: Dask's own ``distributed.comm.tls`` config)."""

    address: str
    ca_file: str | None = None
    cert: str | None = None
    key: str | None = None

    @property
    def tls(self):
        return self.address.startswith("tls://")

    def security(self):
        """The ``distributed.security.Security`` of this client: the files given, the rest
        from Dask's config."""
        from distributed.security import Security

        given = {"tls_ca_file": self.ca_file, "tls_client_cert": self.cert,
                 "tls_client_key": self.key}
        return Security(**{name: path for name, path in given.items() if path})


def parse_scheduler(address, ca_file=None, cert=None, key=None):
    """The Scheduler of ``--scheduler ADDRESS`` and ``--tls-ca-file``/``--tls-cert``/
    ``--tls-key`` (None without an address); raises ValueError saying what is wrong and what
    to give."""
    given = [(option, path) for option, path in (("--tls-ca-file", ca_file), ("--tls-cert", cert),
                                                 ("--tls-key", key)) if path]
    if given and not (address or "").startswith("tls://"):
        raise ValueError(f"{given[0][0]} needs a TLS scheduler: --scheduler tls://HOST:PORT")
    if not address:
        return None
    check_address(address)
    scheduler = Scheduler(address, ca_file, cert, key)
    for option, path in given:
        if not os.path.isfile(path):
            raise ValueError(f"{option} '{path}' is not a file")
    if scheduler.tls:
        _import_distributed()
        security = scheduler.security()
        if not (security.tls_ca_file and security.tls_client_cert):
            raise ValueError(
                "--scheduler tls:// needs the cluster's CA certificate (--tls-ca-file) and "
                "this client's certificate signed by it (--tls-cert, and --tls-key unless "
                "the key is in the certificate file), or Dask's distributed.comm.tls config")
    return scheduler


def check_address(address):
    """Raise ValueError unless ``address`` is ``tcp://HOST:PORT`` or ``tls://HOST:PORT`` with
    a port of 1 to 65535."""
    match = _ADDRESS.fullmatch(address)
    if match is None or not 1 <= int(match.group(3)) <= 65535:
        raise ValueError(f"--scheduler takes {ADDRESS_FORM} (PORT 1 to 65535), "
                         f"got '{address}'")


def run_on_cluster(scheduler, tasks, on_done=None, on_running=None):
    """Run ``tasks`` ([(scene path, arguments)]) on the cluster of ``scheduler`` (a
    Scheduler); returns one result or exception per task, in order, like
    variants.run_local. ``on_done(index, result)`` is called as each ends,
    ``on_running(count)`` whenever the number of bakes running on the workers changes."""
    distributed = _import_distributed()
    security = scheduler.security()
    check_is_scheduler(scheduler.address, security, CONNECT_TIMEOUT_S)
    try:
        client = distributed.Client(scheduler.address, timeout=CONNECT_TIMEOUT_S,
                                    security=security)
    except (OSError, TimeoutError) as error:
        raise RagdollError(f"Cannot reach the Dask scheduler at {scheduler.address}: "
                           f"{error}") from None
    scenes, futures, running = {}, {}, RunningBakes(f"active-ragdoll-{uuid.uuid4().hex}")
    try:
        client.subscribe_topic(running.topic, running.on_start)
        client.subscribe_topic("all", running.on_cluster_event)
        for index, (scene, arguments) in enumerate(tasks):
            if scene not in scenes:
                with open(scene, "rb") as stream:
                    scenes[scene] = stream.read()
            future = client.submit(bake_reporting_start, running.topic, index,
                                   os.path.basename(scene), arguments, scenes[scene],
                                   pure=False, retries=1)
            futures[future] = index
        results, pending = [None] * len(tasks), set(futures)
        while pending:
            try:
                done, pending = distributed.wait(pending, timeout=POLL_S,
                                                 return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for future in done:
                index = futures[future]
                error = future.exception()
                results[index] = future.result() if error is None else _as_error(error)
                running.finished(index)
                running.report(on_running)
                if on_done:
                    on_done(index, results[index])
            running.report(on_running)
        return results
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        client.close()


def bake_reporting_start(topic, index, scene, arguments, scene_bytes):
    """bake_variant on a worker, after telling the client (event ``[index, worker address]``
    on ``topic``) that task ``index`` runs there."""
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(topic, [index, worker.address])
    return bake_variant(scene, arguments, scene_bytes)


class RunningBakes:
    """The tasks whose bake a worker started, while the client has not seen them end nor
    their worker leave. The scheduler's events arrive on the client's event-loop thread."""

    def __init__(self, topic):
        self.topic, self._lock, self._ended, self._reported = topic, threading.Lock(), set(), 0
        self._workers = {}

    def on_start(self, event):
        """A ``(time, [index, worker address])`` event of bake_reporting_start."""
        index, worker = event[1]
        with self._lock:
            if index not in self._ended:
                self._workers[index] = worker

    def on_cluster_event(self, event):
        """A ``(time, message)`` event of the scheduler's topic "all": a worker that left
        runs nothing (the scheduler gives its tasks to another)."""
        message = event[1]
        if isinstance(message, dict) and message.get("action") == "remove-worker":
            with self._lock:
                self._workers = {index: worker for index, worker in self._workers.items()
                                 if worker != message.get("worker")}

    def finished(self, index):
        with self._lock:
            self._ended.add(index)
            self._workers.pop(index, None)

    def report(self, on_running):
        """Call ``on_running(count)`` if the count changed since the last report."""
        with self._lock:
            count = len(self._workers)
        if on_running and count != self._reported:
            self._reported = count
            on_running(count)


def check_is_scheduler(address, security, timeout_s):
    """Raise RagdollError unless a Dask scheduler answers at ``address`` within ``timeout_s``
    (plus ANSWER_MARGIN_S): a peer that accepts and stays silent, answers with something
    else than Dask's protocol, or refuses this client's TLS credentials is named as such."""
    from distributed.comm import CommClosedError, connect

    async def ask_identity():
        comm = await connect(address, timeout=timeout_s,
                             **security.get_connection_args("client"))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        return await asyncio.wait_for(ask_identity(), limit_s)

    where, limit_s = f"the Dask scheduler at {address}", timeout_s + ANSWER_MARGIN_S
    try:
        reply = asyncio.run(bounded())
    except asyncio.TimeoutError:
        raise RagdollError(f"{address} accepted the connection but did not answer within "
                           f"{limit_s:g} s: it is not a Dask scheduler, or it is stuck") from None
    except CommClosedError as error:
        raise RagdollError(
            f"{where} closed the connection: it is not a Dask scheduler, or it refused this "
            f"client (a tls:// scheduler refuses a tcp:// client and one without a "
            f"certificate its CA signed: check --tls-ca-file, --tls-cert and --tls-key) "
            f"({error})") from None
    except OSError as error:
        raise RagdollError(f"Cannot reach {where}: {error}") from None
    except Exception as error:
        raise RagdollError(f"{address} is not a Dask scheduler: its answer is not Dask's "
                           f"protocol ({type(error).__name__}: {error})") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise RagdollError(f"{address} is not a Dask scheduler: it answered as "
                           f"{reply.get('type') if isinstance(reply, dict) else 'something else'}")


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise RagdollError("--scheduler needs the 'distributed' package: "
                           "pip install -e '.[cluster]'") from None
    return distributed


def _as_error(error):
    """A task's exception as a RagdollError (a worker's own errors name their type)."""
    if isinstance(error, RagdollError):
        return error
    return RagdollError(f"{type(error).__name__}: {error}")
