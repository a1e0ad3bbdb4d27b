"""`auvctl tune`: Optuna searches a controller's gains, every trial an MLflow child run.

One trial sets the searched gains (``tune.search``, Table 3's DIISMC ranges by default; each
gain shared by the six DOFs, as the DIISMC policy sets them) on the composed controller and
evaluates it on the evaluation scenario over ``eval.seeds`` seeds, all seeds in one batched
call of the engine. The trial's value is ``tune.objective`` of that evaluation. A trial whose
evaluation diverges on any seed is pruned (Optuna's PRUNED; its run FAILED with the reason),
so the sampler learns to avoid the region without a made-up value.

The study lives in ``tune.storage`` (``sqlite:///runs/optuna.db``) under ``tune.study``: the
same command again adds ``n_trials`` more to it. At the end the best trial's gains are written
as a controller config, ``<tune.output_dir>/tuned_<study>.yaml``, which any command takes as
``controller=tuned_<study>`` (the CLI puts ``runs/conf`` on Hydra's search path).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from auvctl.app.jobs.evaluate import config_objects, config_record, evaluation_record, open_job_run, what_computes
from auvctl.app.jobs.studies import load_stored_study, local_file, open_storage
from auvctl.config.rules import validate
from auvctl.control import build_controller
from auvctl.evaluation import evaluate, json_number
from auvctl.sim import Scenario
from auvctl.tracking import tracking_uri
from auvctl.tracking.owner import OWNER_TAG, is_gone, owner

if TYPE_CHECKING:
    from auvctl.app.session import Session

TUNED_PREFIX = "tuned_"


def study_name(cfg: Any) -> str:
    return cfg.tune.study or f"tune_{cfg.controller.name}_{cfg.tune.objective}"


def study_identity(cfg: Any) -> dict[str, Any]:
    """What makes a study's trials comparable: the controller, objective, search space, seeds
    and every other value of the config (the searched gains and the tuning keys aside)."""
    import hashlib
    import json

    space = search_space(cfg)
    rest = what_computes(cfg, ("tune", "n_trials", "mlflow"))
    rest["controller"] = {k: v for k, v in rest["controller"].items() if k not in space}
    digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return {"controller": cfg.controller.name, "objective": cfg.tune.objective,
            "search": {k: list(v) for k, v in space.items()}, "seeds": cfg.eval.seed_list(), "config": digest}


def search_space(cfg: Any) -> dict[str, tuple[float, float]]:
    """The searched gains the controller has (SMC has no mu, beta, a), with their bounds."""
    return {name: (float(lo), float(hi)) for name, (lo, hi) in cfg.tune.search.items()
            if hasattr(cfg.controller, name)}


def check_tuning(cfg: Any, scenario: Any = None, fetch: Any = None) -> None:
    """Before any run: a stored study of this name was made with this config's settings and
    direction (ConfigError naming tune.study otherwise). Creates nothing."""

    from auvctl.errors import ConfigError

    url, name = cfg.tune.storage, study_name(cfg)
    if cfg.tune.workers > 1 and cfg.executor.name != "local":
        from auvctl.app.checks import executor_refusal
        from auvctl.app.session import RUNS_DIR

        refused = executor_refusal(cfg, RUNS_DIR, "tune's workers on other machines log their trials to a tracking "
                                                  "server every node reaches")
        if refused is not None:
            raise ConfigError(*refused)
    study = load_stored_study("tune.storage", url, name)
    if study is None:
        return  # no store yet, or no such study: it is new
    direction = cfg.tune.direction.value
    if study.direction.name.lower() != direction:
        raise ConfigError("tune.direction", direction, f"must match the stored study {name!r} "
                          f"({study.direction.name.lower()}); choose another tune.study")
    stored, identity = study.user_attrs.get("auvctl"), study_identity(cfg)
    if stored is not None and stored != identity:
        changed = ", ".join(k for k in identity if stored.get(k) != identity[k])
        raise ConfigError("tune.study", name, f"was made with another {changed}: its trials would not compare; "
                          "choose another tune.study (or the settings it was made with)")


def fail_stale_trials(study: Any, storage: Any) -> list[int]:
    """Mark FAIL the study's RUNNING trials whose process is gone (kill -9 mid-trial leaves them
    RUNNING for good: Optuna's own heartbeat is off); their numbers."""
    import optuna

    stale = []
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        tag = trial.user_attrs.get(OWNER_TAG)
        if tag is not None and is_gone(tag):
            try:  # Optuna's storage refuses to change a finished trial: one its owner ended meanwhile stays
                storage.set_trial_state_values(trial._trial_id, optuna.trial.TrialState.FAIL)
            except optuna.exceptions.UpdateFinishedTrialError:
                continue
            stale.append(trial.number)
    return stale


def _progress_line(trial: Any, n: int, total: int, study: Any, objective: str) -> str:
    value = "pruned" if trial.value is None else f"{objective} {trial.value:.5g}"
    try:
        best = f"best {study.best_value:.5g} (trial {study.best_trial.number})"
    except ValueError:  # no completed trial yet
        best = "no completed trial yet"
    return f"trial {n}/{total} (#{trial.number}): {value}; {best}"


def write_controller_yaml(container: dict[str, Any], params: dict[str, float], folder: Path, name: str,
                          note: str, scenario: list[str] | None = None) -> Path:
    """The controller the trials ran (``container``: the composed config, resolved) with the
    tuned gains, as the option ``controller=<name>``: every other setting (switching, width, a
    model of its own, per-DOF gains not searched) as composed. Its compensation follows the
    root key again when it was the root's, as in the package's own controller configs. The
    overrides the trials ran with (``scenario``: sim.duration=5, eval.seeds=4, ...) are written
    in its head, since the gains are tuned to that scenario and not to the defaults."""
    from omegaconf import OmegaConf

    controller = dict(container["controller"])
    base = OmegaConf.create({"defaults": [{"/schema/controller@_here_": controller["name"]}, "_self_"]})
    if controller.get("compensation") == container.get("compensation"):
        controller["compensation"] = "${compensation}"
    base.merge_with(controller)
    for key, value in params.items():  # a gain's number, 6 per-DOF numbers, or a schedule's phases
        base[key] = float(value) if isinstance(value, (int, float)) else value
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    tmp = path.with_suffix(".yaml.tmp")  # written whole, then moved: never half a file
    tuned_on = " ".join(scenario or []) or "(the command's defaults)"
    tmp.write_text(f"# {note}\n# tuned on: {tuned_on}\n" + OmegaConf.to_yaml(base))
    os.replace(tmp, path)
    return path


def tune_job(session: Session, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    import optuna

    cfg, container = config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    space = search_space(cfg)
    seeds = cfg.eval.seed_list()
    objective, direction = cfg.tune.objective, cfg.tune.direction.value
    name = study_name(cfg)
    # our own line per trial instead; and a trial that an interrupt or a dead tracking process
    # stopped is Optuna's WARNING with a traceback: the command's one line says it (--debug shows it)
    optuna.logging.set_verbosity(optuna.logging.WARNING if session.debug else optuna.logging.ERROR)
    storage = open_storage(cfg.tune.storage)
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, direction=direction)
    from auvctl.app.report import stderr_console

    console = stderr_console()
    stale = fail_stale_trials(study, storage)
    if stale:
        console.print(f"auvctl: failed {len(stale)} trial(s) of study {name} left RUNNING by a process that is gone "
                      f"(killed): {', '.join(map(str, stale))}", soft_wrap=True)
    before = len(study.trials)
    check_tuning(cfg)  # (again: the CLI checked before any run; the library may call this directly)
    if "auvctl" not in study.user_attrs:
        study.set_user_attr("auvctl", study_identity(cfg))
    # Seeded by the study's size too: a resumed study goes on sampling where it was, instead
    # of replaying its first (random start-up) trials; the same study and seed still repeat.
    study.sampler = optuna.samplers.TPESampler(seed=cfg.tune.sampler_seed + before)
    tags = {"controller": cfg.controller.name, "study": name, "objective": f"{direction} {objective}"}
    # not staged: a long study's parent shows its config and tags in the UI from the start
    run_name = session.run_name("tune", cfg.controller.name, overrides=overrides)
    with open_job_run(session, cfg, run_name, overrides, tags, session.parent_run_id, staged=False) as parent:
        config_record(container).write(parent)
        # (plain values only below: a Ray worker gets these functions pickled, not the session)
        command, experiment_id, parent_id = session.command, parent.info.experiment_id, parent.run_id
        uri = tracking_uri(cfg.mlflow.tracking_uri)

        def trial_value(trial: optuna.Trial, tracker: Any) -> float:
            trial.set_user_attr(OWNER_TAG, owner())  # a later tune fails the trial if this process dies with it
            trial.set_user_attr(TUNE_RUN_ATTR, parent_id)  # (this command fails it if a Ray worker is lost with it)
            params = {k: trial.suggest_float(k, lo, hi) for k, (lo, hi) in space.items()}
            controller_cfg = dataclasses.replace(cfg.controller, **params)
            validate(controller_cfg, "controller.")
            ev = evaluate(scenario, build_controller(controller_cfg, scenario), seeds, cfg.controller.name)
            record = evaluation_record(ev, cfg, with_spread=True, timeseries=False)  # (one per trial: too many)
            record.params = {f"controller.{k}": v for k, v in params.items()}
            record.tags.update({"trial": str(trial.number), "study": name})
            value = ev.summary()[objective]
            pruned = ev.status != "completed" or not math.isfinite(value)
            if pruned:
                record.failure = f"pruned: {ev.reason or f'{objective} is {value}'}"
            with tracker.open_run(experiment_id, f"trial {trial.number}",
                                  {"command": command, "controller": cfg.controller.name}, parent_id,
                                  staged=True) as child:
                record.write(child)
            trial.set_user_attr("run_id", child.run_id)
            if pruned:
                raise optuna.TrialPruned(record.failure)
            return value

        done = 0

        def report(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
            nonlocal done
            done += 1
            console.print(_progress_line(trial, done, cfg.n_trials, study, objective), soft_wrap=True)

        worker_error = None
        workers = min(cfg.tune.workers, cfg.n_trials)  # (a worker with no trial to run is a process for nothing)
        if workers == 1:
            study.optimize(lambda trial: trial_value(trial, session.tracker), n_trials=cfg.n_trials,
                           callbacks=[report], catch=())
        else:
            storage_url = absolute_storage(cfg.tune.storage)  # (a Ray worker starts in another folder)

            def worker_study(k: int) -> optuna.Study:  # (each its own sampler: they must not draw alike)
                sampler = optuna.samplers.TPESampler(seed=cfg.tune.sampler_seed + before + 1000 * k, constant_liar=True)
                return optuna.load_study(study_name=name, storage=open_storage(storage_url), sampler=sampler)

            def progress(study: optuna.Study, trial: optuna.trial.FrozenTrial, n: int) -> None:
                console.print(_progress_line(trial, n, cfg.n_trials, study, objective), soft_wrap=True)

            def open_store(tracker: Any) -> None:  # (each worker's tracking process opens it under its lock)
                tracker.open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)

            executor = session.executor(cfg)
            if executor.name == "local":
                worker_error = run_workers(worker_study, open_store, trial_value, workers, cfg.n_trials,
                                           progress)
            else:
                report_new = _new_trials_reporter(study, before, cfg.n_trials, objective, console)
                try:
                    if executor.name == "ray":
                        from auvctl.app.executors import ray_init

                        worker_error = run_ray_workers(worker_study, open_store, trial_value, workers,
                                                       cfg.n_trials, report_new, ray_init(executor))
                    else:
                        worker_error = run_submitit_workers(worker_study, open_store, trial_value, workers,
                                                            cfg.n_trials, report_new, executor, session.runs_dir)
                finally:  # a worker lost mid-trial (dead, or cancelled on an interrupt) left its trial open
                    lost = fail_abandoned_trials(study, parent_id)  # (a later tune cannot: its owner is elsewhere)
                    ended = session.tracker.end_unfinished_children(uri, parent_id)
                    if lost or ended:
                        console.print(f"auvctl: failed {len(lost)} trial(s) and ended {len(ended)} trial run(s) as "
                                      f"KILLED that a lost {executor.name} worker left RUNNING", soft_wrap=True)
            study = optuna.load_study(study_name=name, storage=open_storage(cfg.tune.storage))  # (fresh: not cached)
        trials = _trials_table(study, space)
        parent.log_table(trials, "tables/trials")
        if cfg.mlflow.log_figures:
            _log_history(parent, _records(trials), objective, direction, space, cfg.figures, study)
        completed = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        result: dict[str, Any] = {"study": name, "storage": cfg.tune.storage, "objective": objective,
                                  "direction": direction, "search": {k: list(v) for k, v in space.items()},
                                  "trials_before": before, "trials_now": len(study.trials),
                                  "pruned": sum(t.state == optuna.trial.TrialState.PRUNED for t in study.trials),
                                  "trials": _records(trials)}
        if completed:
            best = study.best_trial
            tuned = f"{TUNED_PREFIX}{name}"
            note = (f"auvctl tune: study {name}, trial {best.number} of {len(study.trials)}, "
                    f"{objective} {best.value:.6g} ({direction}) over {len(seeds)} seeds")
            scenario = [o for o in overrides if not o.lstrip("+~").startswith(("tune.", "n_trials=", "hydra."))]
            path = write_controller_yaml(container, best.params, Path(cfg.tune.output_dir), tuned, note, scenario)
            parent.log_files([path], "controller")
            parent.log_metrics({f"best.{objective}": best.value})
            parent.set_tags({"best_trial": str(best.number), "best_run_id": str(best.user_attrs.get("run_id")),
                             "best_params": " ".join(f"{k}={v:.6g}" for k, v in best.params.items())})
            result.update({"best_trial": best.number, "best_value": json_number(best.value),
                           "best_params": best.params, "best_run_id": best.user_attrs.get("run_id"),
                           "controller_yaml": str(path.resolve()), "use": f"controller={tuned}"})
        parent.set_tags({"status": "completed" if completed else "diverged"})
        if worker_error is not None:  # (the trials that ran are logged above; the run ends FAILED)
            raise RuntimeError(worker_error)
        if not completed:
            parent.fail(f"every trial of study {name} diverged")
    return {"run_id": parent.run_id, "status": "completed" if completed else "diverged",
            "reason": "" if completed else f"every trial of study {name} diverged", "controllers": {},
            "tune": result}


def run_workers(make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                trial_value: Callable[[Any, Any], float], workers: int,
                n_trials: int, progress: Callable[[Any, Any, int], None]) -> str | None:
    """``n_trials`` trials of one study by ``workers`` processes forked from this one, each asking
    the storage for its next trial until the command's trials are all taken (a shared count, so
    exactly ``n_trials`` are asked for), each logging its trials' runs through a tracker of its
    own. A worker's error fails its trial and ends that worker; the others go on. Returns what
    went wrong (None: nothing). On Ctrl-C every worker fails the trial in hand and leaves."""
    from auvctl.app.executors import fork_context, run_forked

    ctx = fork_context()
    # (not Optuna's MaxTrialsCallback: it caps the study's trials, all commands' together, and
    # checks after each trial, so workers checking at once each ask one more; `left`, taken
    # under its lock before each ask, counts this command's trials only, exactly)
    left, finished, errors = ctx.Value("i", n_trials), ctx.Value("i", 0), ctx.SimpleQueue()
    # (this pid handed over, not read by the worker: one killed during its start-up would read
    # the pid of whoever adopted it, and run its trials for nobody)
    names = [f"auvctl-tune-{k}" for k in range(workers)]
    exits = run_forked(_trial_worker, [(k, make_study, open_store, trial_value, left, finished, errors, progress,
                                        os.getpid()) for k in range(workers)], names)
    failed = [errors.get() for _ in range(sum(code != 0 for code in exits)) if not errors.empty()]
    if not failed and all(code == 0 for code in exits):
        return None
    codes = ", ".join(f"{name} exit {code}" for name, code in zip(names, exits, strict=True) if code != 0)
    return f"tune worker failed ({codes}): {failed[0] if failed else 'killed'}"


CANCEL_WAIT_S = 15.0  # the longest an interrupted tune waits for its cancelled Ray tasks to end
TUNE_RUN_ATTR = "auvctl_tune_run"  # a trial's user attribute: the tune run that asked for it


def fail_abandoned_trials(study: Any, tune_run: str) -> list[int]:
    """Fail the trials ``tune_run`` asked for that are still RUNNING once its workers are all
    gone (cancelled, or dead with their node); their numbers."""
    import optuna

    lost = [t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
            if t.user_attrs.get(TUNE_RUN_ATTR) == tune_run]
    for number in lost:
        with contextlib.suppress(Exception):  # (finished meanwhile: nothing to fail)
            study.tell(number, state=optuna.trial.TrialState.FAIL)
    return lost


def absolute_storage(url: str) -> str:
    """``url`` with a local file's path made absolute (journal:///runs/x -> journal:////abs/runs/x)."""
    local = local_file(url)
    if local is None or local.is_absolute():
        return url
    return url[: url.index(":///") + 4] + str(local.absolute())


class _TrialCounter:
    """The trials still to ask for, shared by the Ray workers (a Ray actor): exactly n_trials."""

    def __init__(self, n_trials: int) -> None:
        self.left = n_trials

    def take(self) -> bool:
        self.left -= 1
        return self.left >= 0


def run_ray_workers(make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                    trial_value: Callable[[Any, Any], float], workers: int, n_trials: int,
                    report_new: Callable[[], None], init: dict[str, Any] | None = None) -> str | None:
    """:func:`run_workers` as Ray tasks on the cluster ``init`` (executor.ray: ray.init's keywords)
    or ``RAY_ADDRESS`` names (without either, a Ray instance of this machine, ended after): each
    logs its trials' runs straight to the tracking server; a shared counter (an actor) hands out
    exactly ``n_trials``; the trials are reported here as they end (``report_new``, polled). An
    interrupt cancels the tasks (the caller then fails their trials and ends their runs KILLED)."""
    from auvctl.app.executors import ray_session
    from auvctl.app.launch import job_mlflow_env

    with ray_session(init) as ray:
        return _ray_workers(ray, job_mlflow_env(), make_study, open_store, trial_value, workers, n_trials, report_new)


def _ray_workers(ray: Any, env: dict[str, str], make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                 trial_value: Callable[[Any, Any], float], workers: int, n_trials: int,
                 report_new: Callable[[], None]) -> str | None:
    from auvctl.app.executors import ray_tasks

    counter = ray.remote(_TrialCounter).remote(n_trials)
    outcomes = ray_tasks(_ray_trial_worker, [(make_study, open_store, trial_value, counter, k) for k in range(workers)],
                         env=env, poll=report_new, cancel_wait_s=CANCEL_WAIT_S)
    return _first_failure(outcomes)


def run_submitit_workers(make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                         trial_value: Callable[[Any, Any], float], workers: int, n_trials: int,
                         report_new: Callable[[], None], executor: Any, runs_dir: Path) -> str | None:
    """:func:`run_workers` as one submitit job array (executor=slurm, local_submitit). Jobs share
    no counter (no Ray actor, no memory in common), so the trials are shared out beforehand:
    worker k runs n_trials // workers of them, one more for the first n_trials % workers, exactly
    n_trials in all; a worker lost takes its share's remaining trials with it (the others are not
    given them). Trials are reported here as they end (``report_new``, polled)."""
    from auvctl.app.executors import SUBMITIT_CLUSTERS, submitit_folder, submitit_map

    shares = [n_trials // workers + (k < n_trials % workers) for k in range(workers)]
    outcomes = submitit_map(_trials_in_job, [(make_study, open_store, trial_value, share, k)
                                             for k, share in enumerate(shares)],
                            cluster=SUBMITIT_CLUSTERS[executor.name], parameters=dict(executor.submitit),
                            folder=submitit_folder(runs_dir), settle=True, name="auvctl-tune", poll=report_new)
    return _first_failure(outcomes)


def _first_failure(outcomes: list[Any]) -> str | None:
    """What the first failed worker said (its own words, or, where it died, its executor's
    error), or None: each worker's outcome is None, what failed, or the exception of its death."""
    errors = [outcome if isinstance(outcome, str) else
              f"{type(outcome).__name__}: {(str(outcome).strip().splitlines() or [''])[0]}"
              for outcome in outcomes if outcome is not None]
    return f"tune worker failed: {errors[0]}" if errors else None


def _trials_in_job(make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                   trial_value: Callable[[Any, Any], float], share: int, k: int) -> str | None:
    """A submitit job: ``share`` trials of the study; what failed, or None. A local job tracks
    through a forked tracker (killed with auvctl, its trial's run ends KILLED), a SLURM job in-process."""
    from auvctl.app.session import is_local_worker
    from auvctl.tracking import Tracker

    tracker = Tracker.for_worker() if is_local_worker() else Tracker()
    open_store(tracker)
    study = make_study(k)
    return _ask_and_tell(study, trial_value, tracker, itertools.repeat(True, share))


def _ray_trial_worker(make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                      trial_value: Callable[[Any, Any], float], counter: Any, k: int) -> str | None:
    """A Ray task: trials of the study while the counter hands them out; what failed, or None."""
    import ray

    from auvctl.app.executors import writable
    from auvctl.tracking import Tracker

    trial_value = writable(trial_value, ray.cloudpickle.dumps)  # (its scenario: read-only arrays, as Ray hands them)
    tracker = Tracker()  # in-process: the task's MLflow client, straight to the server
    open_store(tracker)
    study = make_study(k)
    return _ask_and_tell(study, trial_value, tracker, iter(lambda: ray.get(counter.take.remote()), False))


def _ask_and_tell(study: Any, trial_value: Callable[[Any, Any], float], tracker: Any, go_on: Any) -> str | None:
    """Trials of ``study`` while ``go_on`` yields True; what failed (this worker then stops; the
    others go on), or None."""
    import optuna

    for _ in go_on:
        trial = study.ask()
        try:
            value = trial_value(trial, tracker)
        except optuna.TrialPruned:
            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        except Exception as exc:  # noqa: BLE001 - see the docstring
            with contextlib.suppress(Exception):
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            return f"trial {trial.number}: {type(exc).__name__}: {exc}"
        else:
            study.tell(trial, value)
    return None


def _new_trials_reporter(study: Any, before: int, total: int, objective: str, console: Any) -> Callable[[], None]:
    """A progress line for each trial of ``study`` past the first ``before`` that has ended since the last call."""
    import optuna

    seen: set[int] = set()

    def report_new() -> None:
        ended = [t for t in study.get_trials(deepcopy=False) if t.number >= before and t.number not in seen
                 and t.state.is_finished()]
        for trial in sorted(ended, key=lambda t: t.datetime_complete or t.datetime_start):
            seen.add(trial.number)
            if trial.state != optuna.trial.TrialState.FAIL:
                console.print(_progress_line(trial, len(seen), total, study, objective), soft_wrap=True)

    return report_new


def _trial_worker(k: int, make_study: Callable[[int], Any], open_store: Callable[[Any], None],
                  trial_value: Callable[[Any, Any], float], left: Any, finished: Any, errors: Any,
                  progress: Callable[[Any, Any, int], None], main: int) -> None:
    import optuna

    from auvctl.tracking import Tracker

    tracker, trial = None, None
    try:
        if os.getppid() != main:  # (auvctl gone before this worker began)
            return
        tracker = Tracker.for_worker()  # its own: a worker killed leaves its trial's run KILLED, not RUNNING
        open_store(tracker)
        study = make_study(k)
        while True:
            with left.get_lock():
                if left.value <= 0 or os.getppid() != main:  # (auvctl killed: no trials for nobody)
                    return
                left.value -= 1
            trial = study.ask()
            try:
                value = trial_value(trial, tracker)
            except optuna.TrialPruned:
                frozen = study.tell(trial, state=optuna.trial.TrialState.PRUNED)
            else:
                frozen = study.tell(trial, value)
            trial = None
            with finished.get_lock():
                finished.value += 1
                n = finished.value
            progress(study, frozen, n)
    except BaseException as exc:
        if trial is not None:
            with contextlib.suppress(Exception):  # (the storage failing too: the exit says enough)
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
        if not isinstance(exc, KeyboardInterrupt):
            where = f"trial {trial.number}: " if trial is not None else ""
            errors.put(f"{where}{type(exc).__name__}: {exc}")
        raise SystemExit(1) from None
    finally:
        if tracker is not None and tracker.process is not None:
            tracker.process.close()


def _log_history(run: Any, trials: list[dict[str, Any]], objective: str, direction: str,
                 space: dict[str, tuple[float, float]], figures: Any, study: Any = None) -> None:
    """figures/tuning_history.png (each trial and the best so far; each gain against the value)
    and, with two completed trials or more and two gains, Optuna's parameter importances
    (figures/param_importances.png: fANOVA over the study's completed trials)."""
    import tempfile

    from auvctl.figures.plots import FigureStyle, save_figure, tuning_history

    style = FigureStyle.of(figures)
    with tempfile.TemporaryDirectory(prefix="auvctl-tune-") as folder:
        fig = tuning_history(trials, objective, direction, {k: list(v) for k, v in space.items()})
        run.log_files(save_figure(fig, Path(folder) / "tuning_history.png", style), "figures")
        importances = _importance_figure(study, objective) if study is not None and len(space) > 1 else None
        if importances is not None:
            run.log_files(save_figure(importances, Path(folder) / "param_importances.png", style), "figures")


def _importance_figure(study: Any, objective: str) -> Any:
    """Optuna's parameter-importance plot of ``study`` (None below two completed trials)."""
    import warnings

    import optuna
    from optuna.visualization.matplotlib import plot_param_importances

    from auvctl.figures.plots import _pyplot, metric_label

    if len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))) < 2:
        return None
    plt = _pyplot()  # (the Agg backend before Optuna's plot asks pyplot for a figure)
    # (Optuna's plots switch pyplot's style to ggplot for good: the rc context puts it back after)
    with warnings.catch_warnings(), plt.rc_context():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        ax = plot_param_importances(study, target_name=metric_label(objective))
    fig = ax.figure
    fig.set_size_inches(8.0, 4.5)
    ax.set_title("", loc="center")
    ax.set_title(f"Importance of each gain for {metric_label(objective)} (fANOVA over the study's trials)",
                 loc="left", fontsize=10)
    if ax.get_legend() is not None:  # (one entry, the objective: the title names it; it sat over the bars)
        ax.get_legend().remove()
    ax.set_xlabel("importance (its share of the objective's variance)")
    ax.set_ylabel("gain")
    fig.tight_layout()
    return fig


def _trials_table(study: Any, space: dict[str, tuple[float, float]]) -> pd.DataFrame:
    rows = []
    for t in study.trials:
        rows.append({"trial": t.number, "state": t.state.name.lower(), "value": t.value,
                     **{k: t.params.get(k) for k in space}, "run_id": t.user_attrs.get("run_id")})
    return pd.DataFrame(rows).set_index("trial")


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    return [{"trial": int(idx), **{k: (json_number(v) if isinstance(v, float) else v) for k, v in row.items()}}
            for idx, row in frame.iterrows()]

