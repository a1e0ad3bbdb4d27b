"""The life of a run command: the names checked, the tracking process forked, the jobs checked,
the figure server forked, Hydra launched (or a batched multirun), results gathered, runs always
ended, the report printed."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import json
import os
import signal
import sys
import threading
import time
import traceback
import uuid
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from auvctl.app.checks import (
    REMOTE_EXECUTORS,
    CheckedJob,
    check_jobs,
    check_objective,
    check_sweep_executor,
    check_workspace,
)
from auvctl.app.errors import EXIT_INTERRUPTED, BadInput, answer_in_json, fail
from auvctl.app.jobs.sweep import (
    JOB_ENV,
    SWEPT_ENV,
    Objective,
    log_sweep_summary,
    overall_status,
    sweep_label,
    swept_keys,
)
from auvctl.app.overrides import INSPECTION_FLAGS, expand_sweeps, merge_options, with_local_configs
from auvctl.app.registry import COMMANDS
from auvctl.app.session import MAIN_PID_ENV, RUNS_DIR, Lifetime, Session, is_local_worker, main_is_alive
from auvctl.options import redact_text
from auvctl.processes import watch_in_thread

if TYPE_CHECKING:
    from auvctl.figures.render import FigureServer
    from auvctl.tracking import Interrupt, Tracker


def _run_checked_sweep(session: Session, checked: list[CheckedJob], jobs: list[list[str]], sweep_dir: Path,
                       overrides: list[str], env: dict[str, str], executor: Any) -> None:
    """A multirun, laid out as Hydra's launchers lay it out (each job in ``sweep_dir/<job>``,
    ``multirun.yaml`` beside them), run on the compositions the checks passed, where ``executor``
    (job 0's ``executor``) says: one after the other in this process (local, jobs 1, as Hydra's
    basic launcher), in ``executor.jobs`` worker processes (joblib's), as Ray tasks or as a
    submitit job array (each job's composition shipped to it: none is composed again there, but
    past KEPT_COMPOSITIONS jobs).
    ``env``: each job's environment (its parent run, the swept keys, the MLflow settings)."""
    from omegaconf import OmegaConf

    sweep_dir.mkdir(parents=True, exist_ok=True)
    whole = copy.deepcopy(checked[0].whole)  # (job 0's composition; Hydra's holds the sweep's overrides)
    whole.hydra.sweep.dir, whole.hydra.mode = str(sweep_dir), "MULTIRUN"
    whole.hydra.overrides.task = [o for o in overrides if not _is_hydras(o)]
    _add_env(whole.hydra, env)
    (sweep_dir / "multirun.yaml").write_text(redact_text(OmegaConf.to_yaml(whole)))
    if executor.name != "local":  # (a job there runs its own chunks and workers where it runs)
        session = dataclasses.replace(session, within_job=True)
    calls = [(session, job, [o for o in job_overrides if not _is_hydras(o)], sweep_dir / str(num), num, env)
             for num, (job, job_overrides) in enumerate(zip(checked, jobs, strict=True))]
    if executor.name == "local" and min(executor.jobs, len(calls)) == 1:
        for call in calls:
            _run_checked(*call)
        return
    from auvctl.app.executors import (
        SUBMITIT_CLUSTERS,
        joblib_map,
        ray_init,
        ray_map,
        ray_session,
        submitit_folder,
        submitit_map,
    )

    if executor.name == "local":
        joblib_map(_run_checked, calls, min(executor.jobs, len(calls)))
        return

    shown: set[int] = set()

    def show_progress() -> None:  # (a job elsewhere says it in its own log: here, as its result lands)
        for num in range(len(calls)):
            if num not in shown and (sweep_dir / str(num) / "result.json").is_file():
                with contextlib.suppress(OSError, ValueError):
                    _progress(json.loads((sweep_dir / str(num) / "result.json").read_text()))
                    shown.add(num)

    if executor.name == "ray":
        with ray_session(ray_init(executor)):
            ended = ray_map(_run_checked, calls, settle=True, poll=show_progress)
    else:
        ended = submitit_map(_run_checked, calls, cluster=SUBMITIT_CLUSTERS[executor.name],
                             parameters=dict(executor.submitit), folder=submitit_folder(session.runs_dir),
                             settle=True, name=f"auvctl-{session.command}", poll=show_progress, watched=False)
    for num, outcome in enumerate(ended):  # (its result.json is missing: the report says the job wrote none)
        if isinstance(outcome, BaseException):
            typer.echo(redact_text(f"auvctl: job {num} ended without a result on executor={executor.name}: "
                                   f"{_first_line(outcome)}"), err=True)


def _run_checked(session: Session, job: CheckedJob, overrides: list[str], out: Path, job_num: int | None = None,
                 env: dict[str, str] | None = None) -> None:
    """A job on the composition its checks passed (no second composition, no hydra.main): Hydra's
    files of the job written as Hydra writes them (redacted), its ``hydra.job.env_set`` and
    ``env`` set for the job, its result in ``out``. ``job_num``: its number in a multirun."""
    from omegaconf import OmegaConf

    if job.whole is None:  # (a sweep too large to keep every composition: see auvctl.app.checks.KEPT_COMPOSITIONS)
        job = job.composed()
    hydra = job.hydra
    if job_num is None:
        hydra.run.dir, hydra.mode = str(out), "RUN"
    else:
        hydra.sweep.dir, hydra.sweep.subdir, hydra.job.num = str(out.parent), str(job_num), job_num
        hydra.mode = "MULTIRUN"
    hydra.runtime.output_dir = str(out)
    _add_env(hydra, env or {})
    out.mkdir(parents=True, exist_ok=True)
    if hydra.output_subdir:  # (best effort, as the record they are: the run's own is in MLflow)
        folder = out / hydra.output_subdir
        for name, content in (("config.yaml", job.node), ("overrides.yaml", OmegaConf.create(overrides)),
                              ("hydra.yaml", OmegaConf.create({"hydra": hydra}))):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                (folder / name).write_text(redact_text(OmegaConf.to_yaml(content)))
            except OSError:  # a full disk: no half-written file left behind
                (folder / name).unlink(missing_ok=True)
    env = {str(k): str(v) for k, v in (hydra.job.env_set or {}).items()}
    saved = {key: os.environ.get(key) for key in env}
    os.environ.update(env)
    try:
        _run_job_in(session, job.node, overrides, out, job_num)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _add_env(hydra: Any, env: dict[str, str]) -> None:
    """``env`` into ``hydra.job.env_set``, key by key: its other values stay as written (an
    ``${oc.env:TOKEN}`` is written to the job's files as that, not as the token)."""
    from omegaconf import open_dict

    with open_dict(hydra):
        for key, value in env.items():
            hydra.job.env_set[key] = value


def _run_job_in(session: Session, cfg: Any, overrides: list[str], out: Path, job_num: int | None) -> None:
    """Run one job (``job_num``: its number in a multirun, None for a run of its own) and write
    its result.json in ``out``."""
    _watch_parent(session)
    if job_num is not None:  # (a worker runs job after job: each sets its own)
        os.environ[JOB_ENV] = str(job_num)
    try:
        result = _job_result(session, cfg, overrides)
    finally:
        os.environ.pop(JOB_ENV, None)
        _exit_if_orphaned()
    result["job"] = job_num or 0
    result["overrides"] = overrides
    result["output_dir"] = str(out)
    try:
        (out / "result.json").write_text(redact_text(json.dumps(result, indent=1)))
    except OSError as exc:  # a full disk: the report says the job wrote no result, this line why
        (out / "result.json").unlink(missing_ok=True)
        result["reason"] = f"{result.get('reason') or ''}; its result.json: {exc}".lstrip("; ")
        result["status"] = "failed"
        result.pop("store_error", None)
    if not (result.get("store_error") and job_num is None):  # (else execute says it)
        _progress(result)


def _job_result(session: Session, cfg: Any, overrides: list[str]) -> dict[str, Any]:
    """The job's result; a failing job is reported, and the sweep goes on."""
    from auvctl.app.registry import run_job

    try:
        return run_job(session, cfg, overrides)
    except Exception as exc:  # noqa: BLE001
        from auvctl.tracking import TrackingError

        if session.interrupt.requested:  # an interrupt that surfaced as another exception: stop
            raise KeyboardInterrupt from exc
        if isinstance(exc, TrackingError) and not exc.fault:  # the store, not the job: a one-line error, exit 2
            return {"status": "failed", "reason": f"TrackingError: {exc}", "controllers": {}, "store_error": str(exc),
                    "run_id": getattr(exc, "run_id", None)}
        if session.debug:
            traceback.print_exc()
        lines = [line for line in str(exc).splitlines() if line.strip()] or [""]
        return {"status": "failed", "reason": f"{type(exc).__name__}: {lines[0]}", "controllers": {},
                "run_id": getattr(exc, "run_id", None)}


# per worker process: its watch on the auvctl process started, and that process found gone
_watching, _parent_gone = threading.Event(), threading.Event()


def _watch_parent(session: Session) -> None:
    """In a job's worker process whose parent is the auvctl process (executor=local with jobs > 1,
    local_submitit): signals end the job's run as KILLED, as they do in the auvctl process, and
    when that parent dies (kill -9) the worker interrupts its job and exits (``_parent_gone``)
    instead of running the rest of the sweep for nobody."""
    if _watching.is_set() or not is_local_worker():
        return  # watching already, the auvctl process itself, or a worker elsewhere (Ray, SLURM)
    for signum in (signal.SIGINT, signal.SIGTERM, *(() if _hup_ignored() else (signal.SIGHUP,))):
        signal.signal(signum, functools.partial(_interrupt, session.interrupt))
    main = int(os.environ[MAIN_PID_ENV])

    def parent_gone() -> None:
        _parent_gone.set()
        os.kill(os.getpid(), signal.SIGTERM)  # the job's run ends KILLED, then task() exits
        time.sleep(30)
        os._exit(EXIT_INTERRUPTED)  # a job deaf to the interrupt: leave anyway

    _watching.set()
    watch_in_thread(functools.partial(main_is_alive, main), parent_gone, "auvctl-parent-watch")


def _exit_if_orphaned() -> None:
    """(A module function: Hydra's task is pickled to joblib's workers, a lock it named would not be.)"""
    if _parent_gone.is_set():  # the job's run has ended (KILLED); nobody is left to hand a job
        os._exit(EXIT_INTERRUPTED)


def draws_figures(command: str, jobs: list[list[str]]) -> bool:
    """Whether some job of ``command`` may draw: a command that draws, unless every job's command
    line switches figures off (its last ``mlflow.log_figures`` is false). A preset that switches
    them off still gets the server: it costs only matplotlib's import, ~0.5 s of CPU."""
    if not COMMANDS[command].figures:
        return False

    def switched_off(job: list[str]) -> bool:
        values = [o.partition("=")[2] for o in job if o.lstrip("+~").partition("=")[0] == "mlflow.log_figures"]
        return bool(values) and values[-1].strip().lower() == "false"

    return not all(switched_off(job) for job in jobs)


@contextmanager
def _figure_server(draws: bool) -> Iterator[FigureServer | None]:
    """A figure server for the commands that draw, forked once the jobs are checked: its
    matplotlib import (~0.5 s of CPU) still ends well before the first figure is drawn."""
    if not draws:
        yield None
        return
    from auvctl.figures.render import figure_server

    with figure_server() as server:
        yield server


def _progress(result: dict[str, Any]) -> None:
    line = f"[job {result['job']}] {' '.join(result['overrides']) or '(defaults)'}: {result['status']}"
    if result.get("reason"):
        line += f" ({result['reason']})"
    if result.get("run_id"):
        line += f" run {result['run_id']}"
    typer.echo(redact_text(line), err=True)


def execute(command: str, args: list[str], options: dict[str, Any], multirun: bool, as_json: bool,
            debug: bool, objective: Objective | None = None, batch: bool = True,
            lifetime: Lifetime | None = None) -> None:
    """The whole life of a run command; exits with 0, 1 (a job failed), 2 (bad input) or 130.
    ``lifetime`` (main()'s) learns whether the command ran to its report and used workers."""
    lifetime = lifetime if lifetime is not None else Lifetime()
    from auvctl import tracking
    from auvctl.tracking import Interrupt, Tracker

    interrupt = Interrupt()
    on_signal = functools.partial(_interrupt, interrupt)
    # Ctrl-C and kill both end the runs as KILLED, even when the KeyboardInterrupt surfaces as
    # another exception (OmegaConf, interrupted mid-composition, raises AttributeError).
    previous_int = signal.signal(signal.SIGINT, on_signal) if _default_sigint() else None
    previous_term = signal.signal(signal.SIGTERM, on_signal)
    # the terminal closed; unless started under nohup (SIGHUP ignored): a run then outlives it
    previous_hup = signal.signal(signal.SIGHUP, on_signal) if not _hup_ignored() else None
    os.environ[MAIN_PID_ENV] = str(os.getpid())  # a job whose parent this is watches it (_watch_parent)
    # OmegaConf's grammar warns of an empty element (`${oc.select:x,}`) on stderr, beside the one
    # line that refuses the value it gives
    warnings.filterwarnings("ignore", category=UserWarning, module=r"omegaconf\.grammar_visitor")
    # MLflow's own log lines ("Creating initial MLflow database tables...", an SQL error's
    # traceback) are not for a user: auvctl reports what fails in one line of its own
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "CRITICAL")
    # nor its "Downloading artifacts" bars, drawn on stderr when a policy=runs:/ or --resume is fetched
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    # nor its "View run ... at: http://..." lines, written on stdout for a tracking server's runs
    # (they would break `auvctl ... --json | jq`)
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")
    tracker = None
    try:
        overrides, flags = merge_options(args, options)
        overrides = with_local_configs(overrides)
        from auvctl.app.names import check_names

        check_names(command, overrides)  # a typo answered before Hydra, MLflow or matplotlib loads
        jobs = expand_sweeps(overrides, multirun)
        if flags and not any(f in INSPECTION_FLAGS for f in flags):  # (Hydra refused them so, after composing)
            raise BadInput(f"{flags[0]}: goes with --cfg (Hydra's inspection of the config); it starts no run")
        if any(f in INSPECTION_FLAGS for f in flags):
            from auvctl.app.inspection import show

            checked = check_jobs(command, jobs, Tracker(interrupt=interrupt))
            if len(jobs) > 1:  # Hydra inspects one composition: the first job's (the others differ in the values)
                typer.echo(f"(job 0 of {len(jobs)}: {' '.join(jobs[0])})", err=True)
            show(checked[0], flags)  # no run
            return
        # The tracking process loads MLflow while this one checks the jobs, composes and simulates
        # (pandas, and numpy, first: both processes need it; imported once, shared). Bad names
        # never get here (check_names above); the figure server forks once every check is passed.
        import pandas  # noqa: F401
        with Tracker.forked(interrupt) as tracker, _stdout_kept_for(as_json):
            checked = check_jobs(command, jobs, tracker)
            configs = [job.config for job in checked]
            uri = tracking.tracking_uri(configs[0].mlflow.tracking_uri)
            experiment = configs[0].mlflow.experiment
            check_workspace(command, multirun)
            tracking.check_store(uri)  # before any simulation; mlflow itself loads later, in the job
            tracker.set_timeout(configs[0].mlflow.timeout_s)
            tracker.expect_orphans(uri)  # runs that killed processes left RUNNING, found meanwhile
            objective = objective or Objective()
            check_objective(command, objective, configs)
            if multirun:
                check_sweep_executor(configs, RUNS_DIR)
            here = not multirun or (configs[0].executor.name == "local" and configs[0].executor.jobs == 1)
            with _figure_server(draws_figures(command, jobs)) as figures:
                session = Session(command, tracker, debug, figures=figures)
                if multirun and batch and not flags and here and _batchable(command, configs):
                    results, parent_id, summary = _launch_batched(session, overrides, jobs, configs, objective)
                else:
                    results, parent_id, summary = _launch(session, overrides, multirun, checked, jobs,
                                                          objective, lifetime)
            _say_orphans_ended(tracker, uri)
        if not multirun and results[0].get("store_error"):  # the store failed the command, not the job
            raise BadInput(results[0]["store_error"])
        lifetime.ran = True
    except BadInput as exc:
        fail(str(exc), debug, exc, as_json=as_json, command=command)
    except KeyboardInterrupt:
        _say_interrupted(tracker, command, as_json)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except Exception as exc:  # noqa: BLE001 - reported in one line unless --debug
        from auvctl.tracking import TrackingError

        if interrupt.requested:  # what an interrupt turned into
            _say_interrupted(tracker, command, as_json)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        if isinstance(exc, TrackingError) and not exc.fault:
            fail(str(exc), debug, exc, as_json=as_json, command=command)
        if debug:
            raise
        said = f"{type(exc).__name__}: {redact_text(str(exc))}"
        typer.echo(f"error: {said} (--debug shows the traceback)", err=True)
        if as_json:
            answer_in_json(command, "failed", said)
        raise typer.Exit(1) from None
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        if previous_hup is not None:
            signal.signal(signal.SIGHUP, previous_hup)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
    report = {
        "command": command,
        "status": overall_status(results),
        "reason": "; ".join(f"job {r['job']}: {r['reason']}" for r in results if r.get("reason")),
        "parent_run_id": parent_id,
        "run_ids": [r.get("run_id") for r in results],
        "runs": results,
        "tracking_uri": uri,
        "experiment": experiment,
    }
    if summary is not None:
        report["sweep"] = summary
    report = json.loads(redact_text(json.dumps(report)))  # a password typed in a URI stays off the screen
    if as_json:
        typer.echo(json.dumps(report, indent=1, allow_nan=False))
    else:
        from auvctl.app.report import print_report

        print_report(report)
    if any(r["status"] == "failed" for r in results):
        raise typer.Exit(1)



def _say_interrupted(tracker: Any, command: str, as_json: bool) -> None:
    """The interrupt's one line (and with --json its object): what it ended, that the runs had
    ended before it came (they keep FINISHED), or that nothing had started."""
    if tracker is None or not tracker.runs_opened:
        said = "interrupted before any run was created"
    elif tracker.runs_killed:
        said = "interrupted: runs ended as KILLED"
    else:
        said = "interrupted after its runs had ended (they keep their status)"
    typer.echo(said, err=True)
    if as_json:
        answer_in_json(command, "interrupted", said)


def _say_orphans_ended(tracker: Tracker, uri: str) -> None:
    """One line for the runs that processes killed before they could end them left RUNNING
    (see auvctl.tracking.owner), now ended as KILLED; best effort, never the command's failure."""
    try:
        ended = tracker.end_orphaned_runs(uri)
    except Exception:  # noqa: BLE001 - a store that fails here failed the command already
        return
    if ended:
        typer.echo(f"auvctl: ended {len(ended)} run(s) left RUNNING by auvctl processes that are gone (killed, or "
                   f"the store was full), as KILLED: {', '.join(ended)}", err=True)


REPEAT_QUIET_S = 10.0  # signals after the first that are the same stop, not a second one


def _interrupt(interrupt: Interrupt, signum: int, frame: Any) -> None:
    """The signal handler of a run command (bound to its interrupt flag), and of the processes
    forked from it that keep it (tune's workers). The first signal interrupts; those that follow
    within REPEAT_QUIET_S (SIGHUP to the group, then the command's own SIGINT to its workers; a
    second Ctrl-C) would land in the cleanup the first started and print its traceback; later
    ones interrupt again (a cleanup that hangs)."""
    now = time.monotonic()
    if interrupt.critical:  # mid-message to the tracking process: raised when the message is through
        if not interrupt.requested:
            interrupt.requested, interrupt.at = True, now
        interrupt.deferred = True
        return
    if interrupt.requested and now - interrupt.at < REPEAT_QUIET_S:
        return
    interrupt.requested, interrupt.at = True, now
    raise KeyboardInterrupt(f"signal {signum}")


def _default_sigint() -> bool:
    """Python's own Ctrl-C handler is in place (not SIG_IGN: a background job keeps ignoring it)."""
    return signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _hup_ignored() -> bool:
    """SIGHUP ignored, as `nohup` starts a command (and its children inherit): the terminal
    closing is then not a stop."""
    return signal.getsignal(signal.SIGHUP) is signal.SIG_IGN



@contextmanager
def _stdout_kept_for(as_json: bool) -> Iterator[None]:
    """With --json, stdout is the one JSON object: whatever else the jobs print there meanwhile
    (a Ray driver relays its workers' and raylet's lines to stdout) goes to stderr."""
    if not as_json:
        yield
        return

    with contextlib.redirect_stdout(sys.stderr):
        yield


def _launch(session: Session, overrides: list[str], multirun: bool, checked: list[CheckedJob],
            jobs: list[list[str]], objective: Objective,
            lifetime: Lifetime) -> tuple[list[dict[str, Any]], str | None, dict[str, Any] | None]:
    """Prepare the store, run the job (a run of its own: the composition the checks passed) or
    open the multirun's parent run and run its jobs where ``executor`` says, gather the jobs' results (and for a
    multirun its summary, the jobs ranked by ``objective``)."""
    from auvctl.tracking import PARENT_ENV, tracking_uri

    command, tracker, cfg = session.command, session.tracker, checked[0].config
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    tracker.expect_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)  # opened while Hydra composes
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S") + f"_{uuid.uuid4().hex[:8]}"
    # absolute: a job elsewhere (a Ray worker starts in the folder of its `ray start`) writes
    # its result.json where this process reads it
    run_dir = session.runs_dir.absolute() / "outputs" / command / stamp
    sweep_dir = session.runs_dir.absolute() / "multirun" / command / stamp
    if not multirun:
        _run_checked(session, checked[0], [o for o in jobs[0] if not _is_hydras(o)], run_dir)
        return _collect_results(run_dir, None, single=True), None, None
    # A multirun creates the store and its parent run once, before any job can touch them.
    experiment_id = tracker.open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    name = f"{command} sweep {sweep_label(jobs)}".rstrip()  # (what it swept: its jobs are named by their values)
    with tracker.open_run(experiment_id, name, {"command": command, "overrides": " ".join(overrides),
                                                "multirun": "true"}) as parent:
        # set in each job's process for that job only, wherever the executor runs it (this
        # process, a joblib worker, a SLURM node, a Ray worker): the jobs' runs become its children
        swept = " ".join(swept_keys(jobs))  # each job's run is named by its values of these
        env = {PARENT_ENV: parent.run_id, **({SWEPT_ENV: swept} if swept else {}),
               **_job_mlflow_env(cfg, remote=cfg.executor.name in REMOTE_EXECUTORS)}
        try:
            _run_checked_sweep(session, checked, jobs, sweep_dir, overrides, env, cfg.executor)
        finally:
            lifetime.used_workers |= _stop_parallel_workers()
            _end_abandoned_jobs(tracker, uri, parent.run_id)
        results = _collect_results(sweep_dir, jobs, _job_runs(tracker, uri, parent.run_id))
        summary = log_sweep_summary(parent, results, objective, training=COMMANDS[command].training,
                                    figures=cfg.figures if cfg.mlflow.log_figures else None)
    return results, parent.run_id, summary


# This process's MLflow settings (those execute() and Tracker.set_timeout set, and the store
# when the config leaves it to $MLFLOW_TRACKING_URI): a Ray worker is no child of this process
# and inherits none of its environment, so they travel with each job as its env_set.
# The store's URI only to a remote launcher's jobs: it may hold a password, and env_set is
# written into the sweep's Hydra files (a local job inherits it from this process anyway).
JOB_MLFLOW_ENV = ("MLFLOW_TRACKING_URI", "MLFLOW_LOGGING_LEVEL", "MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR",
                  "MLFLOW_HTTP_REQUEST_TIMEOUT", "MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT")


def _job_mlflow_env(cfg: Any, remote: bool) -> dict[str, str]:
    env = {key: os.environ[key] for key in JOB_MLFLOW_ENV if os.environ.get(key)}
    if cfg.mlflow.tracking_uri is not None or not remote:  # the config's store wins anyway; see above
        env.pop("MLFLOW_TRACKING_URI", None)
    return env


def job_mlflow_env() -> dict[str, str]:
    """This process's MLflow settings but the store (a caller that passes its URI itself): for a
    Ray task, which inherits none of them."""
    return {key: os.environ[key] for key in JOB_MLFLOW_ENV if os.environ.get(key) and key != "MLFLOW_TRACKING_URI"}


def _end_abandoned_jobs(tracker: Tracker, uri: str, parent_run_id: str) -> None:
    """End KILLED the job runs a dead job process (killed, its node lost), or an interrupt on a
    cluster, left RUNNING. Best effort: a store that fails here must not hide what failed the sweep
    (the next command ends what is left: auvctl.tracking.owner)."""
    try:
        ended = tracker.end_unfinished_children(uri, parent_run_id)
    except Exception as exc:  # noqa: BLE001 - see the docstring
        if not getattr(exc, "fault", False):  # (a dead tracking process: the command's own line says it)
            typer.echo(f"auvctl: could not end the sweep's unfinished job runs: {_first_line(exc)}", err=True)
        return
    if ended:
        typer.echo(f"auvctl: ended {len(ended)} job run(s) a dead or abandoned job process left RUNNING, "
                   f"as KILLED: {', '.join(ended)}", err=True)


def _job_runs(tracker: Tracker, uri: str, parent_run_id: str) -> list[tuple[str, str | None, str]]:
    """The multirun's job runs (id, job number, status), newest first: which run a job that wrote
    no result left, and a retried job's dead attempts. Best effort, as above (none: no run ids)."""
    try:
        return tracker.job_runs(uri, parent_run_id)
    except Exception as exc:  # noqa: BLE001 - see _end_abandoned_jobs
        if not getattr(exc, "fault", False):
            typer.echo(f"auvctl: could not read the sweep's job runs: {_first_line(exc)}", err=True)
        return []


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _stop_parallel_workers() -> bool:
    """End joblib's reusable worker processes (executor=local, jobs > 1) with the multirun.

    Left alone they idle for 300 s after auvctl has exited (its os._exit skips joblib's atexit
    shutdown), holding auvctl's stdout open: `auvctl ... -m --json | jq` would wait for them.
    True when there were some: their exit handlers then remove their shared-memory folders, so
    main() lets the interpreter end normally.
    """
    module = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(module, "_executor", None)  # the one joblib keeps; None when none runs
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)
        return True
    return False


def _batchable(command: str, configs: list[Any]) -> bool:
    from auvctl.app.jobs.evaluate import batchable  # (jobs pulls in the engine: not before the forks)

    return batchable(command, configs)



def _launch_batched(session: Session, overrides: list[str], jobs: list[list[str]], configs: list[Any],
                    objective: Objective) -> tuple[list[dict[str, Any]], str, dict[str, Any]]:
    """A multirun whose jobs differ only in controller gains, as one batched evaluation (see
    :func:`auvctl.app.jobs.evaluate.batchable`): the same parent, children and summary as Hydra's
    multirun, without a process or a composition per job."""
    from auvctl.app.jobs.evaluate import batched_jobs
    from auvctl.tracking import tracking_uri

    cfg, command, tracker = configs[0], session.command, session.tracker
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    experiment_id = tracker.open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    shown = [[o for o in job if not o.startswith("hydra.")] for job in jobs]  # as Hydra shows a job's overrides
    name = f"{command} sweep {sweep_label(jobs)}".rstrip()
    with tracker.open_run(experiment_id, name, {"command": command, "overrides": " ".join(overrides),
                                                "multirun": "true", "batched": "true"}) as parent:
        results = batched_jobs(session, configs, shown, parent)
        for result in results:
            _progress(result)
        summary = log_sweep_summary(parent, results, objective,
                                    figures=configs[0].figures if configs[0].mlflow.log_figures else None)
    return results, parent.run_id, summary


def redact_file(path: Path) -> None:
    """``path`` with every URI's password as *** (Hydra's files of a job hold the overrides as
    typed: ``mlflow.tracking_uri=postgresql://user:secret@...``), replaced whole; where the
    redacted copy cannot be written (a full disk), the file is removed rather than left holding it."""
    try:
        text = path.read_text()
    except OSError:  # (none: Hydra's output_subdir off, or not a multirun)
        return
    hidden = redact_text(text)
    if hidden == text:
        return
    tmp = path.with_name(f".{path.name}.redacted")
    try:
        tmp.write_text(hidden)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        path.unlink(missing_ok=True)


def _collect_results(folder: Path, jobs: list[list[str]] | None, job_runs: list[tuple[str, str | None, str]] = (),
                     single: bool = False) -> list[dict[str, Any]]:
    """Each job's result.json, by job number; a job that wrote none is reported as failed, with
    the run it left (``job_runs``: see :func:`_job_runs`). A job run again (a Ray retry) lists its
    dead attempts' runs as ``killed_attempts``."""
    redact_file(folder / "multirun.yaml")  # (a multirun's: Hydra wrote it as typed)
    paths = [folder / "result.json"] if single else [folder / str(i) / "result.json" for i in range(len(jobs))]
    results = []
    for job, path in enumerate(paths):
        runs = [(run_id, status) for run_id, number, status in job_runs if number == str(job)]
        try:
            result = json.loads(path.read_text())
        except (OSError, ValueError):  # none, or cut short (a full disk, a job killed mid-write)
            overrides = [] if single else [o for o in jobs[job] if not _is_hydras(o)]  # as Hydra shows them
            result = {"job": job, "overrides": overrides, "status": "failed", "controllers": {},
                      "run_id": runs[0][0] if runs else None, "reason": f"the job wrote no result ({path})"}
        attempts = [run_id for run_id, status in runs if status == "KILLED" and run_id != result.get("run_id")]
        if attempts:
            result["killed_attempts"] = attempts
        results.append(result)
    return results


def _is_hydras(override: str) -> bool:
    """An override of Hydra's own config (``hydra.run.dir=...``, ``hydra/job_logging=...``), which
    Hydra leaves out of a job's task overrides."""
    return override.lstrip("+~").startswith(("hydra.", "hydra/"))
