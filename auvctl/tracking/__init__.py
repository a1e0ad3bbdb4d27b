"""MLflow tracking: the store, runs that always end, and what a run logs.

``mlflow`` is imported only here and only when a run command runs (it costs ~2 s).
The default store is embedded: ``sqlite:///runs/mlflow.db`` with artifacts under
``runs/artifacts``. Two processes creating a fresh sqlite store at once corrupt it, so the
store is created once, under a file lock, before any job starts.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from auvctl.tracking.run import LOGGED_ARTIFACTS_TAG, Interrupt, Run, flatten, git_commit, outcome
from auvctl.tracking.store import (
    DEFAULT_URI,
    REACH_TIMEOUT_S,
    TrackingError,
    check_reachable,
    check_store,
    create_store,
    end_orphans,
    fetch_artifacts,
    prepare_store,
    redact,
    tracking_uri,
)

__all__ = ["DEFAULT_URI", "LOGGED_ARTIFACTS_TAG", "PARENT_ENV", "PROCESS_ENV", "REACH_TIMEOUT_S", "Interrupt", "Run",
           "Tracker", "TrackingError", "artifact_fetcher", "check_reachable", "check_store", "create_store",
           "end_orphans", "fetch_artifacts", "flatten", "git_commit", "outcome", "prepare_store", "redact",
           "tracking_uri"]

PARENT_ENV = "AUVCTL_PARENT_RUN_ID"
PROCESS_ENV = "AUVCTL_TRACKING_PROCESS"  # "0": make the MLflow calls in-process


def _can_fork() -> bool:
    from auvctl.forked import can_fork

    return os.environ.get(PROCESS_ENV, "1") != "0" and can_fork()


class Tracker:
    """The store's calls of one run command: made by a forked tracking process when the command
    holds one (:meth:`forked`), in-process otherwise (the Python API, ``AUVCTL_TRACKING_PROCESS=0``,
    a platform without ``fork``). It holds the command's :class:`Interrupt`: the runs it opens end
    KILLED once that is set."""

    def __init__(self, process: Any = None, interrupt: Interrupt | None = None) -> None:
        self.process = process  # a TrackingProcess (auvctl.tracking.process) or None
        self.runs: list[Any] = []  # opened by this process: what an interrupt's message can say it ended
        self.runs_opened = 0  # asked to open (one interrupted while it opened is in no list)
        self.interrupt = interrupt if interrupt is not None else (
            process.interrupt if process is not None else Interrupt())

    @classmethod
    @contextmanager
    def forked(cls, interrupt: Interrupt | None = None) -> Iterator[Tracker]:
        """A tracker whose MLflow calls go to a process forked now, which starts loading MLflow
        while this one composes and simulates; closed (its runs ended) when the block ends."""
        if not _can_fork():
            yield cls(interrupt=interrupt)
            return
        from auvctl.tracking.process import TrackingProcess

        process = TrackingProcess(interrupt)
        try:
            yield cls(process)
        finally:
            process.close()

    @classmethod
    def for_worker(cls) -> Tracker:
        """In a multirun's local worker process (joblib): one forked tracker for the rest of the
        process's life, shared by the jobs it runs. A worker SIGKILLed by an aborted sweep then
        leaves no run RUNNING (its tracking process sees the pipe close), and an interrupt never
        lands inside an MLflow call. (Kept per process: a worker's jobs each unpickle a session.)"""
        global _worker_tracker
        if _worker_tracker is None or _worker_tracker[0] != os.getpid():
            if not _can_fork():
                return cls()
            import atexit

            from auvctl.tracking.process import TrackingProcess

            process = TrackingProcess(_handlers_interrupt(), holder="the job's process (a launcher's worker)")
            # Closed when the worker exits (a submitit job's process does, after its job): before
            # multiprocessing's own exit handler (registered earlier, so run later), which would
            # wait for ever on this child that ignores SIGTERM and ends only when its pipe closes.
            atexit.register(process.close)
            _worker_tracker = (os.getpid(), cls(process))
        return _worker_tracker[1]

    def expect_experiment(self, uri: str, experiment: str, artifact_root: str) -> None:
        """Have the tracking process open the store now, while the CLI still composes and
        simulates; :meth:`open_experiment` with the same arguments collects the answer."""
        if self.process is not None:
            self.process.send_ahead("prepare_store", uri, experiment, artifact_root)

    def set_timeout(self, seconds: float) -> None:
        """The longest a call to the store may take (mlflow.timeout_s), in the tracking process and,
        through MLflow's own HTTP timeout, in-process."""
        os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", str(max(1, round(seconds))))
        if self.process is not None:
            self.process.timeout_s = float(seconds)

    def expect_orphans(self, uri: str) -> None:
        """Have the tracking process look for runs left RUNNING by dead processes now;
        :meth:`end_orphaned_runs` collects the answer."""
        if self.process is not None:
            self.process.send_ahead("end_orphans", uri)

    def end_orphaned_runs(self, uri: str) -> list[str]:
        """End as KILLED the runs of the store at ``uri`` left RUNNING by processes that are gone
        (killed before they could end them); their ids. See :mod:`auvctl.tracking.owner`."""
        if self.process is not None:
            return self.process.call("end_orphans", uri)
        return end_orphans(uri)

    def end_unfinished_children(self, uri: str, parent_run_id: str) -> list[str]:
        """:func:`~auvctl.tracking.store.end_unfinished_children`, in the tracking process when there is one."""
        from auvctl.tracking.store import end_unfinished_children

        if self.process is not None:
            return self.process.call("end_unfinished_children", uri, parent_run_id)
        return end_unfinished_children(uri, parent_run_id)

    def job_runs(self, uri: str, parent_run_id: str) -> list[tuple[str, str | None, str]]:
        """:func:`~auvctl.tracking.store.job_runs`, in the tracking process when there is one."""
        from auvctl.tracking.store import job_runs

        if self.process is not None:
            return [tuple(run) for run in self.process.call("job_runs", uri, parent_run_id)]
        return job_runs(uri, parent_run_id)

    def open_experiment(self, uri: str, experiment: str, artifact_root: str) -> str:
        """:func:`prepare_store`, in the tracking process when there is one."""
        if self.process is not None:
            return self.process.call("prepare_store", uri, experiment, artifact_root)
        return prepare_store(uri, experiment, artifact_root)

    def open_run(self, experiment_id: str, name: str, tags: Mapping[str, str], parent_run_id: str | None = None,
                 resume_run_id: str | None = None, staged: bool = False) -> Any:
        """A :class:`Run`, or its :class:`~auvctl.tracking.process.RemoteRun` twin in the tracking process."""
        self.runs_opened += 1
        if self.process is not None:
            from auvctl.tracking.process import RemoteRun

            run = RemoteRun(self.process, experiment_id, name, tags, parent_run_id, resume_run_id, staged)
        else:
            run = Run(experiment_id, name, tags, parent_run_id, resume_run_id, staged, interrupt=self.interrupt)
        self.runs.append(run)
        return run

    @property
    def runs_killed(self) -> int:
        """This process's runs that an interrupt met open: ended KILLED, not ended (the tracking
        process ends them so), or interrupted while they opened."""
        return (sum(1 for run in self.runs if run.status == "KILLED" or not run.ended)
                + self.runs_opened - len(self.runs))

    def download_artifacts(self, uri: str, store: str | None) -> Path:
        """A ``runs:/<run_id>/<path>`` artifact as a local path, from ``store`` (a config's
        mlflow.tracking_uri; see :func:`tracking_uri`); ArtifactError when it cannot be fetched."""
        store = tracking_uri(store)
        if self.process is not None:
            return Path(self.process.call("download_artifacts", uri, store))
        return Path(fetch_artifacts(uri, store))

    def artifact_fetcher(self, store: str | None) -> Callable[[str], Path]:
        """``runs:/`` URI -> local path from ``store``: what the library's ``fetch=`` takes."""
        return functools.partial(self.download_artifacts, store=store)


_worker_tracker: tuple[int, Tracker] | None = None  # (pid, tracker) of Tracker.for_worker


def _handlers_interrupt() -> Interrupt | None:
    """The interrupt flag this process's SIGTERM handler sets, where it inherited the command's
    (a tune worker, forked): its tracking process must share it, so that a signal mid-message is
    deferred to the message's end (see :class:`~auvctl.tracking.run.Interrupt`)."""
    import signal

    handler = signal.getsignal(signal.SIGTERM)
    bound = getattr(handler, "args", ())
    return bound[0] if isinstance(handler, functools.partial) and bound and isinstance(bound[0], Interrupt) else None


def artifact_fetcher(store: str | None) -> Callable[[str], Path]:
    """In-process ``runs:/`` fetching from ``store``, for the Python API (``auvctl.simulate(fetch=...)``)."""
    return Tracker().artifact_fetcher(store)
