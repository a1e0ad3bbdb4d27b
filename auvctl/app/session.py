"""What the application hands around instead of keeping it in module globals."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auvctl.processes import parent_of

if TYPE_CHECKING:
    from auvctl.figures.render import FigureServer
    from auvctl.tracking import Interrupt, Tracker

RUNS_DIR = Path("runs")  # outputs, checkpoints, auvctl's own configs and the default store, in the working folder


@dataclass
class Lifetime:
    """What ``main()`` learns of the command its process ran, to choose how the process ends."""

    ran: bool = False  # a run command ran to its report: everything is written, closed, ended
    used_workers: bool = False  # joblib's workers ran its jobs: their exit handlers must run


MAIN_PID_ENV = "AUVCTL_MAIN_PID"  # the auvctl process a multirun's local worker processes belong to


def is_local_worker() -> bool:
    """This process is a worker the auvctl process started for its multirun's jobs on this
    machine (executor=local with jobs > 1; local_submitit, whose job is the child of a submitit
    controller auvctl started), not the auvctl process itself, nor a worker on another machine
    (Ray, SLURM)."""
    main = os.environ.get(MAIN_PID_ENV, "")
    return main.isdigit() and int(main) != os.getpid() and main_is_alive(int(main))


def main_is_alive(main: int) -> bool:
    """The auvctl process ``main`` is still this worker's parent (or, for a submitit local job,
    its parent's parent): while it lives, it is; once it dies, the orphan is re-parented."""
    parent = os.getppid()
    if parent == main:
        return True
    return os.environ.get("SUBMITIT_EXECUTOR") == "local" and parent_of(parent) == main


@dataclass
class Session:
    """What a run command hands its checks and each of its jobs, in place of module globals:
    the command, the store's calls (``tracker``, with the command's interrupt flag), how errors
    show (``debug``), the working folder's ``runs/`` and the figure server (``figures``; None:
    the figures' renderers are forked from the job's process).

    A multirun's executor pickles each job, and this with it, to worker processes: there it
    arrives as a session of that worker (:func:`_worker_session`), with the worker's own tracker
    and no figure server. ``within_job``: a multirun's job that an executor runs elsewhere (Ray,
    submitit), whose own chunks and workers run where it runs (:meth:`executor`).
    """

    command: str
    tracker: Tracker
    debug: bool = False
    runs_dir: Path = RUNS_DIR
    figures: FigureServer | None = None
    within_job: bool = False

    def executor(self, cfg: Any) -> Any:
        """Where this job's own parallel work (chunks, a front's shares, tune's workers) runs:
        ``cfg.executor``, or, in a multirun's job run elsewhere, processes of where it runs (the
        run's config still says what the sweep was given)."""
        if not self.within_job:
            return cfg.executor
        from auvctl.config.app import ExecutorSettings

        return ExecutorSettings()

    @property
    def interrupt(self) -> Interrupt:
        return self.tracker.interrupt

    @property
    def parent_run_id(self) -> str | None:
        """The multirun's parent run: Hydra sets it in each job's environment, wherever the job runs."""
        from auvctl.tracking import PARENT_ENV

        return os.environ.get(PARENT_ENV)

    @property
    def job_tags(self) -> dict[str, str]:
        """A multirun job's run tags: its job number (which job a KILLED attempt's run was)."""
        from auvctl.app.jobs.sweep import JOB_ENV

        job = os.environ.get(JOB_ENV) if self.parent_run_id else None
        return {"job": job} if job else {}

    @property
    def swept(self) -> tuple[str, ...]:
        """The keys a multirun's jobs differ in (the launcher sets them in each job's environment)."""
        from auvctl.app.jobs.sweep import SWEPT_ENV

        return tuple(os.environ.get(SWEPT_ENV, "").split())

    def run_name(self, *words: str, overrides: list[str]) -> str:
        """A run's name that says what differs from its siblings (``eval iismc lam=2 xi=0.01``) and
        the experiment preset it ran (``compare observed_disturbance``)."""
        from auvctl.app.jobs.sweep import run_label, single_label

        presets = [o.partition("=")[2] for o in overrides if o.lstrip("+").startswith("experiment=")
                   and "experiment" not in self.swept]
        # a job of a multirun: what differs from its siblings; a run of its own: what it ran with
        label = run_label(overrides, self.swept) if self.parent_run_id or self.swept else single_label(overrides)
        return " ".join(w for w in (*words, *presets, label) if w)

    def fetcher(self, store: str | None) -> Callable[[str], Path]:
        """``runs:/`` URI -> local path from ``store``, through this session's tracker."""
        return self.tracker.artifact_fetcher(store)

    def __reduce__(self) -> tuple[Any, tuple]:
        return _worker_session, (self.command, self.debug, str(self.runs_dir), self.within_job)


def _worker_session(command: str, debug: bool, runs_dir: str, within_job: bool = False) -> Session:
    """A session unpickled in a job's worker process: a local worker keeps a forked tracker for
    its life (its runs end even if it is SIGKILLed); a remote one tracks in-process."""
    from auvctl.tracking import Tracker

    return Session(command, Tracker.for_worker() if is_local_worker() else Tracker(), debug, Path(runs_dir),
                   within_job=within_job)
