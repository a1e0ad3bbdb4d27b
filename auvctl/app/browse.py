"""`auvctl ui`: the MLflow UI on a store, opened on an experiment's runs, that leaves nothing
running when it stops.

It runs ``mlflow server`` with one web worker and without MLflow's job execution: browsing runs
needs no job runner, and `mlflow ui`'s eight huey consumers outlived a SIGTERM to its own pid.
The server runs in a process group of its own, which this process ends (SIGTERM, then SIGKILL)
whatever stops it: Ctrl-C, SIGTERM, SIGHUP, or the server exiting.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from typing import Any

import typer

from auvctl.app.errors import fail

STOP_GRACE_S = 10.0  # after SIGTERM to the server's group, before SIGKILL


def serve_ui(host: str, port: int, tracking_uri: str | None, experiment: str, open_browser: bool) -> int:
    """Serve until stopped; the exit status (0 when stopped by a signal or Ctrl-C)."""
    from auvctl.tracking import TrackingError, check_store, create_store, redact
    from auvctl.tracking import tracking_uri as resolve
    from auvctl.tracking.store import experiment_id_in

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
    url = f"http://{shown}:{port}/" + (f"#/experiments/{experiment_id}/runs" if experiment_id else "")
    env.setdefault("MLFLOW_SERVER_ENABLE_JOB_EXECUTION", "false")
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri, "--host", host, "--port", str(port),
           "--workers", "1"]
    server = start_server(cmd, env)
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
        _end_group(server)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0 if stopping.is_set() else code


def start_server(cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
    """The server, in a process group of its own (what stops auvctl ui ends the whole group)."""
    return subprocess.Popen(cmd, env=env, start_new_session=True)


def _announce(url: str, port: int, server: subprocess.Popen, stopping: threading.Event, open_browser: bool) -> None:
    """Once the server answers: open the runs in a browser (where there is one)."""
    deadline = time.monotonic() + 120
    while not stopping.is_set() and server.poll() is None and time.monotonic() < deadline:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2)
        except OSError:
            time.sleep(0.3)
            continue
        if open_browser:
            import webbrowser

            webbrowser.open(url)  # (False, and nothing else, on a machine without a browser)
        return


def _end_group(server: subprocess.Popen) -> None:
    """SIGTERM to the server's whole process group (its workers too), SIGKILL after the grace."""
    for signum, wait_s in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(server.pid, signum)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                os.killpg(server.pid, 0)
            except ProcessLookupError:
                server.poll()
                return
            server.poll()  # reap the leader, so an ended group can read as gone
            time.sleep(0.1)
