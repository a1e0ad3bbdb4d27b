"""A run that is never left RUNNING, and what it logs."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import auvctl
from auvctl.options import redact_text
from auvctl.tracking.owner import OWNER_TAG, end_orphaned_runs, owner


@functools.cache
@functools.cache
def git_commit() -> str:
    """The commit of the auvctl source tree, or 'unknown' outside a checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(auvctl.__file__).parent, capture_output=True,
                             text=True, timeout=2, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}; lists become their string form (MLflow params are strings)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value if not isinstance(value, (list, tuple)) else str(list(value))
    return flat


class Interrupt:
    """Set by the CLI's SIGINT/SIGTERM handler (a plain attribute: a signal handler must not
    take a lock): whatever fails next is the interrupt. One per run command, held by its
    :class:`~auvctl.tracking.Tracker` and handed to the runs it opens."""

    def __init__(self) -> None:
        self.requested = False
        self.at = 0.0  # time.monotonic() of the first signal
        # Inside a message to the tracking process (``critical`` > 0) the handler only notes the
        # signal (``deferred``) and the message's end raises it: the signal mask that holds it
        # there is the main thread's, and a signal that another thread (torch's, numba's, rich's)
        # took still runs the handler in the main thread, mid-message (the pipe desynchronised,
        # both ends waiting: a CI hang of `train` on SIGTERM to its group)
        self.critical = 0
        self.deferred = False


def outcome(exc_type: type[BaseException] | None, exc: BaseException | None,
            interrupt: Interrupt | None = None) -> tuple[str | None, str]:
    """How a ``with`` block left a run: (None, ''), ('killed', 'interrupted') or ('failed', reason)."""
    if exc_type is None:
        return None, ""
    if issubclass(exc_type, KeyboardInterrupt) or (interrupt is not None and interrupt.requested):
        return "killed", "interrupted"
    return "failed", f"{exc_type.__name__}: {exc}"


class Run:
    """An MLflow run that is never left RUNNING: ``with Run(...) as run:`` ends it as FINISHED,
    FAILED (an exception or a diverged result) or KILLED (Ctrl-C).

    A ``staged`` run gathers what it logs (tags, params, metrics, and its files in a local
    folder) and writes it all when it ends: one batched call and one artifact upload instead
    of ~20 round trips to the store (each sqlite commit costs 5-40 ms). For the short runs of
    simulate, eval and compare, whose results all arrive at the end anyway; a training run
    logs as it goes (unstaged), so the UI follows it live.
    """

    def __init__(self, experiment_id: str, name: str, tags: Mapping[str, str], parent_run_id: str | None = None,
                 resume_run_id: str | None = None, staged: bool = False, interrupt: Interrupt | None = None):
        """A new run, or with ``resume_run_id`` that existing run, set RUNNING again; ``interrupt``
        (its command's) makes whatever ends the block after an interrupt end it KILLED."""
        self._interrupt = interrupt
        import mlflow

        self._mlflow = mlflow
        self._client = mlflow.MlflowClient()
        self._staged = _Staged() if staged else None
        self._tables: list[dict[str, str]] = []  # the loggedArtifacts tag's entries
        if resume_run_id:
            self._client.update_run(resume_run_id, status="RUNNING")
            resumed = self._client.get_run(resume_run_id)
            self.info = resumed.info
            self.run_id = self.info.run_id
            self._tables = json.loads(resumed.data.tags.get(LOGGED_ARTIFACTS_TAG, "[]"))
            self.set_tags({"resumed": "true", OWNER_TAG: owner()})  # its owner now
        else:
            commit = git_commit()
            # (the mlflow.source tags are what the UI's Source and Version columns show)
            all_tags = {"auvctl.version": auvctl.__version__, "git_commit": commit, OWNER_TAG: owner(),
                        "mlflow.source.type": "LOCAL",
                        "mlflow.source.name": f"auvctl {tags.get('command', '')}".strip(),
                        **({"mlflow.source.git.commit": commit} if commit != "unknown" else {}),
                        **{k: redact_text(str(v)) for k, v in tags.items()}}  # (an overrides tag may hold a URI)
            if parent_run_id:
                all_tags["mlflow.parentRunId"] = parent_run_id
            self.info = self._client.create_run(experiment_id, run_name=redact_text(name), tags=all_tags).info
            self.run_id = self.info.run_id
        self.status, self.ended = "FINISHED", False

    def __enter__(self) -> Run:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.end(*outcome(exc_type, exc, self._interrupt))
        self.ended = True
        return False

    def end(self, ended: str | None, reason: str = "") -> None:
        """Write what is staged and terminate the run: ``ended`` None is FINISHED (FAILED after
        :meth:`fail`), 'killed' KILLED, 'failed' FAILED, with the reason as a tag."""
        try:
            if ended is not None:
                self.status = "KILLED" if ended == "killed" else "FAILED"
                self.set_tags({"status": ended, "reason": reason[:5000]})
                # a multirun's jobs in worker processes that were killed with it (joblib
                # SIGKILLs its workers when a sweep is interrupted) cannot end their own runs
                with contextlib.suppress(Exception):
                    end_orphaned_runs(self._client, [self.info.experiment_id],
                                      f"tags.`mlflow.parentRunId` = '{self.run_id}'")
            try:
                self.flush()
            except Exception as exc:
                # what it gathered did not reach the store: the run must not look FINISHED
                if self.status == "FINISHED":
                    self.status = "FAILED"
                with contextlib.suppress(Exception):
                    self._client.set_tag(self.run_id, "reason", f"writing the run failed: {type(exc).__name__}: "
                                                                f"{str(exc)[:4000]}")
                raise
        finally:  # whatever happened above, the run ends
            try:
                self._client.set_terminated(self.run_id, status=self.status)
            except Exception as exc:
                from auvctl.tracking.store import TrackingError

                first = _root_cause(exc)
                raise TrackingError(f"could not end run {self.run_id} in the store ({first}); the next auvctl "
                                    "command on this store ends it as KILLED") from exc

    def flush(self) -> None:
        """Write what a staged run has gathered so far (nothing to do for an unstaged one)."""
        staged = self._staged
        if staged is None:
            return
        from mlflow.entities import RunTag

        try:
            if staged.tables:  # what mlflow.log_table records, so the UI and mlflow.load_table find them
                self._tables += [t for t in staged.tables if t not in self._tables]
                staged.tags[LOGGED_ARTIFACTS_TAG] = json.dumps(self._tables)
            self._client.log_batch(self.run_id, metrics=staged.metrics,
                                   params=[_param(k, v) for k, v in staged.params.items()],
                                   tags=[RunTag(k, v) for k, v in staged.tags.items()])
            if staged.folder is not None and any(staged.folder.iterdir()):
                self._client.log_artifacts(self.run_id, str(staged.folder))
        finally:
            staged.close()
            self._staged = _Staged()

    def fail(self, reason: str) -> None:
        """End as FAILED (a diverged episode), with the reason as a tag."""
        self.status = "FAILED"
        self.set_tags({"reason": reason[:5000]})

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        from mlflow.entities import RunTag

        tags = {k: redact_text(str(v)) for k, v in tags.items()}  # no password in the store, as for params
        if self._staged is not None:
            self._staged.tags.update(tags)
            return
        self._client.log_batch(self.run_id, tags=[RunTag(k, v) for k, v in tags.items()])

    def log_params(self, params: Mapping[str, Any]) -> None:
        if self._staged is not None:
            self._staged.params.update(params)
            return
        self._client.log_batch(self.run_id, params=[_param(k, v) for k, v in params.items()])

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        """One batched call (NaN and None are left out: MLflow's UI cannot plot them)."""
        import math
        import time

        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, int(step)) for k, v in metrics.items()
                 if v is not None and math.isfinite(v)]
        if self._staged is not None:
            self._staged.metrics.extend(items)
            return
        self._client.log_batch(self.run_id, metrics=items)  # MLflow splits it into its batch limits

    def log_text(self, text: str, path: str) -> None:
        if self._staged is not None:
            self._staged.path(path).write_text(text)
            return
        self._client.log_text(self.run_id, text, path)

    def log_table(self, frame, path: str) -> None:
        """The table three ways, with column names that hold no dot (:func:`table_column`):
        ``<path>.json``, what the UI shows (an MLflow table: each number to 4 significant digits,
        the index first, then ``frame.attrs["key_columns"]``, then the rest); ``<path>.full.json``
        (every digit, the columns as given: what auvctl reads back) and ``<path>.csv`` (every
        digit)."""
        flat = frame.copy()
        if hasattr(flat.columns, "levels"):
            flat.columns = [" ".join(str(c) for c in col) for col in flat.columns]
        flat = flat.reset_index()
        flat.columns = [table_column(c) for c in flat.columns]
        key = [table_column(c) for c in frame.attrs.get("key_columns", ())]
        shown = flat[[flat.columns[0], *(c for c in key if c in flat.columns[1:]),
                      *(c for c in flat.columns[1:] if c not in key)]]
        # The file mlflow.log_table writes (orient split, no index), its floats rounded here
        # (pandas' to_json keeps a number of decimals: 10 is 4 digits of a 1e-6 std). Listed
        # in the loggedArtifacts tag as mlflow.log_table lists it, so the UI and load_table find it.
        text = _split_json(shown, DISPLAY_DIGITS)
        entry = {"path": f"{path}.json", "type": "table"}
        if self._staged is not None:  # flush() adds the tag
            self._staged.path(f"{path}.json").write_text(text)
            if entry not in self._staged.tables:  # (logged again: the file is replaced, listed once)
                self._staged.tables.append(entry)
        else:
            self._client.log_text(self.run_id, text, f"{path}.json")
            if entry not in self._tables:
                self._tables.append(entry)
                self._client.set_tag(self.run_id, LOGGED_ARTIFACTS_TAG, json.dumps(self._tables))
        self.log_text(_split_json(flat), f"{path}.full.json")
        self.log_text(flat.to_csv(index=False), f"{path}.csv")  # (pandas writes each float's repr)

    def log_files(self, paths: list[Path], folder: str) -> None:
        """The files under ``folder`` of the run's artifacts ("": at their root)."""
        for path in paths:
            if self._staged is not None:
                shutil.copyfile(path, self._staged.path(f"{folder}/{Path(path).name}" if folder else Path(path).name))
            else:
                self._client.log_artifact(self.run_id, str(path), folder or None)


DISPLAY_DIGITS = 4  # significant digits of a table's numbers in the UI (the .full.json and .csv: all)


def _split_json(frame: Any, digits: int | None = None) -> str:
    """A table as JSON of orient "split" without its index, each float as repr writes it (it reads
    back to the same float), or rounded to ``digits`` significant digits; NaN and infinities as
    null (JSON has none)."""
    import numpy as np

    def cell(value: Any) -> Any:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, (int, np.integer)):
            return int(value)
        if isinstance(value, (float, np.floating)):
            if not math.isfinite(value):
                return None
            return float(value) if digits is None else float(f"{value:.{digits}g}")
        if value is None or isinstance(value, str):
            return value
        return value.isoformat() if hasattr(value, "isoformat") else str(value)

    rows = [[cell(v) for v in row] for row in frame.itertuples(index=False, name=None)]
    return json.dumps({"columns": [str(c) for c in frame.columns], "data": rows}, allow_nan=False)


def table_column(name: object) -> str:
    """A logged table's column name: dots become spaces (``smc.std`` -> ``smc std``). The MLflow
    UI's table view keys each column by its name as a TanStack Table ``accessorKey``, which
    reads a dotted key as a path into nested objects (``row["smc"]["std"]``): every cell of such
    a column shows empty (seen in Chromium against MLflow 3.18; tests/test_ui.py)."""
    return str(name).replace(".", " ")


def _root_cause(exc: BaseException) -> str:
    """The innermost error's first line ("database or disk is full", not SQLAlchemy's hints)."""
    while True:
        inner = getattr(exc, "orig", None) or exc.__cause__
        if not isinstance(inner, BaseException):
            break
        exc = inner
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


LOGGED_ARTIFACTS_TAG = "mlflow.loggedArtifacts"  # mlflow.utils.mlflow_tags.MLFLOW_LOGGED_ARTIFACTS


def _param(key: str, value: Any) -> Any:
    from mlflow.entities import Param

    return Param(key, redact_text(str(value))[:6000])  # (no password in the store) MLflow's limit on a value


class _Staged:
    """What a staged :class:`Run` has logged but not yet written."""

    def __init__(self) -> None:
        self.tags: dict[str, str] = {}
        self.params: dict[str, Any] = {}
        self.metrics: list[Any] = []
        self.tables: list[dict[str, str]] = []
        self.folder: Path | None = None

    def path(self, artifact: str) -> Path:
        """A local file for the artifact ``artifact`` (its folders created)."""
        if self.folder is None:
            self.folder = Path(tempfile.mkdtemp(prefix="auvctl-run-"))
        target = self.folder / artifact
        target.parent.mkdir(parents=True, exist_ok=True)
        return target

    def close(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)


# --- where the MLflow calls are made --------------------------------------------------------
