"""A forked process that loads MLflow while the CLI composes and simulates.

``import mlflow`` and opening its sqlite store take ~3 s on a laptop, longer than composing a
config and simulating a comparison. A thread cannot overlap them (the imports hold the GIL),
so a run command forks this process first thing: it imports MLflow while the parent works,
then makes the MLflow calls the parent sends it over a pipe (:class:`RemoteRun` mirrors
:class:`auvctl.tracking.Run`). Calls are synchronous, so an error surfaces at the call that
caused it, with its own type; the one exception is opening the store, sent ahead as soon as
the config is known (:meth:`TrackingProcess.send_ahead`) and collected when a run needs it.

Nothing is left RUNNING: the process ignores SIGINT/SIGTERM (the parent ends the runs, as
KILLED, when it is interrupted), and when the pipe closes without a goodbye (the parent was
killed), it ends every run it still holds as KILLED itself.

How long a call is waited for (:meth:`TrackingProcess._await_answer`): on a local store (sqlite,
a folder) as long as the process lives, since on a loaded machine its calls take what they take;
on a remote one (a server, a database) until ``mlflow.timeout_s`` has passed with no answer while
the process shows no sign of life, no CPU time spent (a server that accepts and never answers
leaves it blocked on a socket, spending none; one starved on a loaded machine still gets its
slices). Without /proc to tell, ``mlflow.timeout_s`` alone. A process that died is said at once.
"""

from __future__ import annotations

import functools
import os
import signal
import time
import weakref
from collections import deque
from collections.abc import Mapping
from contextlib import contextmanager
from multiprocessing.connection import Connection
from typing import Any

from auvctl.forked import fork_server
from auvctl.options import scheme_of
from auvctl.processes import cpu_time
from auvctl.tracking.run import Interrupt, Run, outcome
from auvctl.tracking.store import (
    TrackingError,
    TrackingFault,
    end_orphans,
    end_unfinished_children,
    fetch_artifacts,
    job_runs,
    prepare_store,
    tracking_uri,
)

PROCESS_NAME = "auvctl-tracking"
DEFAULT_TIMEOUT_S = 60.0  # MLflowConfig.timeout_s
LOCAL_SCHEMES = ("", "sqlite", "file")  # stores of this machine: never timed out (scheme_of: '' is a plain path)
SLICE_S = 0.5  # a wait looks at the process this often
QUIET_S = 2.0  # no CPU time spent for this long (or timeout_s / 2, if shorter): no sign of life
_STORE_ARG = {"prepare_store": 0, "end_orphans": 0, "end_unfinished_children": 0, "job_runs": 0,
             "download_artifacts": 1}
_POSTED = "posted"  # in place of a key: the answer of a call nobody waits for (TrackingProcess.post)


def _serve(conn: Connection, holder: str = "the auvctl process") -> None:
    """The worker's loop: (op, args) in, (ok, value) out, until 'close' or EOF.

    However it leaves, every run it still holds is ended KILLED first: a run whose parent died
    mid-call, or one whose opening the parent never saw (Ctrl-C while it waited for it).
    """
    # Ctrl-C, kill and the terminal closing are the parent's: it ends the runs KILLED (were
    # this process to end them too, on a signal to the whole group, the parent would find it
    # gone and end them FAILED); when the parent itself dies, the pipe's EOF tells this one
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)
    runs: dict[str, Any] = {}
    reason = f"{holder} was killed"  # (the pipe's EOF: the process that held the runs is gone)
    try:
        try:
            import mlflow  # noqa: F401 - the point of this process: load it while the parent works
            import mlflow.store.tracking.sqlalchemy_store  # noqa: F401 - the store's ~1 s of imports
        except Exception as exc:  # noqa: BLE001 - reported on the first call
            failure: BaseException | None = exc
        else:
            failure = None
        while True:
            try:
                op, args = conn.recv()
            except Exception:  # noqa: BLE001 - EOF (the parent is gone) or a message cut short
                return
            if op == "close":
                reason = "interrupted"
                conn.send((True, None))
                return
            try:
                if failure is not None:
                    raise failure
                answer = (True, _dispatch(runs, op, args))
            except Exception as exc:  # noqa: BLE001 - every error goes back to the caller
                answer = (False, _portable(exc))
            conn.send(answer)  # OSError (the parent died meanwhile) leaves through the finally
    except OSError:
        pass
    finally:
        for run in runs.values():
            try:
                run.end("killed", reason)
            except Exception:  # noqa: BLE001, S110 - the others still get ended
                pass


def _dispatch(runs: dict[str, Any], op: str, args: tuple) -> Any:
    if op == "prepare_store":
        return prepare_store(*args)
    if op == "download_artifacts":
        return fetch_artifacts(*args)
    if op == "end_orphans":
        return end_orphans(*args)
    if op == "end_unfinished_children":
        return end_unfinished_children(*args)
    if op == "job_runs":
        return job_runs(*args)
    if op == "open":
        run = Run(*args)
        runs[run.run_id] = run
        return run.run_id, run.info.experiment_id
    run_id, *rest = args
    run = runs[run_id]
    if op == "end":
        del runs[run_id]
        run.end(*rest)
        return run.status
    method, call_args = rest
    if method not in RemoteRun.FORWARDED:
        raise ValueError(f"not a Run method: {method}")
    return getattr(run, method)(*call_args)


def _portable(exc: BaseException) -> BaseException:
    """The exception itself if it pickles, else a TrackingError carrying its text."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        return TrackingError(f"{type(exc).__name__}: {exc}")


# The handles of this process: a child forked from it (the figure server, a renderer) closes its
# copies of their pipes at once, so a worker sees its pipe close when its parent dies, not when
# every child has ended too. (Registered once; the set, not configuration, is what it needs.)
_handles: weakref.WeakSet[TrackingProcess] = weakref.WeakSet()


def _detach_in_child() -> None:
    for handle in list(_handles):
        handle.detach()
    _handles.clear()


os.register_at_fork(after_in_child=_detach_in_child)


class TrackingProcess:
    """The parent's handle on the worker: start it early, call it, close it."""

    def __init__(self, interrupt: Interrupt | None = None, holder: str = "the auvctl process") -> None:
        """``holder``: what this process is, as the reason of runs it leaves open when it dies."""
        self.interrupt = interrupt if interrupt is not None else Interrupt()  # its command's (Tracker.interrupt)
        self._conn, self._process = fork_server(functools.partial(_serve, holder=holder), PROCESS_NAME)
        self.used = False
        # what the answers still in the pipe belong to, in order: a call sent ahead (its key),
        # or a call Ctrl-C interrupted while it waited (a token nobody waits for any more)
        self._outstanding: deque[Any] = deque()
        self._ahead: dict[tuple, tuple[bool, Any]] = {}  # answers of calls sent ahead, by key
        self._ahead_ops: set[str] = set()
        self._store: str | None = None  # the URI the runs go to (prepare_store's first argument)
        self._where: deque[str] = deque()  # the store each call in _outstanding talks to
        self.timeout_s = DEFAULT_TIMEOUT_S  # a remote store's call, unanswered with the process idle (mlflow.timeout_s)
        self._broken: TrackingError | None = None  # a call timed out: the worker is gone, say why again
        self._posted_error: BaseException | None = None  # what a posted call met, raised by the next call
        self._open: set[str] = set()  # the runs the worker holds: this process ends them if it dies
        _handles.add(self)  # (after the fork above: the worker closes the parent's end itself)

    def _send(self, op: str, args: tuple, key: Any) -> None:
        if op == "prepare_store":
            self._store = args[0]
        where = args[_STORE_ARG[op]] if op in _STORE_ARG else self._store  # (a run's: the store prepared)
        with _signals_held(self.interrupt):  # a message cut in half by Ctrl-C would desynchronise the pipe
            self._conn.send((op, args))
            self._outstanding.append(key)
            self._where.append(where or tracking_uri(None))

    def send_ahead(self, op: str, *args: Any) -> None:
        """Start a call now (its arguments hashable); a later ``call`` with the same arguments
        collects its answer."""
        self.used = True
        self._ahead_ops.add(op)
        try:
            self._send(op, args, (op, args))
        except OSError:
            pass  # the later call meets the dead process and says so

    def post(self, op: str, *args: Any) -> None:
        """Send a call without waiting for its answer (a training run's metrics, once an
        episode: the loop need not wait for sqlite's commit); an error it met is raised by the
        next call."""
        self.used = True
        if self._broken is not None:
            raise self._broken
        try:
            self._drain()  # (answers left unread would fill the pipe and stall the worker)
            self._send(op, args, _POSTED)
        except (EOFError, OSError) as exc:
            self._end_orphaned()
            raise TrackingFault(f"the tracking process ended unexpectedly ({exc or type(exc).__name__})") from None

    def _drain(self) -> None:
        """Read the answers of posted calls that have arrived, keeping the first error."""
        while self._outstanding and self._outstanding[0] is _POSTED and self._conn.poll(0):
            with _signals_held(self.interrupt):
                ok, value = self._conn.recv()
                self._outstanding.popleft()
                self._where.popleft()
            if not ok and self._posted_error is None:
                self._posted_error = value

    def call(self, op: str, *args: Any) -> Any:
        self.used = True
        if self._broken is not None:
            raise self._broken
        try:
            key: Any = (op, args) if op in self._ahead_ops else None
            if key is not None and key in self._ahead:
                answer = self._ahead.pop(key)
            else:
                if key is None or key not in self._outstanding:  # not sent ahead: send it now
                    key = object()
                    self._send(op, args, key)
                answer = self._receive(key)
        except (EOFError, OSError) as exc:
            self._end_orphaned()
            raise TrackingFault(f"the tracking process ended unexpectedly ({exc or type(exc).__name__})") from None
        ok, value = answer
        if ok and op == "open":  # (kept first: whatever is raised below, the runs held are known)
            self._open.add(value[0])
        elif ok and op == "end":
            self._open.discard(args[0])
        if self._posted_error is not None:  # a posted call failed earlier: that is the news
            error, self._posted_error = self._posted_error, None
            raise error
        if not ok:
            raise value
        return value

    def _give_up(self, store: str) -> None:
        """A remote store's call went ``timeout_s`` unanswered, the worker idle (a server that
        accepts connections and never answers): stop the worker; its runs stay RUNNING until a
        later command finds their owner gone."""
        from auvctl.tracking.store import redact

        self._process.kill()
        self._open = set()  # not ended from here either: the store does not answer
        self._broken = TrackingError(f"the tracking store at {redact(store)} did not answer within "
                                     f"{self.timeout_s:g} s (mlflow.timeout_s), its tracking process idle, waiting")
        raise self._broken

    def _await_answer(self) -> None:
        """Return once the answer at the head of the pipe can be read; see the module's
        docstring for how long that is waited for. A worker found dead raises EOFError (even
        while a process it forked holds its end of the pipe open, so no EOF comes)."""
        store = self._where[0]
        local = scheme_of(store) in LOCAL_SCHEMES
        slice_s = min(SLICE_S, max(0.01, self.timeout_s / 4))
        quiet_s = min(QUIET_S, self.timeout_s / 2)
        spent = None if local else cpu_time(self._process.pid)  # None: no /proc, the elapsed time alone
        started = last_life = looked = time.monotonic()
        while not self._conn.poll(slice_s):  # Ctrl-C may strike here: nothing read yet
            if not self._process.is_alive():
                if self._conn.poll(0):  # its last answer, sent as it left
                    return
                raise EOFError(f"exit code {self._process.exitcode}")
            if local:
                continue
            now = time.monotonic()
            seen = None if spent is None else cpu_time(self._process.pid)
            if seen is not None and seen != spent:
                spent, last_life = seen, now
            elif now - looked > 4 * slice_s + 1.0:  # this process was stopped or starved itself: the
                last_life = now  # worker's silence over that gap says nothing
            looked = now
            if now - started >= self.timeout_s and (spent is None or now - last_life >= quiet_s):
                self._give_up(store)

    def _end_orphaned(self) -> None:
        """The worker died (kill -9, the OOM killer) holding runs: end them as FAILED from here."""
        runs, self._open = self._open, set()
        if not runs or self._store is None:
            return
        try:
            import mlflow

            client = mlflow.MlflowClient(self._store)
            status = "KILLED" if self.interrupt.requested else "FAILED"  # (the user's interrupt took it too)
            for run_id in runs:
                client.set_tag(run_id, "reason", "the tracking process died (killed?) while the run was going")
                client.set_terminated(run_id, status=status)
        except Exception:  # noqa: BLE001, S110 - the next command ends them (their owner is gone)
            pass

    def _receive(self, wanted: Any) -> tuple[bool, Any]:
        """Read answers up to ``wanted``'s: those of calls sent ahead are kept, stale ones dropped."""
        while True:
            key = self._outstanding[0]
            self._await_answer()  # Ctrl-C may strike here: nothing read yet
            with _signals_held(self.interrupt):  # but not between reading an answer and marking it read
                received = self._conn.recv()
                self._outstanding.popleft()
                self._where.popleft()
            if key is wanted or (isinstance(key, tuple) and key == wanted):
                return received
            if key is _POSTED and not received[0] and self._posted_error is None:
                self._posted_error = received[1]
            if isinstance(key, tuple):
                self._ahead[key] = received

    def detach(self) -> None:
        """In a forked child: close its copy of the pipe without talking to the process."""
        self._conn.close()

    def close(self) -> None:
        """Wait for the worker to finish its calls and leave; one never used is just stopped.
        (Once: a second close finds the pipe closed and does nothing.)"""
        _handles.discard(self)
        if self._conn.closed:
            return
        try:
            if not self.used or self._broken is not None:
                self._process.kill()  # mid-import at worst: it holds no run, writes nothing
            else:
                try:
                    self.call("close")
                except TrackingError:
                    pass
        finally:
            self._conn.close()  # EOF for the worker whatever happened above
            self._process.join(timeout=30)
            if self._process.is_alive():
                self._process.kill()  # stuck for 30 s after the pipe closed: its runs wait for the next command


@contextmanager
def _signals_held(interrupt: Interrupt | None = None):
    """SIGINT, SIGTERM and SIGHUP wait (they are delivered at the end of the block): blocked in
    this thread, and, taken by another thread, deferred by the command's handler (``interrupt``;
    see :class:`~auvctl.tracking.run.Interrupt`), then raised here once the block is done."""
    held = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    if interrupt is not None:
        interrupt.critical += 1
    try:
        yield
    finally:
        if interrupt is not None:
            interrupt.critical -= 1
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    if interrupt is not None and interrupt.deferred and not interrupt.critical:
        interrupt.deferred = False
        raise KeyboardInterrupt("a signal held while a message crossed the pipe")


class _Info:
    def __init__(self, run_id: str, experiment_id: str):
        self.run_id, self.experiment_id = run_id, experiment_id


class RemoteRun:
    """:class:`auvctl.tracking.Run`, its MLflow calls made by the tracking process."""

    FORWARDED = ("set_tags", "log_params", "log_metrics", "log_text", "log_table", "log_files", "fail", "flush")

    def __init__(self, worker: TrackingProcess, experiment_id: str, name: str, tags: Mapping[str, str],
                 parent_run_id: str | None = None, resume_run_id: str | None = None, staged: bool = False):
        self._worker = worker
        self.run_id, experiment = worker.call("open", experiment_id, name, dict(tags), parent_run_id, resume_run_id,
                                              staged)
        self.info = _Info(self.run_id, experiment)
        self.status, self.ended = "FINISHED", False

    def __enter__(self) -> RemoteRun:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.status = self._worker.call("end", self.run_id, *outcome(exc_type, exc, self._worker.interrupt))
        self.ended = True
        return False

    def _forward(self, method: str, *args: Any) -> Any:
        return self._worker.call("run", self.run_id, method, args)

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        self._forward("set_tags", dict(tags))

    def log_params(self, params: Mapping[str, Any]) -> None:
        self._forward("log_params", dict(params))

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        self._worker.post("run", self.run_id, "log_metrics", (dict(metrics), step))  # not waited for

    def log_text(self, text: str, path: str) -> None:
        self._forward("log_text", text, path)

    def log_table(self, frame: Any, path: str) -> None:
        self._forward("log_table", frame, path)

    def log_files(self, paths: list[Any], folder: str) -> None:
        self._forward("log_files", list(paths), folder)

    def fail(self, reason: str) -> None:
        self.status = "FAILED"
        self._forward("fail", reason)

    def flush(self) -> None:
        self._forward("flush")
