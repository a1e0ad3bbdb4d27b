"""`auvctl ui`: the MLflow UI on a store, opened on an experiment's runs, that leaves nothing
running when it stops.

It runs ``mlflow server`` with one web worker and without MLflow's job execution: browsing runs
needs no job runner, and `mlflow ui`'s eight huey consumers outlived a SIGTERM to its own pid.
The server runs in a process group of its own, which this process ends (SIGTERM, then SIGKILL)
whatever stops it: Ctrl-C, SIGTERM, SIGHUP, or the server exiting; and a watcher, a forked
process in a session of its own, ends it too when this process is killed (-9, its group too).
The server's log (stdout and stderr) is relayed to stderr, less the MLflow Assistant's records
(the UI's assistant panel polls its endpoints, which log tracebacks when no provider is set up).
"""

from __future__ import annotations

import errno
import os
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from typing import Any

import typer

from auvctl.app.errors import fail

STOP_GRACE_S = 10.0  # after SIGTERM to the server's group, before SIGKILL


def serve_ui(host: str, port: int, tracking_uri: str | None, experiment: str, open_browser: bool) -> int:
    """Serve until stopped; the exit status (0 when stopped by a signal or Ctrl-C)."""
    check_listenable(host, port)  # first: a busy port is answered before MLflow's imports
    from auvctl.tracking import TrackingError, check_store, create_store, redact
    from auvctl.tracking import tracking_uri as resolve
    from auvctl.tracking.store import experiment_id_in, runs_page

    uri = resolve(tracking_uri)
    env = dict(os.environ)  # the server's (MLflow's own log lines stay the server's to show)
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "CRITICAL")  # not "Creating initial MLflow database tables"
    try:
        if uri.startswith(("http://", "https://")):
            raise TrackingError(f"{redact(uri)} is a tracking server: it serves its own UI (open it in a browser); "
                                "auvctl ui shows a local or database store")
        check_store(uri)
        if uri.startswith("sqlite:///"):
            create_store(uri)  # under the lock other commands create the store with, not in the server
    except TrackingError as exc:
        fail(f"--tracking-uri: {exc}", False, exc)
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    experiment_id = experiment_id_in(uri, experiment)
    url = f"http://{shown}:{port}/" + (runs_page(experiment_id) if experiment_id else "")
    env.setdefault("MLFLOW_SERVER_ENABLE_JOB_EXECUTION", "false")
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri, "--host", host, "--port", str(port),
           "--workers", "1"]
    server = start_server(cmd, env)
    watch_for_death(server.pid)
    if getattr(server, "stdout", None) is not None:
        threading.Thread(target=relay_server_log, args=(server.stdout.fileno(), sys.stderr.buffer), daemon=True).start()
    stopping = threading.Event()

    def stop(signum: int, frame: Any) -> None:
        # only the signal here: server.wait() below then returns, and the group is made sure of
        # after it (waiting in a handler that interrupted wait() would find the leader unreaped)
        stopping.set()
        try:
            os.killpg(server.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass

    previous = {signum: signal.signal(signum, stop) for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        where = f"the {experiment} experiment's runs" if experiment_id else f"no {experiment} runs yet"
        typer.echo(f"MLflow UI for {redact(uri)}: {url}  ({where}; Ctrl-C stops it)", err=True)
        threading.Thread(target=_announce, args=(url, port, server, stopping, open_browser), daemon=True).start()
        code = server.wait()
    finally:
        _end_group(server.pid, server.poll)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0 if stopping.is_set() else code


def check_listenable(host: str, port: int) -> None:
    """``host:port`` can be listened on, or one line, exit 2: found before the server starts (its
    own ``[Errno 98]`` came ~40 s later, after MLflow's imports, as a traceback and exit 1)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (OSError, UnicodeError) as exc:
        fail(f"--host={host}: not an address or host name this machine can listen on ({exc})", False, exc)
    family, kind, proto, _, address = infos[0]
    probe = socket.socket(family, kind, proto)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds (TIME_WAIT is free)
        probe.bind(address)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            fail(f"--port={port}: already in use on {host} (another server listens there); choose another --port",
                 False, exc)
        if exc.errno in (errno.EACCES, errno.EPERM):
            fail(f"--port={port}: this user may not listen on it (ports below 1024 need privileges); "
                 "choose another --port", False, exc)
        fail(f"--host={host}: cannot listen there ({exc.strerror}); use an address of this machine, "
             "e.g. 127.0.0.1", False, exc)
    finally:
        probe.close()


def start_server(cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
    """The server, in a process group of its own (what stops auvctl ui ends the whole group);
    its stdout (uvicorn's access log) and stderr on one pipe, for :func:`relay_server_log`."""
    return subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def watch_for_death(group: int) -> None:
    """Fork a watcher that ends the server's ``group`` once this process is gone (kill -9 runs no
    handler; the server, in a session of its own, would listen on for nobody). The watcher has a
    session of its own too, so a kill -9 of this process's group leaves it to do so. It leaves
    with the server (ended by this process, or by itself)."""
    from auvctl.processes import watch_in_process

    main = os.getpid()
    watch_in_process(gone=lambda: os.getppid() != main,  # re-parented: this process is gone
                     act=lambda: _end_group(group), done=lambda: not _group_alive(group), own_session=True)


def _group_alive(group: int) -> bool:
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    return True


# A log record's first line: uvicorn's "INFO:     ...", MLflow's "2026/12/22 08:00:00 WARNING ...",
# Python's "WARNING:name:..."; what follows until the next one (a traceback's lines) is its record.
_RECORD_START = re.compile(rb"^(?:[A-Z]+:|\d{4}/\d\d/\d\d |\[\d{4}-\d\d-\d\d)")
_ASSISTANT = re.compile(rb"assistant", re.IGNORECASE)
# MLflow's start-up notes, which ask nothing of a researcher and name settings auvctl makes: "Registry
# store URI not provided", "[MLflow] Security middleware enabled ..." (auvctl ui listens on loopback
# unless --host says otherwise), and a StarletteDeprecationWarning of its FastAPI app
_START_UP = re.compile(rb"Registry store URI not provided|Security middleware enabled|StarletteDeprecationWarning")
_OWN_POLL = re.compile(rb'"GET /health HTTP')  # this process asking whether the server answers yet


def relay_server_log(fd: int, out: Any) -> None:
    """The server's stderr to ``out`` record by record, less the records that name the MLflow
    Assistant (its endpoint's tracebacks: noise to a researcher, nothing auvctl can act on) and
    MLflow's start-up notes (``_START_UP``). A
    record is written once the next one starts, or after 0.3 s of quiet."""
    pending: list[bytes] = []
    buffered = b""

    def flush() -> None:
        record = b"".join(pending)
        pending.clear()
        if record and not _ASSISTANT.search(record) and not _OWN_POLL.search(record) and not _START_UP.search(record):
            try:
                out.write(record)
                out.flush()
            except (OSError, ValueError):  # our stderr closed: the server's lines have nowhere to go
                pass

    while True:
        ready, _, _ = select.select([fd], [], [], 0.3)
        if not ready:
            flush()
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            if buffered:
                pending.append(buffered)
            flush()
            return
        *lines, buffered = (buffered + chunk).split(b"\n")
        for line in lines:
            if _RECORD_START.match(line) and not line.startswith(b"Traceback"):
                flush()
            pending.append(line + b"\n")


def _announce(url: str, port: int, server: subprocess.Popen, stopping: threading.Event, open_browser: bool) -> None:
    """Once the server answers: open the runs in a browser (where there is one)."""
    deadline = time.monotonic() + 120
    while not stopping.is_set() and server.poll() is None and time.monotonic() < deadline:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2)
        except OSError:
            time.sleep(0.3)
            continue
        typer.echo(f"ready: {url}", err=True)
        if open_browser:
            import webbrowser

            webbrowser.open(url)  # (False, and nothing else, on a machine without a browser)
        return


def _end_group(group: int, reap: Callable[[], Any] = lambda: None) -> None:
    """SIGTERM to the server's whole process group (its workers too), SIGKILL after the grace;
    ``reap``: the leader's ``poll`` where it is this process's child."""
    for signum, wait_s in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(group, signum)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                os.killpg(group, 0)
            except ProcessLookupError:
                reap()
                return
            reap()  # reap the leader, so an ended group can read as gone
            time.sleep(0.1)
