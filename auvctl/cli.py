"""The `auvctl` command line: Typer verbs over per-command Hydra apps, every run in MLflow.

A run verb (simulate, eval, compare) turns its options into overrides, checks every job of
the (multi)run before anything starts (bad input: exit 2, one message, no run created),
prepares the tracking store once, then hands the overrides to a per-command ``hydra.main``,
so multirun, sweeps, launchers and output folders (under ``runs/``) all work. Only typer is
imported up front: ``auvctl --help`` stays fast.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer

from auvctl.app.registry import COMMANDS, FIGURE_COMMANDS, SWEEP_COMMANDS
from auvctl.options import OBJECTIVES, redact_text
from auvctl.sweep import Objective

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
RUN_SETTINGS = {"allow_extra_args": True, "ignore_unknown_options": True}
RUNS_DIR = Path("runs")

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Experiment runner for AUV trajectory-tracking control (Zhang et al. 2026): "
    "SMC, IISMC and DIISMC on a 6-DOF vehicle, every run tracked in MLflow. "
    "Run commands take Hydra overrides (controller.lam=8 vehicle.mass=12), -m/--multirun "
    "with sweeps (controller.lam=1,5,10) and --json.",
)
config_app = typer.Typer(no_args_is_help=True, help="Inspect the composed configuration.")
app.add_typer(config_app, name="config")


class BadInput(Exception):
    """Invalid command-line input: reported in one line with exit status 2."""


# --- overrides -------------------------------------------------------------------------


# Hydra's own flags that auvctl passes through (inspection only: they start no run); with a value.
HYDRA_FLAGS = {"--cfg": True, "-c": True, "--package": True, "-p": True, "--resolve": False, "--info": True,
               "-i": True}
INSPECTION_FLAGS = ("--cfg", "-c", "--info", "-i")
# Set by auvctl, which reads the jobs' results from these folders.
RESERVED_KEYS = ("hydra.mode", "hydra.run.dir", "hydra.sweep.dir", "hydra.sweep.subdir", "hydra.job.chdir")
MAX_SWEEP_JOBS = 10_000  # checking costs ~0.1-0.2 s a job: past this, a search (tune, front) is the tool
SHOW_CHECKS_FROM = 20  # jobs: a sweep this large shows its checking as a bar


def _split(args: list[str]) -> tuple[list[str], list[str]]:
    """Hydra overrides and pass-through flags (e.g. --cfg job), flags last: Hydra refuses overrides after a flag."""
    overrides, flags = [], []
    expect_value = False
    for token in args:
        if expect_value:
            flags.append(token)
            expect_value = False
        elif token.startswith("-"):
            if token not in HYDRA_FLAGS:
                raise BadInput(f"{token}: no such option (see --help); overrides look like key=value")
            flags.append(token)
            expect_value = HYDRA_FLAGS[token]
        else:
            overrides.append(token)
    return overrides, flags


def merge_options(args: list[str], options: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Overrides from the extra arguments plus those the options stand for (``--controller smc`` is
    ``controller=smc``). The same key given both ways with different values is an error."""
    overrides, flags = _split(args)
    given = {}
    for token in overrides:
        key, _, value = token.partition("=")
        given[key.lstrip("+~")] = value
    for key, value in options.items():
        if value is None:
            continue
        value = str(value)
        if key in given and given[key] != value:
            raise BadInput(f"{key} is given twice with different values: as an option ({value!r}) and as an "
                           f"override ({given[key]!r})")
        if key not in given:
            overrides.append(f"{key}={value}")
    return overrides, flags


LOCAL_CONFIGS = RUNS_DIR / "conf"  # configs auvctl writes (auvctl tune's controller=tuned_<study>)


def with_local_configs(overrides: list[str]) -> list[str]:
    """Put runs/conf on Hydra's search path when it exists, so `controller=tuned_<study>` (the
    gains `auvctl tune` found) is an option like the package's own; unless the user sets
    hydra.searchpath themselves."""
    if not LOCAL_CONFIGS.is_dir() or any(o.lstrip("+~").startswith("hydra.searchpath") for o in overrides):
        return overrides
    path = str(LOCAL_CONFIGS.resolve()).replace("\\", "\\\\").replace("'", "\\'")  # quoted for Hydra's grammar
    return [*overrides, f"hydra.searchpath=['file://{path}']"]


def expand_sweeps(overrides: list[str], multirun: bool) -> list[list[str]]:
    """Every job's overrides: the cartesian product of the sweep values (Hydra's basic sweeper order)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise BadInput(f"invalid override syntax: {str(exc).splitlines()[0]}") from exc
    choices: list[list[str]] = []
    for override in parsed:
        key = override.get_key_element()
        if override.key_or_group in RESERVED_KEYS:
            raise BadInput(f"{override.input_line}: {override.key_or_group} is set by auvctl "
                           "(outputs go under runs/, results are read from there)")
        if override.is_add() and override.key_or_group.split("/")[0] not in _config_groups():
            raise BadInput(f"{override.input_line}: {override.key_or_group} is not a key of the config "
                           "('+' may only add a config group option, e.g. +vehicle@controller.model=paper)")
        if not override.is_sweep_override() and not override.is_delete() and override.value() == {}:
            raise BadInput(f"{override.input_line}: an empty dict changes nothing (Hydra merges a dict into "
                           f"{override.key_or_group}); remove entries with ~{override.key_or_group}.NAME")
        if override.key_or_group == "hydra.output_subdir" and not _inside(override.value()):
            raise BadInput(f"{override.input_line}: hydra.output_subdir must be a relative folder inside the job's "
                           "output folder (no '..', not absolute), or null")
        if override.is_sweep_override():
            if not multirun:
                raise BadInput(f"{override.input_line}: sweep syntax needs --multirun (-m)")
            try:
                values = list(override.sweep_string_iterator())
            except (HydraException, ValueError) as exc:
                raise BadInput(f"{override.input_line}: only choice (a,b,c) and range() sweeps can be listed "
                               f"({str(exc).splitlines()[0]})") from exc
            choices.append([f"{key}={value}" for value in values])
            if math.prod(len(c) for c in choices) > MAX_SWEEP_JOBS:
                count = math.prod(len(c) for c in choices[:-1]) * len(values)
                raise BadInput(f"{override.input_line}: the sweep would be {count:,} jobs, more than "
                               f"{MAX_SWEEP_JOBS:,}; sweep fewer values, or search the space with auvctl tune "
                               "or auvctl front")
        else:
            choices.append([override.input_line])
    return [list(combo) for combo in itertools.product(*choices)] if choices else [[]]


def _inside(value: Any) -> bool:
    """``value`` (hydra.output_subdir) names null or a folder inside the job's output folder."""
    if value is None:
        return True
    path = Path(str(value))
    return not path.is_absolute() and ".." not in path.parts


def _config_groups() -> set[str]:
    """The config groups of the package's tree (and Hydra's own) that '+group=option' may add."""
    from importlib import resources

    root = resources.files("auvctl.conf")
    return {p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("_")} | {"hydra"}


def config_error_message(exc: BaseException) -> str | None:
    """One line for a configuration error (key, value, rule); None if ``exc`` is not one."""
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf.errors import OmegaConfBaseException

    from auvctl.errors import ConfigError

    chain, cur = [], exc
    while cur is not None and cur not in chain:
        chain.append(cur)
        cur = cur.__cause__ or cur.__context__
    for err in chain:
        if isinstance(err, ConfigError):
            return str(err)
    for err in chain:
        if isinstance(err, MissingConfigException) and err.missing_cfg_file:
            group, _, option = err.missing_cfg_file.rpartition("/")
            options = ", ".join(sorted(err.options or [])) or "none"
            return f"{group}={option}: no such option in group '{group}' (available: {options})"
    for err in chain:
        if isinstance(err, OmegaConfBaseException):
            key = getattr(err, "full_key", None)
            text = str(getattr(err, "msg", err)).splitlines()[0]
            if "not in struct" in text:
                return f"{key}: unknown key (`auvctl config show` lists the keys)"
            return f"{key}: {text}" if key else text
    for err in chain:
        if isinstance(err, HydraException):
            return str(err).splitlines()[0]
    return None


def check_jobs(command: str, jobs: list[list[str]]) -> list[Any]:
    """Compose and validate every job before any runs; the first bad one raises BadInput."""
    configs = []
    with _checking_bar(len(jobs)) as advance:
        for job in jobs:
            configs.append(_check_job(command, job, jobs))
            advance()
    return configs


@contextmanager
def _checking_bar(total: int) -> Iterator[Callable[[], None]]:
    """A bar on stderr while a large sweep's jobs are checked (nothing for a few)."""
    if total < SHOW_CHECKS_FROM:
        yield lambda: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from auvctl.report import stderr_console

    with Progress(TextColumn("checking the sweep's jobs"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=stderr_console(), transient=True, auto_refresh=False) as bar:
        task = bar.add_task("check", total=total)
        yield lambda: bar.update(task, advance=1, refresh=True)


def _check_job(command: str, job: list[str], jobs: list[list[str]]) -> Any:
    """One job composed and validated; BadInput naming the job if it is bad."""
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.sim import Scenario
    from auvctl.tracking import artifact_fetcher

    try:
        cfg = compose_config(command, job)
        scenario = Scenario.from_config(cfg)  # cross-group rules (reference pitch vs limit)
        fetch = artifact_fetcher(cfg.mlflow.tracking_uri)  # where runs:/ policies and runs are
        for key, controller in COMMANDS[command].controllers(cfg).items():
            build_controller(controller, scenario, fetch, key)  # its own model; a policy that loads; a _target_
        COMMANDS[command].run_checks(cfg, scenario)
    except Exception as exc:  # noqa: BLE001 - every composition error becomes one message
        message = config_error_message(exc) or _null_parent_message(command, job, exc)
        if message is None:
            raise
        where = f" (job {' '.join(job)})" if len(jobs) > 1 else ""
        raise BadInput(message + where) from exc
    return cfg


def _null_parent_message(command: str, job: list[str], exc: BaseException) -> str | None:
    """OmegaConf asserts (rather than raises a ConfigKeyError) when an override sets a key
    inside a node that is null, e.g. controller.model.mass=11 while controller.model is null:
    name that override and its null parent."""
    if not (isinstance(exc, AssertionError) and "Unexpected type for root" in str(exc)):
        return None
    from omegaconf import OmegaConf

    from auvctl.compose import compose_raw

    for override in job:
        key, sep, _ = override.partition("=")
        if not sep or key.startswith(("+", "~", "hydra")) or "." not in key or "/" in key:
            continue
        parent = key.rpartition(".")[0]
        try:
            node = compose_raw(command, [o for o in job if o != override])
        except Exception:  # noqa: BLE001 - another override is at fault: keep looking
            continue
        if OmegaConf.select(node, parent, default="missing") is None:
            hint = " (e.g. +vehicle@controller.model=paper first)" if parent.endswith(".model") else ""
            return f"{override}: {parent} is null, so it has no key {key.rpartition('.')[2]}: set {parent} itself{hint}"
    return None


# --- running -------------------------------------------------------------------------------


def _hydra_run(command: str, argv: list[str], debug: bool) -> None:
    """Hand ``argv`` to a per-command ``hydra.main``; each job writes result.json in its output folder."""
    import hydra
    from hydra.core.hydra_config import HydraConfig

    from auvctl.schema import register_configs

    register_configs()

    @hydra.main(version_base=None, config_path="pkg://auvctl.conf", config_name=command)
    def task(cfg) -> None:
        hc = HydraConfig.get()
        overrides = list(hc.overrides.task)
        out = Path(hc.runtime.output_dir)
        _watch_parent()
        try:
            result = _job_result(command, cfg, overrides, debug)
        finally:
            _exit_if_orphaned()
        result["job"] = hc.job.num if hc.mode.name == "MULTIRUN" else 0
        result["overrides"] = overrides
        result["output_dir"] = str(out)
        try:
            (out / "result.json").write_text(json.dumps(result, indent=1))
        except OSError as exc:  # a full disk: the report says the job wrote no result, this line why
            (out / "result.json").unlink(missing_ok=True)
            result["reason"] = f"{result.get('reason') or ''}; its result.json: {exc}".lstrip("; ")
            result["status"] = "failed"
            result.pop("store_error", None)
        if not (result.get("store_error") and hc.mode.name != "MULTIRUN"):  # (else execute says it)
            _progress(result)

    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()  # a Compose-API session (the checks above) may have left it set
    saved = sys.argv
    sys.argv = [f"auvctl {command}", *argv]
    try:
        with _mode_from_flag():
            task()
    finally:
        sys.argv = saved
        GlobalHydra.instance().clear()


def _job_result(command: str, cfg: Any, overrides: list[str], debug: bool) -> dict[str, Any]:
    """The job's result; a failing job is reported, and the sweep goes on."""
    from auvctl.app.registry import run_job

    try:
        return run_job(command, cfg, overrides)
    except Exception as exc:  # noqa: BLE001
        from auvctl import tracking

        if tracking.INTERRUPT.requested:  # an interrupt that surfaced as another exception: stop
            raise KeyboardInterrupt from exc
        if isinstance(exc, tracking.TrackingError):  # the store, not the job: a one-line error, exit 2
            return {"status": "failed", "reason": f"TrackingError: {exc}", "controllers": {}, "store_error": str(exc),
                    "run_id": getattr(exc, "run_id", None)}
        if debug:
            traceback.print_exc()
        lines = [line for line in str(exc).splitlines() if line.strip()] or [""]
        return {"status": "failed", "reason": f"{type(exc).__name__}: {lines[0]}", "controllers": {},
                "run_id": getattr(exc, "run_id", None)}


MAIN_PID_ENV = "AUVCTL_MAIN_PID"  # the auvctl process a multirun's local worker processes belong to
# per worker process: its watch on the auvctl process started, and that process found gone
_watching, _parent_gone = threading.Event(), threading.Event()


def _watch_parent() -> None:
    """In a job's worker process whose parent is the auvctl process (hydra/launcher=joblib,
    submitit_local): signals end the job's run as KILLED, as they do in the auvctl process, and
    when that parent dies (kill -9) the worker interrupts its job and exits (``_parent_gone``)
    instead of running the rest of the sweep for nobody."""
    main = os.environ.get(MAIN_PID_ENV, "")
    if _watching.is_set() or not main.isdigit() or int(main) == os.getpid() or os.getppid() != int(main):
        return  # watching already, the auvctl process itself, or a worker elsewhere (Ray, SLURM)
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _interrupt)
    from auvctl import tracking

    tracking.keep_tracking_process()

    def watch() -> None:
        while os.getppid() == int(main):
            time.sleep(0.5)
        _parent_gone.set()
        os.kill(os.getpid(), signal.SIGTERM)  # the job's run ends KILLED, then task() exits
        time.sleep(30)
        os._exit(EXIT_INTERRUPTED)  # a job deaf to the interrupt: leave anyway

    _watching.set()
    threading.Thread(target=watch, name="auvctl-parent-watch", daemon=True).start()


def _exit_if_orphaned() -> None:
    """(A module function: Hydra's task is pickled to joblib's workers, a lock it named would not be.)"""
    if _parent_gone.is_set():  # the job's run has ended (KILLED); nobody is left to hand a job
        os._exit(EXIT_INTERRUPTED)


@contextmanager
def _figure_server(command: str) -> Iterator[None]:
    """A figure server for the commands that draw (imported after the tracking process forked:
    auvctl.figures pulls in numpy)."""
    if command not in FIGURE_COMMANDS:
        yield
        return
    from auvctl.figures import figure_server

    with figure_server():
        yield


@contextmanager
def _mode_from_flag() -> Iterator[None]:
    """Let the -m flag alone decide run or multirun, as it does here (hydra.mode is a reserved key).

    hydra.main composes the whole config once only to read hydra.mode (Hydra.get_mode), then
    again to run: ~0.35 s of the ~1 s a command spends composing. Its answer None means "take
    the flag", which is what auvctl's configs, never setting hydra.mode, would give anyway.
    """
    from hydra._internal.hydra import Hydra

    original = Hydra.get_mode
    Hydra.get_mode = lambda self, config_name, overrides: None
    try:
        yield
    finally:
        Hydra.get_mode = original


def _progress(result: dict[str, Any]) -> None:
    line = f"[job {result['job']}] {' '.join(result['overrides']) or '(defaults)'}: {result['status']}"
    if result.get("reason"):
        line += f" ({result['reason']})"
    if result.get("run_id"):
        line += f" run {result['run_id']}"
    typer.echo(redact_text(line), err=True)


def execute(command: str, args: list[str], options: dict[str, Any], multirun: bool, as_json: bool,
            debug: bool, objective: Objective | None = None, batch: bool = True) -> None:
    """The whole life of a run command; exits with 0, 1 (a job failed), 2 (bad input) or 130."""
    from auvctl import tracking
    from auvctl.tracking import tracking_process

    tracking.INTERRUPT.requested = False
    # Ctrl-C and kill both end the runs as KILLED, even when the KeyboardInterrupt surfaces as
    # another exception (OmegaConf, interrupted mid-composition, raises AttributeError).
    previous_int = signal.signal(signal.SIGINT, _interrupt) if _default_sigint() else None
    previous_term = signal.signal(signal.SIGTERM, _interrupt)
    previous_hup = signal.signal(signal.SIGHUP, _interrupt)  # the terminal closed
    os.environ[MAIN_PID_ENV] = str(os.getpid())  # a job whose parent this is watches it (_watch_parent)
    # MLflow's own log lines ("Creating initial MLflow database tables...", an SQL error's
    # traceback) are not for a user: auvctl reports what fails in one line of its own
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "CRITICAL")
    try:
        overrides, flags = merge_options(args, options)
        overrides = with_local_configs(overrides)
        jobs = expand_sweeps(overrides, multirun)
        if any(f in INSPECTION_FLAGS for f in flags):
            check_jobs(command, jobs)
            _hydra_run(command, [*overrides, *flags], debug)  # Hydra's own inspection: no run
            return
        # MLflow and matplotlib load in forked processes while this one composes and simulates.
        # pandas (and numpy) first: the three processes all need it; imported once, shared.
        import pandas  # noqa: F401
        with tracking_process(), _figure_server(command):
            configs = check_jobs(command, jobs)
            uri = tracking.tracking_uri(configs[0].mlflow.tracking_uri)
            _check_workspace()
            tracking.check_store(uri)  # before any simulation; mlflow itself loads later, in the job
            tracking.set_timeout(configs[0].mlflow.timeout_s)
            tracking.expect_orphans(uri)  # runs that killed processes left RUNNING, found meanwhile
            objective = objective or Objective()
            _check_objective(command, objective, configs)
            launcher = _launcher(command, jobs[0]) if multirun else "basic"
            _check_launcher(launcher, configs[0])
            if multirun and batch and not flags and launcher == "basic" and _batchable(command, configs):
                results, parent_id, summary = _launch_batched(command, overrides, jobs, configs, objective)
            else:
                results, parent_id, summary = _launch(command, overrides, flags, multirun, configs[0], debug, jobs,
                                                      objective)
            _say_orphans_ended(uri)
        if not multirun and results[0].get("store_error"):  # the store failed the command, not the job
            raise BadInput(results[0]["store_error"])
        global _ran
        _ran = True
    except BadInput as exc:
        _fail(str(exc), debug, exc)
    except KeyboardInterrupt:
        typer.echo("interrupted: runs ended as KILLED", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except Exception as exc:  # noqa: BLE001 - reported in one line unless --debug
        from auvctl.tracking import TrackingError

        if tracking.INTERRUPT.requested:  # what an interrupt turned into
            typer.echo("interrupted: runs ended as KILLED", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        if isinstance(exc, TrackingError):
            _fail(str(exc), debug, exc)
        if debug:
            raise
        typer.echo(f"error: {type(exc).__name__}: {redact_text(str(exc))} (--debug shows the traceback)", err=True)
        raise typer.Exit(1) from None
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        signal.signal(signal.SIGHUP, previous_hup)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
        tracking.INTERRUPT.requested = False  # every run of this command has ended by now
    report = {
        "command": command,
        "status": _overall(results),
        "reason": "; ".join(f"job {r['job']}: {r['reason']}" for r in results if r.get("reason")),
        "parent_run_id": parent_id,
        "run_ids": [r.get("run_id") for r in results],
        "runs": results,
    }
    if summary is not None:
        report["sweep"] = summary
    report = json.loads(redact_text(json.dumps(report)))  # a password typed in a URI stays off the screen
    if as_json:
        typer.echo(json.dumps(report, indent=1, allow_nan=False))
    else:
        from auvctl.report import print_report

        print_report(report)
    if any(r["status"] == "failed" for r in results):
        raise typer.Exit(1)


def _check_workspace() -> None:
    """runs/ takes the outputs, checkpoints and the default store: refuse one that cannot be written."""
    import tempfile

    folder = RUNS_DIR if RUNS_DIR.is_dir() else Path(".")  # (not created here: bad input creates nothing)
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise BadInput(f"{RUNS_DIR}/ cannot be written ({exc.strerror}): auvctl keeps its outputs, checkpoints "
                       "and local store there; run it in a folder you can write") from None


def _say_orphans_ended(uri: str) -> None:
    """One line for the runs that processes killed before they could end them left RUNNING
    (see auvctl.tracking.owner), now ended as KILLED; best effort, never the command's failure."""
    from auvctl import tracking

    try:
        ended = tracking.end_orphaned_runs(uri)
    except Exception:  # noqa: BLE001 - a store that fails here failed the command already
        return
    if ended:
        typer.echo(f"auvctl: ended {len(ended)} run(s) left RUNNING by auvctl processes that are gone (killed, or "
                   f"the store was full), as KILLED: {', '.join(ended)}", err=True)


def _interrupt(signum: int, frame: Any) -> None:
    from auvctl import tracking

    tracking.INTERRUPT.requested = True
    raise KeyboardInterrupt(f"signal {signum}")


def _default_sigint() -> bool:
    """Python's own Ctrl-C handler is in place (not SIG_IGN: a background job keeps ignoring it)."""
    return signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _overall(results: list[dict[str, Any]]) -> str:
    statuses = {r["status"] for r in results}
    for status in ("failed", "diverged"):
        if status in statuses:
            return status
    return "completed"


def _fail(message: str, debug: bool, exc: BaseException) -> None:
    if debug:
        traceback.print_exception(exc)
    typer.echo(f"error: {redact_text(message)}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _launch(command: str, overrides: list[str], flags: list[str], multirun: bool, cfg: Any, debug: bool,
            jobs: list[list[str]], objective: Objective
            ) -> tuple[list[dict[str, Any]], str | None, dict[str, Any] | None]:
    """Prepare the store, open the multirun's parent run, run Hydra, gather the jobs' results
    (and for a multirun its summary, the jobs ranked by ``objective``)."""
    from auvctl.tracking import PARENT_ENV, expect_experiment, open_experiment, open_run, tracking_uri

    uri = tracking_uri(cfg.mlflow.tracking_uri)
    expect_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)  # opened while Hydra composes
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S") + f"_{uuid.uuid4().hex[:8]}"
    run_dir = RUNS_DIR / "outputs" / command / stamp
    sweep_dir = RUNS_DIR / "multirun" / command / stamp
    argv = [*overrides, f"hydra.run.dir={run_dir}", f"hydra.sweep.dir={sweep_dir}", "hydra.job.chdir=False",
            "hydra/job_logging=disabled", "hydra/hydra_logging=disabled", *flags]
    if not multirun:
        _hydra_run(command, argv, debug)
        return _collect_results(run_dir, None, single=True), None, None
    # A multirun creates the store and its parent run once, before any job can touch them.
    experiment_id = open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    with open_run(experiment_id, f"{command}-multirun", {"command": command, "overrides": " ".join(overrides),
                                                     "multirun": "true"}) as parent:
        # Hydra sets it in each job's process, wherever the launcher runs it (a joblib worker,
        # a SLURM node, a Ray worker), for that job only: the jobs' runs become its children.
        # (quoted: an id of digits only would otherwise become a number)
        parent_env = f"+hydra.job.env_set.{PARENT_ENV}='{parent.run_id}'"
        try:
            _hydra_run(command, [*argv, parent_env, "--multirun"], debug)
        finally:
            _stop_parallel_workers()
        results = _collect_results(sweep_dir, jobs)
        summary = _log_sweep_summary(parent, results, objective, training=COMMANDS[command].training)
    return results, parent.run_id, summary


def _stop_parallel_workers() -> None:
    """End joblib's reusable worker processes (hydra/launcher=joblib) with the multirun.

    Left alone they idle for 300 s after auvctl has exited (its os._exit skips joblib's atexit
    shutdown), holding auvctl's stdout open: `auvctl ... -m --json | jq` would wait for them.
    """
    global _used_workers
    module = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(module, "_executor", None)  # the one joblib keeps; None when none runs
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)
        _used_workers = True


def _batchable(command: str, configs: list[Any]) -> bool:
    from auvctl.jobs import batchable  # (jobs pulls in the engine: not before the forks)

    return batchable(command, configs)


def _launcher(command: str, job: list[str]) -> str:
    """The launcher a multirun's jobs get (an override or an experiment preset may pick it)."""
    from auvctl.compose import launcher_choice

    try:
        return launcher_choice(command, job)
    except Exception as exc:  # noqa: BLE001 - composed cleanly just before: only the hydra part can fail
        message = config_error_message(exc)
        if message is None:
            raise
        raise BadInput(message) from exc


def _launch_batched(command: str, overrides: list[str], jobs: list[list[str]], configs: list[Any],
                    objective: Objective) -> tuple[list[dict[str, Any]], str, dict[str, Any]]:
    """A multirun whose jobs differ only in controller gains, as one batched evaluation (see
    :func:`auvctl.jobs.batchable`): the same parent, children and summary as Hydra's multirun,
    without a process or a composition per job."""
    from auvctl.jobs import batched_jobs
    from auvctl.tracking import open_experiment, open_run, tracking_uri

    cfg = configs[0]
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    experiment_id = open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    shown = [[o for o in job if not o.startswith("hydra.")] for job in jobs]  # as Hydra shows a job's overrides
    with open_run(experiment_id, f"{command}-multirun", {"command": command, "overrides": " ".join(overrides),
                                                     "multirun": "true", "batched": "true"}) as parent:
        results = batched_jobs(command, configs, shown, parent)
        for result in results:
            _progress(result)
        summary = _log_sweep_summary(parent, results, objective)
    return results, parent.run_id, summary


def _collect_results(folder: Path, jobs: list[list[str]] | None, single: bool = False) -> list[dict[str, Any]]:
    """Each job's result.json, by job number; a job that wrote none is reported as failed."""
    paths = [folder / "result.json"] if single else [folder / str(i) / "result.json" for i in range(len(jobs))]
    results = []
    for job, path in enumerate(paths):
        try:
            results.append(json.loads(path.read_text()))
        except (OSError, ValueError):  # none, or cut short (a full disk, a job killed mid-write)
            overrides = [] if single else [o for o in jobs[job] if not o.startswith("hydra.")]  # as Hydra shows them
            results.append({"job": job, "overrides": overrides, "status": "failed", "controllers": {},
                            "reason": f"the job wrote no result ({path})"})
    return results


def _log_sweep_summary(parent: Any, results: list[dict[str, Any]], objective: Objective,
                       training: bool = False) -> dict[str, Any]:
    """The jobs table and the best job on the multirun's parent; returns the summary."""
    import pandas as pd

    from auvctl.sweep import summarise, training_seeds

    summary = summarise(results, objective)
    if training:  # a training run per seed: every seed and their mean and spread
        training = summary["training"] = training_seeds(results)
        parent.log_table(pd.DataFrame(training["seeds"]).set_index("job"), "tables/seeds")
        parent.log_metrics({f"seeds.{key}.{part}": value[part] for key, value in training["statistics"].items()
                            for part in ("mean", "spread")})
    rows = []
    for r, job in zip(results, summary["jobs"], strict=True):
        row = {"job": r["job"], "overrides": " ".join(r["overrides"]), "status": r["status"],
               "run_id": r.get("run_id"), f"objective.{objective.statistic}": job["objective"]}
        for name, c in r.get("controllers", {}).items():
            for key, value in c.get("summary", {}).items():
                row[f"{name}.{key}"] = value
        rows.append(row)
    if rows:
        parent.log_table(pd.DataFrame(rows).set_index("job"), "tables/jobs")
    failed = [r for r in results if r["status"] == "failed"]
    tags = {"status": _overall(results), "jobs": str(len(results)),
            "objective": f"{objective.direction} {objective.statistic}"}
    if summary["best_job"] is not None:
        tags.update({"best_job": str(summary["best_job"]), "best_run_id": str(summary["best_run_id"]),
                     "best_overrides": " ".join(summary["best_overrides"]) or "(defaults)"})
        parent.log_metrics({f"best.{objective.statistic}": summary["best_value"]})
    parent.set_tags(tags)
    if failed:
        parent.fail("; ".join(f"job {r['job']}: {r['reason']}" for r in failed))
    return summary


# Launcher presets in conf/hydra/launcher that run jobs on other machines: (plugin, extra).
REMOTE_LAUNCHERS = {"slurm": ("hydra_plugins.hydra_submitit_launcher", "slurm"),
                    "ray_cluster": ("hydra_plugins.hydra_ray_launcher", "ray")}


def _check_launcher(name: str, cfg: Any) -> None:
    """A cluster launcher needs its plugin, and a tracking server every node reaches."""
    import importlib.util

    from auvctl.tracking import tracking_uri

    if name not in REMOTE_LAUNCHERS:
        return
    module, extra = REMOTE_LAUNCHERS[name]
    if importlib.util.find_spec(module) is None:
        raise BadInput(f"hydra/launcher={name}: its Hydra plugin is not installed: pip install \"auvctl[{extra}]\"")
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    if not uri.startswith(("http://", "https://")):
        raise BadInput(f"hydra/launcher={name}: jobs on other machines need a tracking server they all reach, "
                       f"not {uri}: start `mlflow server` and set mlflow.tracking_uri=http://HOST:5000 "
                       "(sqlite on a shared file system is unsafe)")


def _check_objective(command: str, objective: Objective, configs: list[Any]) -> None:
    """A compare sweep's --of names a controller every job compares."""
    if objective.controller is None:
        return
    if command != "compare":
        raise BadInput(f"--of={objective.controller}: names a controller of a compare (--command compare)")
    for cfg in configs:
        if objective.controller not in cfg.controllers:
            raise BadInput(f"--of={objective.controller}: not among the compared controllers "
                           f"({', '.join(cfg.controllers)})")


# --- verbs -------------------------------------------------------------------------------

MULTIRUN = typer.Option(False, "--multirun", "-m", help="Run every combination of the sweep overrides.")
JSON = typer.Option(False, "--json", help="Print one JSON object (status, reason, run ids, statistics).")
DEBUG = typer.Option(False, "--debug", help="Show full tracebacks.")
CONTROLLER = typer.Option(None, "--controller", help="controller=<name>: smc | iismc | diismc")


@app.command(context_settings=RUN_SETTINGS)
def simulate(
    ctx: typer.Context,
    controller: str = CONTROLLER,
    seed: int = typer.Option(None, "--seed", help="seed=<n>: the noise seed"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """One closed-loop episode of the composed config (conf/simulate.yaml) [OVERRIDES]."""
    execute("simulate", ctx.args, {"controller": controller, "seed": seed}, multirun, as_json, debug)


@app.command("eval", context_settings=RUN_SETTINGS)
def evaluate(
    ctx: typer.Context,
    controller: str = CONTROLLER,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>: evaluate over seeds 0 ... n-1"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """The evaluation scenario over eval.seeds noise seeds: Eq. 28 disturbance, noise, 20 s [OVERRIDES]."""
    execute("eval", ctx.args, {"controller": controller, "eval.seeds": seeds}, multirun, as_json, debug)


@app.command(context_settings=RUN_SETTINGS)
def compare(
    ctx: typer.Context,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """SMC, IISMC and DIISMC under identical conditions, in Table 4's layout beside the paper's [OVERRIDES]."""
    execute("compare", ctx.args, {"eval.seeds": seeds}, multirun, as_json, debug)


@app.command(context_settings=RUN_SETTINGS)
def sweep(
    ctx: typer.Context,
    command: str = typer.Option("eval", "--command", help="what each job runs: simulate | eval | compare"),
    objective: str = typer.Option("mean_std_12", "--objective",
                                  help="the statistic that ranks the jobs: " + " | ".join(OBJECTIVES)),
    maximize: bool = typer.Option(False, "--maximize", help="the best job has the largest objective"),
    of: str = typer.Option(None, "--of", help="compare: whose statistic ranks the jobs (default: the last listed)"),
    jobs: int = typer.Option(None, "--jobs", min=1,
                             help="N jobs at once in worker processes: hydra/launcher=joblib hydra.launcher.n_jobs=N"),
    batch: bool = typer.Option(True, "--batch/--no-batch",
                               help="eval jobs differing only in gains: one batched evaluation (default) "
                                    "or a Hydra job each"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """A multirun of simulate, eval or compare over the sweep overrides (controller.lam=1,5,10): an
    MLflow parent with a child per job, the jobs ranked by the objective, the best one named [OVERRIDES]."""
    if command not in SWEEP_COMMANDS:
        _fail(f"--command={command!r}: must be one of {', '.join(SWEEP_COMMANDS)}", debug, BadInput(command))
    try:
        ranking = Objective(objective, maximize, of)
    except ValueError as exc:
        _fail(str(exc), debug, exc)
    options = {"hydra/launcher": "joblib", "hydra.launcher.n_jobs": jobs} if jobs else {}
    execute(command, ctx.args, options, True, as_json, debug, ranking, batch)


@app.command(context_settings=RUN_SETTINGS)
def tune(
    ctx: typer.Context,
    controller: str = typer.Option(None, "--controller", help="controller=<name>: smc | iismc"),
    trials: int = typer.Option(None, "--trials", help="n_trials=<n>: trials this command adds to the study"),
    study: str = typer.Option(None, "--study", help="tune.study=<name>: the study to create or resume"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """Optuna searches the controller's gains (Table 3's ranges) on the evaluation scenario; each
    trial a child run, the best gains written as controller=tuned_<study> (conf/tune.yaml) [OVERRIDES]."""
    execute("tune", ctx.args, {"controller": controller, "n_trials": trials, "tune.study": study}, False, as_json,
            debug)


SAVE = typer.Option(None, "--save", metavar="TRIAL", help="front.save=[N,...]: write completed trial N as "
                    "controller=front_<study>_<N> (repeatable; adds no trials unless --trials is given)")


@app.command(context_settings=RUN_SETTINGS)
def front(
    ctx: typer.Context,
    controller: str = typer.Option(None, "--controller", help="controller=<name>: the law searched, iismc | smc"),
    trials: int = typer.Option(None, "--trials", help="n_trials=<n>: trials this command adds (default 200; "
                                                       "0 with --save)"),
    study: str = typer.Option(None, "--study", help="front.study=<name>: the study to create or resume"),
    objectives: str = typer.Option(None, "--objectives", help="front.objectives=[A,B]: two of pose_rms, "
                                                               "mean_std_12, chattering, effort_net (A,B)"),
    save: list[int] = SAVE,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """The constant-gain front: Optuna's NSGA-II searches the law's constant gains (a box wider than
    Table 3) for two objectives at once (default pose_rms vs chattering), a generation of trials x
    eval.seeds in one batched engine call; SMC and IISMC at Table 3's gains and DIISMC (shipped
    policy, and policy=<another>) are placed on it. One MLflow run: tables/front, tables/references,
    figures/pareto_front.png. The same --study resumes. Save a front point with `auvctl front --study
    NAME --save N` plus the search's overrides (the report prints the command), then use it anywhere
    as controller=front_<study>_<N> (conf/front.yaml) [OVERRIDES]."""
    options = {"controller": controller, "n_trials": trials, "front.study": study,
               "front.objectives": f"[{objectives}]" if objectives else None,
               "front.save": f"[{','.join(str(n) for n in save)}]" if save else None}
    execute("front", ctx.args, options, False, as_json, debug)


@app.command(context_settings=RUN_SETTINGS)
def robustness(
    ctx: typer.Context,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>: seeds per cell"),
    metric: str = typer.Option(None, "--metric", help="robustness.metric=<name>: " + " | ".join(OBJECTIVES)),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """SMC, IISMC and DIISMC x compensation (feedforward, none, observer) x sensor noise x model
    mismatch x thruster saturation over N seeds: a report table and figures (conf/robustness.yaml) [OVERRIDES]."""
    execute("robustness", ctx.args, {"eval.seeds": seeds, "robustness.metric": metric}, multirun, as_json, debug)


@app.command(context_settings=RUN_SETTINGS)
def train(
    ctx: typer.Context,
    resume: str = typer.Option(None, "--resume", help="Continue training run RUN_ID from its last checkpoint."),
    episodes: int = typer.Option(None, "--episodes", help="trainer.episodes=<n>"),
    seed: int = typer.Option(None, "--seed", help="seed=<n>: the run's seed (networks, noise, episodes)"),
    trainer: str = typer.Option(None, "--trainer", help="trainer=<name>: ddpg | td3"),
    seeds: int = typer.Option(None, "--seeds", min=1,
                              help="N training seeds 0..N-1 as a multirun, in parallel on all cores: one parent "
                                   "run with every seed's evaluation and their mean and spread"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """Train the DDPG gain tuner of DIISMC (conf/train.yaml); the policy is an artifact of the run [OVERRIDES]."""
    resume = resume or next((a.partition("=")[2] for a in ctx.args if a.startswith("resume=")), None)
    if resume:
        from auvctl.training import RESUME_OVERRIDES

        extra = [a for a in ctx.args if not a.startswith("-") and not a.startswith(RESUME_OVERRIDES)]
        if extra or seed is not None or trainer is not None:
            shown = " ".join(extra) or ("--seed" if seed is not None else "--trainer")
            _fail(f"{shown}: --resume continues the run with its own config; only --episodes "
                  "(trainer.episodes) and mlflow.* may change", debug, BadInput(shown))
    options = {"resume": resume if "resume=" not in " ".join(ctx.args) else None, "trainer.episodes": episodes,
               "seed": seed, "trainer": trainer}
    multirun = False
    if seeds is not None:
        if resume or seed is not None or any(a.startswith("seed=") for a in ctx.args):
            _fail(f"--seeds={seeds}: trains seeds 0..{seeds - 1}; it does not go with --resume, --seed or seed=",
                  debug, BadInput("--seeds"))
        options["seed"] = ",".join(str(s) for s in range(seeds))
        if seeds > 1 and not any(a.startswith("hydra/launcher=") for a in ctx.args):
            # one process per seed, torch on one thread each: the cores are the parallelism
            options.update({"hydra/launcher": "joblib", "hydra.launcher.n_jobs": min(seeds, os.cpu_count() or 1)})
        multirun = True
    execute("train", ctx.args, options, multirun, as_json, debug)


@config_app.command("show", context_settings=RUN_SETTINGS)
def config_show(
    ctx: typer.Context,
    command: str = typer.Option("simulate", "--command",
                                help="whose primary config: simulate | eval | compare | train | tune | front | "
                                     "robustness"),
    debug: bool = DEBUG,
) -> None:
    """Print the composed, resolved config [OVERRIDES]."""
    try:
        overrides, _ = merge_options(ctx.args, {})
        overrides = with_local_configs(overrides)
        if command not in COMMANDS:
            raise BadInput(f"--command={command!r}: must be one of {', '.join(COMMANDS)}")
        from omegaconf import OmegaConf

        check_jobs(command, [overrides])
        from auvctl.compose import compose_raw

        typer.echo(OmegaConf.to_yaml(compose_raw(command, overrides), resolve=True), nl=False)
    except BadInput as exc:
        _fail(str(exc), debug, exc)


@app.command()
def ui(
    port: int = typer.Option(5000, "--port", help="Port of the MLflow UI."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on (local only by default)."),
    tracking_uri: str = typer.Option(None, "--tracking-uri", help="Store to show (default: the local store)."),
) -> None:
    """The MLflow UI on the local store (runs/mlflow.db) at http://HOST:PORT."""
    from auvctl.tracking import tracking_uri as resolve

    if not 1 <= port <= 65535:
        _fail(f"--port={port}: must be a TCP port in 1-65535", False, BadInput(str(port)))
    uri = resolve(tracking_uri)
    from auvctl.tracking import TrackingError, check_store, redact

    try:
        if uri.startswith(("http://", "https://")):
            raise TrackingError(f"{redact(uri)} is a tracking server: it serves its own UI (open it in a browser); "
                                "auvctl ui shows a local or database store")
        check_store(uri)
        if uri.startswith("sqlite:///"):
            from auvctl.tracking import create_store

            create_store(uri)  # under the lock other commands create the store with, not in the server
    except TrackingError as exc:
        _fail(f"--tracking-uri: {exc}", False, exc)
    typer.echo(f"MLflow UI for {redact(uri)} at http://{host}:{port} (Ctrl-C stops it)", err=True)
    cmd = [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--host", host, "--port", str(port)]
    os.execv(sys.executable, cmd)


_ran = False  # a run command ran to its report in this process
_used_workers = False  # joblib's workers ran its jobs: its exit handlers remove their shared-memory folders


def main() -> None:
    try:
        app(prog_name="auvctl")
    except SystemExit as exc:
        if not _ran or _used_workers:
            raise
        # After a run command everything is written, closed and terminated; skip the
        # interpreter's teardown of mlflow, pandas, numba and friends (~1 s).
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (BrokenPipeError, ValueError):  # `auvctl ... | head`: the reader left
                pass
        os._exit(code)


if __name__ == "__main__":
    main()
