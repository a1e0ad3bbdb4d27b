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

from auvctl.tracking.run import INTERRUPT, LOGGED_ARTIFACTS_TAG, Run, flatten, git_commit, outcome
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

__all__ = ["DEFAULT_URI", "INTERRUPT", "LOGGED_ARTIFACTS_TAG", "PARENT_ENV", "PROCESS_ENV", "REACH_TIMEOUT_S", "Run",
           "TrackingError", "artifact_fetcher", "check_reachable", "check_store", "create_store",
           "download_artifacts", "end_orphaned_runs", "expect_experiment", "expect_orphans", "fetch_artifacts",
           "flatten", "forget_tracking_process", "git_commit", "keep_tracking_process", "open_experiment",
           "open_run", "outcome", "prepare_store", "redact", "set_timeout", "tracking_process", "tracking_uri"]

PARENT_ENV = "AUVCTL_PARENT_RUN_ID"
PROCESS_ENV = "AUVCTL_TRACKING_PROCESS"  # "0": make the MLflow calls in-process


_process: Any = None  # a TrackingProcess while a CLI run command holds one (auvctl.tracking.process)


@contextmanager
def tracking_process() -> Iterator[None]:
    """Make this block's MLflow calls in a forked process that starts loading MLflow now.

    In-process instead where ``fork`` does not exist, or with ``AUVCTL_TRACKING_PROCESS=0``.
    """
    global _process
    import multiprocessing

    if os.environ.get(PROCESS_ENV, "1") == "0" or "fork" not in multiprocessing.get_all_start_methods():
        yield
        return
    from auvctl.tracking.process import TrackingProcess

    previous, _process = _process, TrackingProcess()
    try:
        yield
    finally:
        worker, _process = _process, previous
        worker.close()


def keep_tracking_process() -> None:
    """In a multirun's worker process (joblib): a tracking process for the rest of this
    process's life, shared by the jobs it runs. A worker SIGKILLed by an aborted sweep then
    leaves no run RUNNING (its tracking process sees the pipe close), and an interrupt never
    lands inside an MLflow call."""
    global _process
    import multiprocessing

    if _process is not None or os.environ.get(PROCESS_ENV, "1") == "0" \
            or "fork" not in multiprocessing.get_all_start_methods():
        return
    from auvctl.tracking.process import TrackingProcess

    _process = TrackingProcess()


def forget_tracking_process() -> None:
    """In a forked child (a figure renderer): drop this copy of the pipe, so that the tracking
    process sees the pipe close when the CLI process dies, not when the child ends too."""
    global _process
    if _process is not None:
        _process.detach()
        _process = None


def expect_experiment(uri: str, experiment: str, artifact_root: str) -> None:
    """Have the tracking process open the store now, while the CLI still composes and
    simulates; :func:`open_experiment` with the same arguments collects the answer."""
    if _process is not None:
        _process.send_ahead("prepare_store", uri, experiment, artifact_root)


def set_timeout(seconds: float) -> None:
    """The longest a call to the store may take (mlflow.timeout_s), in the tracking process and,
    through MLflow's own HTTP timeout, in-process."""
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", str(max(1, round(seconds))))
    if _process is not None:
        _process.timeout_s = float(seconds)


def expect_orphans(uri: str) -> None:
    """Have the tracking process look for runs left RUNNING by dead processes now;
    :func:`end_orphaned_runs` collects the answer."""
    if _process is not None:
        _process.send_ahead("end_orphans", uri)


def end_orphaned_runs(uri: str) -> list[str]:
    """End as KILLED the runs of the store at ``uri`` left RUNNING by processes that are gone
    (killed before they could end them); their ids. See :mod:`auvctl.tracking.owner`."""
    if _process is not None:
        return _process.call("end_orphans", uri)
    return end_orphans(uri)


def open_experiment(uri: str, experiment: str, artifact_root: str) -> str:
    """:func:`prepare_store`, in the tracking process when there is one."""
    if _process is not None:
        return _process.call("prepare_store", uri, experiment, artifact_root)
    return prepare_store(uri, experiment, artifact_root)


def open_run(experiment_id: str, name: str, tags: Mapping[str, str], parent_run_id: str | None = None,
             resume_run_id: str | None = None, staged: bool = False) -> Any:
    """A :class:`Run`, or its :class:`~auvctl.tracking.process.RemoteRun` twin in the tracking process."""
    if _process is not None:
        from auvctl.tracking.process import RemoteRun

        return RemoteRun(_process, experiment_id, name, tags, parent_run_id, resume_run_id, staged)
    return Run(experiment_id, name, tags, parent_run_id, resume_run_id, staged)


def download_artifacts(uri: str, store: str | None) -> Path:
    """A ``runs:/<run_id>/<path>`` artifact as a local path, from ``store`` (a config's
    mlflow.tracking_uri; see :func:`tracking_uri`); ArtifactError when it cannot be fetched."""
    store = tracking_uri(store)
    if _process is not None:
        return Path(_process.call("download_artifacts", uri, store))
    return Path(fetch_artifacts(uri, store))


def artifact_fetcher(store: str | None) -> Callable[[str], Path]:
    """``runs:/`` URI -> local path from ``store``: what the library's ``fetch=`` takes."""
    return functools.partial(download_artifacts, store=store)
