"""Rendering in the background: figures drawn in forked processes while the caller logs the rest.

A run command forks a :class:`FigureServer` first thing (``figure_server``, handed to its jobs in
the session): it imports matplotlib while the command composes and simulates, then forks the
renderers of each request. Without it (a job in a worker process, the Python API), the renderers
are forked straight from the caller; without ``fork``, or when a renderer fails, the figures are
drawn in-process.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auvctl.figures.plots import _drawable, _pyplot, save_all
from auvctl.forked import can_fork, fork_server

if TYPE_CHECKING:
    from auvctl.sim.episode import Episode

_server_end: Any = None  # in the figure server: its end of the CLI's pipe (renderers close their copy)
_renderers: list[Any] = []  # in the figure server: the renderers of the request in hand


def _save_quietly(episodes: dict[str, Episode], folder: Path, names: tuple[str, ...]) -> None:
    """A renderer: Ctrl-C and SIGTERM are the CLI's to handle (it ends the runs). An error is only
    its exit status: the CLI then renders in-process and meets the error there, with a trace."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if _server_end is not None:
        _server_end.close()  # else the server would not see the CLI's end close while we draw
    try:
        save_all(episodes, folder, names)
    except Exception:  # noqa: BLE001 - see the docstring
        os._exit(1)


# Two children of about equal work (measured: the error and thruster figures cost the most).
SHARES = (("tracking_errors", "trajectory_3d", "velocity_tracking"),
          ("pose_tracking", "thruster_commands", "gain_schedule", "disturbance_estimate"))


def _render_shares(episodes: dict[str, Episode], folder: Path) -> bool:
    """Render SHARES in forked children, one each; True when every child succeeded."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    _renderers[:] = [ctx.Process(target=_save_quietly, args=(episodes, folder, names), daemon=True)
                     for names in SHARES]
    for child in _renderers:
        child.start()
    for child in _renderers:
        child.join()
    ok = all(child.exitcode == 0 for child in _renderers)
    _renderers.clear()
    return ok


def _stop_server(signum: int, frame: Any) -> None:
    """SIGTERM to the figure server (its close): the renderers go with it, then it leaves."""
    import os

    for child in list(_renderers):
        try:
            child.kill()
        except Exception:  # noqa: BLE001, S110 - gone already
            pass
    os._exit(0)


def _serve_figures(conn: Any) -> None:
    """The figure server's loop: import matplotlib, then (id, episodes, folder) in, (id, ok) out, until EOF."""
    import signal

    global _server_end
    _server_end = conn
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_server)
    try:
        _pyplot()  # the point of this process: every renderer it forks has matplotlib loaded
    except Exception:  # noqa: BLE001, S110 - a renderer meets the error again and fails its request
        pass
    while True:
        try:
            request_id, episodes, folder = conn.recv()
        except (EOFError, OSError):
            return
        try:
            ok = _render_shares(episodes, folder)
        except Exception:  # noqa: BLE001 - the CLI renders in-process instead
            ok = False
        try:
            conn.send((request_id, ok))
        except OSError:
            return


class FigureServer:
    """A process forked at launch that imports matplotlib (~0.6 s) while the CLI composes and
    simulates, then forks the renderers of each request: they start drawing at once, and the
    import is paid once instead of once per renderer.

    One request at a time: a request that was never waited for (its job failed first) stops the
    server and its renderers (:meth:`abandon`), so no late answer or late file can reach the next
    job; its figures are then drawn as without a server.
    """

    def __init__(self) -> None:
        # not a daemon: daemonic processes may not start the renderers
        self._conn, self._process = fork_server(_serve_figures, "auvctl-figures", daemon=False)
        self._requests = 0
        self._pending: int | None = None

    def request(self, episodes: dict[str, Episode], folder: Path) -> bool:
        """Send a request; False (and the server given up) when it cannot take one."""
        if self.closed:
            return False
        if self._pending is not None:  # an earlier request nobody waited for: see the class
            self.close()
            return False
        self._requests += 1
        try:
            self._conn.send((self._requests, episodes, folder))
        except (OSError, ValueError):
            self.close()
            return False
        self._pending = self._requests
        return True

    def wait(self, timeout: float) -> bool:
        """The pending request's outcome; False (and the server stopped) on a timeout or a dead server."""
        import time

        deadline = time.monotonic() + timeout
        try:
            while self._pending is not None and self._conn.poll(max(deadline - time.monotonic(), 0.0)):
                request_id, ok = self._conn.recv()
                if request_id == self._pending:  # (anything else is stale: dropped)
                    self._pending = None
                    return bool(ok)
        except (EOFError, OSError):
            pass
        self.close()
        return False

    def abandon(self) -> None:
        """The pending request will not be waited for: stop the server before its files land."""
        if self._pending is not None:
            self.close()

    @property
    def closed(self) -> bool:
        """Stopped (closed, or given up after a failure): it takes no more requests."""
        return self._conn.closed

    def close(self) -> None:
        """Stop the server and any renderer it runs (SIGTERM, then SIGKILL)."""
        self._pending = None
        self._conn.close()
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
        self._process.join(timeout=5)


@contextmanager
def figure_server() -> Iterator[FigureServer | None]:
    """A :class:`FigureServer` forked now, for this block (None where ``fork`` does not exist);
    closed when the block ends. A run command hands it to its jobs in its session."""
    if not can_fork():
        yield None
        return
    server = FigureServer()
    try:
        yield server
    finally:
        server.close()


class BackgroundFigures:
    """Render the figures in forked processes while the caller logs everything else.

    Rendering six figures takes ~1.5 s here; split over two children it overlaps with the
    MLflow logging. The children come from the :class:`FigureServer` when there is one, else
    straight from this process; without ``fork`` (or if a child fails) it renders in-process.
    """

    def __init__(self, episodes: dict[str, Episode], server: FigureServer | None = None) -> None:
        import multiprocessing
        import tempfile

        self.episodes = episodes
        self.folder = Path(tempfile.mkdtemp(prefix="auvctl-figures-"))
        self.server = None
        self.processes = []
        if not _drawable(episodes):  # nothing to draw: no request, no child
            return
        if server is not None and server.request(episodes, self.folder):
            self.server = server
        elif "fork" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("fork")
            self.processes = [ctx.Process(target=_save_quietly, args=(episodes, self.folder, names), daemon=True)
                              for names in SHARES]
            for process in self.processes:
                process.start()

    def files(self, timeout: float = 120.0) -> list[Path]:
        """Wait for the figures; the PNG files, rendered here if a child did not deliver."""
        import time

        if self.server is not None:
            server, self.server = self.server, None
            if server.wait(timeout):
                return sorted(self.folder.glob("*.png"))
            return save_all(self.episodes, self.folder)
        deadline = time.monotonic() + timeout
        for process in self.processes:
            process.join(max(deadline - time.monotonic(), 0.0))
            if process.is_alive():
                process.kill()
                process.join()
        if self.processes and all(p.exitcode == 0 for p in self.processes):
            return sorted(self.folder.glob("*.png"))
        return save_all(self.episodes, self.folder)

    def cleanup(self) -> None:
        """Remove the files; renderers still drawing (a job that failed first) are stopped first."""
        import shutil

        if self.server is not None:
            self.server.abandon()
        for process in self.processes:
            if process.is_alive():
                process.kill()
                process.join()
        shutil.rmtree(self.folder, ignore_errors=True)
