"""--scheduler refuses what is not a Dask scheduler, clearly and in bounded time, and bakes on
a TLS cluster that refuses clients without a certificate its CA signed. Every listener,
scheduler and worker here is on 127.0.0.1 and stopped after its test."""

import os
import re
import shutil
import socket
import ssl
import subprocess
import sys
import threading
import time

import pytest

from active_ragdoll.addon.cli import cluster
from active_ragdoll.addon.cli.commands import run
from active_ragdoll.physics import RagdollError
from conftest import REPO, WALK_BLEND
from test_cluster import DASK, LOCAL_HTTP, ProgressReader, free_port, stop
from test_sweep import fingerprints

SWEEP = ["--end", "20", "--sweep", "kp=600,700"]


def test_the_readme_keeps_a_plain_cluster_on_this_machine():
    with open(os.path.join(REPO, "README.md"), encoding="utf-8") as stream:
        commands = re.findall(r"^(?:\.venv/bin/)?dask (?:scheduler|worker) .*?(?<!\\)$",
                              stream.read().replace("\\\n", " "), flags=re.MULTILINE)
    assert len(commands) == 4, commands
    for command in commands:
        assert "--host " in command and "--dashboard-address 127.0.0.1:" in command, command
        if "--protocol tls" not in command and "worker tls://" not in command:
            assert "--host 127.0.0.1" in command and "0.0.0.0" not in command, command


class Listener:
    """A TCP listener on 127.0.0.1 that accepts and then answers ``reply`` (bytes), or
    nothing when it is None; it holds its connections open until closed."""

    def __init__(self, reply=None):
        self.reply, self.connections = reply, []
        self.server = socket.create_server(("127.0.0.1", 0))
        self.server.settimeout(0.2)
        self.address = f"tcp://127.0.0.1:{self.server.getsockname()[1]}"
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        while not self.stop.is_set():
            try:
                connection, _ = self.server.accept()
            except TimeoutError:
                continue
            self.connections.append(connection)
            if self.reply is not None:
                connection.sendall(self.reply)

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)
        for connection in self.connections + [self.server]:
            connection.close()


@pytest.fixture
def listener(request):
    server = Listener(request.param)
    yield server
    server.close()


def bounded(function, limit_s):
    """(the exception ``function()`` raised, seconds it took); fails the test if it takes
    more than ``limit_s`` (it goes on in a daemon thread that the test process ends)."""
    outcome = {}

    def call():
        started = time.monotonic()
        try:
            function()
        except BaseException as error:
            outcome["error"] = error
        outcome["seconds"] = time.monotonic() - started
    thread = threading.Thread(target=call, daemon=True)
    thread.start()
    thread.join(timeout=limit_s)
    assert not thread.is_alive(), f"still waiting after {limit_s} s"
    return outcome.get("error"), outcome["seconds"]


@pytest.mark.parametrize("address", ["garbage", "http://127.0.0.1:8786", "tcp://127.0.0.1:99999",
                                     "tcp://127.0.0.1", "127.0.0.1:8786", "tls://:8786"])
def test_a_bad_scheduler_address_is_a_usage_error_at_once(address, capsys, tmp_path):
    started = time.monotonic()
    status = run(["bake", WALK_BLEND, "--out", str(tmp_path / "out.blend"), *SWEEP,
                  "--scheduler", address])
    assert status == 2
    assert time.monotonic() - started < 5
    message = capsys.readouterr().err
    assert "--scheduler takes tcp://HOST:PORT or tls://HOST:PORT" in message, message
    assert address in message
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("arguments, expected", [
    (["--scheduler", "tls://127.0.0.1:8786"], "--tls-ca-file"),
    (["--scheduler", "tcp://127.0.0.1:8786", "--tls-cert", WALK_BLEND], "needs a TLS scheduler"),
    (["--tls-ca-file", WALK_BLEND], "needs a TLS scheduler"),
    (["--scheduler", "tls://127.0.0.1:8786", "--tls-ca-file", "missing.pem"], "is not a file"),
])
def test_tls_options_that_do_not_fit_are_usage_errors(arguments, expected, capsys, tmp_path):
    status = run(["batch", os.path.join(tmp_path, "jobs.toml"), "--out", str(tmp_path / "out"),
                  *arguments])
    assert status == 2
    assert expected in capsys.readouterr().err


@pytest.mark.parametrize("listener", [None], indirect=True)
def test_a_silent_listener_fails_within_the_connect_timeout(listener, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2)
    error, seconds = bounded(lambda: cluster.run_on_cluster(
        cluster.parse_scheduler(listener.address), [(WALK_BLEND, [])]), limit_s=20)
    assert isinstance(error, RagdollError), error
    assert f"did not answer within {2 + cluster.ANSWER_MARGIN_S} s" in str(error)
    assert listener.address in str(error)
    assert 1.5 < seconds < 2 + cluster.ANSWER_MARGIN_S + 3


def test_a_port_where_nothing_listens_is_named_unreachable(monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2)
    address = f"tcp://127.0.0.1:{free_port()}"
    error, seconds = bounded(lambda: cluster.run_on_cluster(
        cluster.parse_scheduler(address), [(WALK_BLEND, [])]), limit_s=20)
    assert f"Cannot reach the Dask scheduler at {address}" in str(error), error
    assert seconds < 2 + cluster.ANSWER_MARGIN_S


def test_a_bake_runs_until_it_ends_or_its_worker_leaves():
    running, counts = cluster.RunningBakes("topic"), []
    running.on_start((0.0, [0, "tls://127.0.0.1:1"]))
    running.on_start((0.0, [1, "tls://127.0.0.1:2"]))
    running.report(counts.append)
    running.on_cluster_event((0.0, {"action": "add-worker", "worker": "tls://127.0.0.1:3"}))
    running.on_cluster_event((0.0, {"action": "remove-worker", "worker": "tls://127.0.0.1:1"}))
    running.report(counts.append)
    running.on_start((0.0, [0, "tls://127.0.0.1:2"]))  # given to the worker left
    running.finished(1)
    running.report(counts.append)
    running.finished(0)
    running.on_start((0.0, [0, "tls://127.0.0.1:2"]))  # a late event of a bake that ended
    running.report(counts.append)
    assert counts == [2, 1, 0]


# b"00000000" read as a frame length is 3.01 EiB (the MemoryError of the report).
@pytest.mark.parametrize("listener", [b"0" * 64, b"HTTP/1.1 400 Bad Request\r\n\r\n",
                                      b"\xff" * 64], indirect=True)
def test_a_listener_answering_junk_is_not_a_dask_scheduler(listener):
    error, seconds = bounded(lambda: cluster.run_on_cluster(
        cluster.parse_scheduler(listener.address), [(WALK_BLEND, [])]), limit_s=30)
    assert isinstance(error, RagdollError), error
    assert f"{listener.address} is not a Dask scheduler" in str(error)
    assert seconds < 5


@pytest.mark.slow
@pytest.mark.parametrize("listener, expected", [
    (b"0" * 64, "is not a Dask scheduler: its answer is not Dask's protocol"),
    (None, "accepted the connection but did not answer within "
           f"{cluster.CONNECT_TIMEOUT_S + cluster.ANSWER_MARGIN_S} s")], indirect=["listener"])
def test_the_cli_names_a_peer_that_is_no_scheduler_in_time(listener, expected, tmp_path):
    started = time.monotonic()
    process = subprocess.run(
        [sys.executable, "-m", "active_ragdoll", "bake", WALK_BLEND, "--out",
         str(tmp_path / "out.blend"), *SWEEP, "--scheduler", listener.address],
        cwd=REPO, capture_output=True, text=True, timeout=cluster.CONNECT_TIMEOUT_S + 60)
    assert time.monotonic() - started < cluster.CONNECT_TIMEOUT_S + 30
    assert process.returncode == 1
    assert f"error: {listener.address} {expected}" in process.stderr, process.stderr
    # Nothing runs while the client connects.
    assert re.findall(r"(\d+) running", process.stderr) == ["0"], process.stderr
    assert os.listdir(tmp_path) == []


def openssl(*arguments, cwd):
    subprocess.run(["openssl", *arguments], cwd=cwd, check=True, capture_output=True,
                   timeout=60)


def make_certificate(folder, name, ca):
    """``name``.pem and ``name``.key in ``folder``: a certificate for 127.0.0.1 signed by the CA
    ``ca`` (its .pem and .key there), for servers and clients alike."""
    with open(os.path.join(folder, f"{name}.ext"), "w") as stream:
        stream.write("basicConstraints=critical,CA:FALSE\n"
                     "keyUsage=critical,digitalSignature,keyEncipherment\n"
                     "extendedKeyUsage=serverAuth,clientAuth\n"
                     "subjectAltName=IP:127.0.0.1\n"
                     "subjectKeyIdentifier=hash\nauthorityKeyIdentifier=keyid\n")
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=folder)
    openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
            "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext",
            cwd=folder)


def make_ca(folder, name):
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
            "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=folder)


@pytest.fixture
def certificates(tmp_path):
    """{name: path}: the cluster's CA, a node certificate (scheduler, workers), the client's,
    and an intruder's from another CA."""
    if shutil.which("openssl") is None:
        pytest.skip("the openssl command makes the test certificates")
    folder = tmp_path / "tls"
    folder.mkdir()
    make_ca(folder, "ca")
    make_ca(folder, "other-ca")
    for name, ca in (("node", "ca"), ("client", "ca"), ("intruder", "other-ca")):
        make_certificate(folder, name, ca)
    return {name: str(folder / name) for name in ("ca", "node", "client", "intruder")}


def tls_files(certificates, name):
    """The --tls-* options of the certificate ``name``, with the cluster's CA."""
    return ["--tls-ca-file", certificates["ca"] + ".pem", "--tls-cert",
            certificates[name] + ".pem", "--tls-key", certificates[name] + ".key"]


def tls_scheduler(address, certificates, name):
    return cluster.parse_scheduler(address, certificates["ca"] + ".pem",
                                   certificates[name] + ".pem", certificates[name] + ".key")


def answer_without_certificate(port, ca_file):
    """What a TLS client that trusts ``ca_file`` but shows no certificate of its own gets
    back for a Dask frame: the bytes, or the error that ended the connection."""
    context = ssl.create_default_context(cafile=ca_file)
    context.check_hostname = False
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            with context.wrap_socket(raw) as tls:
                tls.sendall(b"\0" * 16)
                return tls.recv(64)
    except (ssl.SSLError, ConnectionError) as error:
        return error


def wait_for_port(port, timeout_s):
    """Wait until something listens on 127.0.0.1:``port``."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def listening_addresses(pid):
    import psutil

    return {connection.laddr.ip for connection in psutil.Process(pid).net_connections()
            if connection.status == psutil.CONN_LISTEN}


@pytest.fixture
def tls_cluster(certificates, tmp_path):
    """(address, port, [processes]): a TLS scheduler on 127.0.0.1 with the node certificate;
    the processes a test appends are stopped with it."""
    port = free_port()
    logs = open(tmp_path / "dask.log", "w")
    processes = [subprocess.Popen(
        [DASK, "scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", str(port),
         "--dashboard-address", LOCAL_HTTP, *tls_files(certificates, "node")],
        stdout=logs, stderr=logs)]
    try:
        wait_for_port(port, timeout_s=60)
        yield f"tls://127.0.0.1:{port}", port, processes
    finally:
        stop(processes)
        logs.close()


def identity_error(scheduler):
    """The RagdollError of asking ``scheduler`` (a cluster.Scheduler) who it is, or None."""
    return bounded(lambda: cluster.check_is_scheduler(
        scheduler.address, scheduler.security(), 10), limit_s=30)[0]


@pytest.mark.slow
def test_a_tls_scheduler_refuses_clients_without_its_certificate(tls_cluster, certificates):
    address, port, processes = tls_cluster
    assert identity_error(tls_scheduler(address, certificates, "client")) is None
    intruder = identity_error(tls_scheduler(address, certificates, "intruder"))
    assert "refused this client" in str(intruder), intruder
    plain = identity_error(cluster.parse_scheduler(address.replace("tls://", "tcp://")))
    assert "refused this client" in str(plain), plain
    answer = answer_without_certificate(port, certificates["ca"] + ".pem")
    assert answer == b"" or isinstance(answer, (ssl.SSLError, ConnectionError)), answer
    assert listening_addresses(processes[0].pid) <= {"127.0.0.1"}


@pytest.mark.slow
def test_a_tls_cluster_bakes_sweeps_and_batches_and_counts_what_runs(tls_cluster, certificates,
                                                                     tmp_path):
    address, _, processes = tls_cluster
    sweep = subprocess.Popen(
        [sys.executable, "-m", "active_ragdoll", "bake", WALK_BLEND, "--out",
         str(tmp_path / "remote.blend"), *SWEEP, "--scheduler", address,
         *tls_files(certificates, "client")], cwd=REPO, text=True, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE)
    processes.append(sweep)
    progress = ProgressReader(sweep)
    progress.wait_for(r"0/2 done, 0 running", timeout_s=60)
    time.sleep(2)
    assert max(progress.running_counts()) == 0, progress.text  # no worker yet
    with open(tmp_path / "worker.log", "w") as logs:
        worker = subprocess.Popen(
            [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
             "--dashboard-address", LOCAL_HTTP, *tls_files(certificates, "node")],
            stdout=logs, stderr=logs)
    processes.append(worker)
    progress.wait_for(r"1 running", timeout_s=120)
    sweep.wait(timeout=600)
    progress.thread.join(timeout=10)
    assert sweep.returncode == 0, progress.text
    assert max(progress.running_counts()) == 1, progress.text  # one worker of one thread
    assert listening_addresses(worker.pid) <= {"127.0.0.1"}
    with open(tmp_path / "worker.log") as stream:
        assert re.search(r"Listening to: +tls://127\.0\.0\.1:", stream.read())
    assert sorted(fingerprints(tmp_path / "remote.blend")) == [
        "Humanoid_physics kp=600", "Humanoid_physics kp=700"]

    jobs = tmp_path / "jobs.toml"
    jobs.write_text(f'[[job]]\nname = "walk"\nscene = "{WALK_BLEND}"\nend = 20\n')
    batch = subprocess.run(
        [sys.executable, "-m", "active_ragdoll", "batch", str(jobs), "--out",
         str(tmp_path / "batch"), "--scheduler", address, *tls_files(certificates, "client")],
        cwd=REPO, capture_output=True, text=True, timeout=600)
    assert batch.returncode == 0, batch.stderr
    assert os.path.isfile(tmp_path / "batch" / "walk" / "walk.blend")
