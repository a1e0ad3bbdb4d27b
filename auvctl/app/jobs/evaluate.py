"""What one run command does once its config is composed: simulate, log to MLflow, report.

A job returns a JSON-ready dict; the CLI prints it (as tables or JSON) and gathers the jobs
of a multirun. Every MLflow run a job opens ends FINISHED, FAILED (diverged or an error,
with the reason) or KILLED (Ctrl-C).
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from auvctl.app.jobs.sweep import run_label, swept_keys
from auvctl.config.library import controller_name
from auvctl.config.rules import validate
from auvctl.control import build_controller
from auvctl.control.tracking_error import CHANNELS
from auvctl.evaluation import Comparison, Evaluation, channel_stats, evaluate, json_number
from auvctl.options import redact_text
from auvctl.sim import Scenario
from auvctl.tracking import flatten, tracking_uri

if TYPE_CHECKING:
    from auvctl.app.session import Session
    from auvctl.tracking import Run  # or its RemoteRun twin: the same methods


def config_objects(cfg: Any) -> tuple[Any, dict[str, Any]]:
    """(schema object, resolved plain dict) of a composed DictConfig, every value rule checked."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from auvctl.compose import name_user_controllers

    if HydraConfig.initialized():  # in the job hydra.main runs: name a user's controller by its option
        name_user_controllers(cfg, HydraConfig.get().runtime.choices)
    container = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    container.pop("hydra", None)
    obj = OmegaConf.to_object(cfg)
    validate(obj)
    return obj, container


def _timeseries(ev: Evaluation) -> str:
    """The first seed's episode as CSV: t, pose and reference, velocities, tau, u_p, errors, the
    disturbance acting and the one the law compensated (0, the true tau_d, or the observer's estimate)."""
    import io

    ep = ev.episode
    names, columns = ["t"], [ep.t[:, None]]
    for i, name in enumerate(("x", "y", "z", "phi", "theta", "psi")):
        names += [name, f"{name}_d"]
        columns += [ep.eta[:, i:i + 1], ep.eta_d[:, i:i + 1]]
    names += ["u", "v", "w", "p", "q", "r", *(f"tau_{n}" for n in "XYZKMN"), *(f"u_p{i + 1}" for i in range(6)),
              *(f"e_{name}" for name in CHANNELS), *(f"tau_d_{n}" for n in "XYZKMN"),
              *(f"tau_d_hat_{n}" for n in "XYZKMN")]
    columns += [ep.nu, ep.tau, ep.u_p, ep.errors,
                *(np.zeros_like(ep.tau) if a is None else a for a in (ep.tau_d, ep.tau_d_hat))]
    buffer = io.StringIO()
    # np.savetxt, not DataFrame.to_csv: 3-4x faster for the ~100k numbers of a 20 s episode
    np.savetxt(buffer, np.hstack(columns), fmt="%.8g", delimiter=",", header=",".join(names), comments="")
    return buffer.getvalue()


def _metrics(ev: Evaluation, with_spread: bool) -> dict[str, float]:
    tables = {"": ev.mean(), ".spread": ev.spread()} if with_spread else {"": ev.mean()}
    out = {f"{ch}.{stat}{suffix}": value for suffix, table in tables.items()
           for ch, row in zip(table.index, table.to_numpy(), strict=True)
           for stat, value in zip(table.columns, row, strict=True)}
    out.update(ev.summary())
    return {k: float(v) for k, v in out.items()}


@dataclass
class RunRecord:
    """What a run logs, computed before the run opens: the CLI prepares it while MLflow is
    still loading in the tracking process, which then only has to write it."""

    params: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    texts: dict[str, str] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)
    failure: str | None = None  # the run ends FAILED with this reason

    def write(self, run: Run) -> None:
        if self.params:
            run.log_params(self.params)
        if self.metrics:
            run.log_metrics(self.metrics)
        for path, frame in self.tables.items():
            run.log_table(frame, path)
        for path, text in self.texts.items():
            run.log_text(text, path)
        if self.tags:
            run.set_tags(self.tags)
        if self.failure is not None:
            run.fail(self.failure)


def evaluation_record(ev: Evaluation, cfg: Any, with_spread: bool, timeseries: bool = True) -> RunRecord:
    """An evaluation's metrics, statistics table, tags and (``timeseries`` and the config's
    mlflow.log_timeseries) the first seed's time series."""
    table = ev.mean()
    if with_spread:
        table = pd.concat({"mean": table, "spread": ev.spread()}, axis=1)
    texts = {}
    if timeseries and cfg.mlflow.log_timeseries and len(ev.episode.t):
        texts[f"timeseries/seed{ev.seeds[0]}.csv"] = _timeseries(ev)
    return RunRecord(metrics=_metrics(ev, with_spread), tables={"tables/statistics": table}, texts=texts,
                     tags={"status": ev.status, "reason": ev.reason, "seeds": str(ev.seeds)},
                     failure=ev.reason if ev.status != "completed" else None)


# Where a run's figures go. MLflow's compare-runs view shows only the files at the root of the
# runs' artifacts that every run has (folders are skipped; MLflow 3.18), so the figures of one
# law (simulate, eval, a compare's child) are at the root, and selecting two such runs shows them
# side by side; a compare's overlays of every law are in its parent's figures/.
OWN_FIGURES_AT = ""
OVERLAYS_AT = "figures"


@contextmanager
def _figures(session: Session, cfg: Any, episodes: dict[str, Any], apart: tuple[str, ...] = ()) -> Iterator[Any]:
    """Start rendering the figures in forked processes (the session's figure server's, if it
    has one); the block calls ``log(run, at)`` once the run exists, which waits for them and
    logs them under ``at``, and ``log(run, at, name)`` for the figures of law ``name`` alone
    (one of ``apart``)."""
    if not cfg.mlflow.log_figures:
        yield lambda run, at, name=None: None
        return
    from auvctl.figures.plots import FigureStyle
    from auvctl.figures.render import BackgroundFigures

    job = BackgroundFigures(episodes, session.figures, apart, FigureStyle.of(cfg.figures))

    def log(run: Run, at: str, name: str | None = None) -> None:
        run.log_files(job.files() if name is None else job.own(name), at)

    try:
        yield log
    finally:
        job.cleanup()


def _attempt(fn: Callable[[], Any]) -> tuple[Any, Exception | None]:
    """Run ``fn``; an exception is kept, to be recorded on the run that reports it."""
    try:
        return fn(), None
    except Exception as exc:  # noqa: BLE001 - re-raised inside the run, which ends FAILED
        return None, exc


def _controller_result(ev: Evaluation, with_spread: bool) -> dict[str, Any]:
    """The job result's entry for one controller (its run_id added once the run exists)."""
    return {"run_id": None, "status": ev.status, "reason": ev.reason, "seeds": ev.seeds,
            "channels": channel_stats(ev, with_spread), "summary": {k: json_number(v) for k, v in ev.summary().items()}}


@contextmanager
def open_job_run(session: Session, cfg: Any, name: str, overrides: list[str], tags: dict[str, str],
                 parent: str | None, staged: bool = True, resume: str | None = None) -> Iterator[Any]:
    """The job's run (``resume``: that run, reopened); an exception leaving it carries the run's
    id (``run_id``) to the report. Staged by default: a job's results arrive at its end anyway,
    written in one go there (Run)."""
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    experiment_id = session.tracker.open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    note = {NOTE_TAG: run_note(session.command, overrides, {})}  # (a job with numbers to tell says more at its end)
    with session.tracker.open_run(experiment_id, name, {"command": session.command,
                                                        "overrides": " ".join(overrides), **note,
                                                        **session.job_tags, **tags},
                                  parent, resume, staged=staged) as run:
        try:
            yield run
        except Exception as exc:
            with suppress(AttributeError):  # (an exception type with __slots__ keeps its own)
                exc.run_id = run.run_id  # the FAILED run a sweep's summary points at
            raise


NOTE_TAG = "mlflow.note.content"  # a run's description in MLflow's UI (its Overview, Markdown)


def run_note(command: str, overrides: list[str], results: dict[str, dict[str, Any]], what: str = "") -> str:
    """A run's one-paragraph description: what ran, each law's headline numbers and the command
    line that reruns it (its password, if any, redacted where the tag is written)."""
    from auvctl.app.report import headline

    ran = what or f"auvctl {command}"
    lines = "; ".join(headline(name, result) for name, result in results.items())
    rerun = " ".join(["auvctl", command, *(o for o in overrides if not o.startswith("hydra."))])
    return f"{ran}. {lines}.\n\nCommand: `{rerun}`" if lines else f"{ran}.\n\nCommand: `{rerun}`"


def config_record(container: dict[str, Any]) -> RunRecord:
    """Every resolved config value as a param (flattened keys) and the config as YAML."""
    from omegaconf import OmegaConf

    return RunRecord(params=flatten(container), texts={"config.yaml": redact_text(OmegaConf.to_yaml(container))})


RUN_ID = re.compile(r"[0-9a-f]{32}")


def what_computes(cfg: Any, leave_out: tuple[str, ...]) -> dict[str, Any]:
    """``cfg`` (its schema objects) as a dict of what its numbers depend on: ``leave_out`` and
    where the work ran (``executor``: any gives the same numbers) aside. For the digests that
    say whether stored trials compare, as they were before the executor group: eval's former
    ``executor`` and ``submitit`` keys, at their defaults, so a study made then still matches."""
    rest = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in (*leave_out, "executor")}
    if isinstance(rest.get("eval"), dict):
        rest["eval"] = {**rest["eval"], "executor": "local", "submitit": {}}
    return rest


def chunks_key(container: dict[str, Any]) -> str:
    """A digest of what computes a chunked eval's chunks: its config (less where it is logged and
    ``resume``) and auvctl's version. A kept chunk of another key is run again."""
    import hashlib
    import json

    from auvctl import __version__

    what = {k: v for k, v in container.items() if k not in ("mlflow", "resume", "executor")}
    return hashlib.sha256(json.dumps([__version__, what], sort_keys=True, default=str).encode()).hexdigest()


def chunks_folder(runs_dir: Path, run_id: str) -> Path:
    """Where a chunked eval keeps its config and its finished chunks until it ends FINISHED."""
    return runs_dir / "chunks" / run_id


def _keep_for_resume(folder: Path, container: dict[str, Any], overrides: list[str]) -> None:
    """What `auvctl eval --resume` needs of this run: its config (the store's password redacted:
    a resume takes mlflow.* from its own command line) and its overrides (its description's
    command). Best effort: a folder that cannot be written costs the resume, not the eval."""
    import json

    from omegaconf import OmegaConf

    with suppress(OSError):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.yaml").write_text(redact_text(OmegaConf.to_yaml(container)))
        (folder / "run.json").write_text(json.dumps({"overrides": overrides}))


def _resumable(run_id: str, runs_dir: Path) -> tuple[Any, list[str]]:
    """The config and overrides the chunked eval ``run_id`` kept (ConfigError if it kept none, or
    they are not a plain eval config: a run's files are data, never a class to build or a
    resolver to call)."""
    import json

    from omegaconf import OmegaConf

    from auvctl.app.jobs.train import resolver_in, target_in
    from auvctl.errors import ConfigError

    folder = chunks_folder(runs_dir, run_id)
    try:
        stored = OmegaConf.load(folder / "config.yaml")
        overrides = json.loads((folder / "run.json").read_text())["overrides"]
        plain = OmegaConf.to_container(stored, resolve=False)
    except FileNotFoundError:
        raise ConfigError("--resume", run_id, f"has nothing to resume here: a chunked eval (eval.chunks > 1) keeps "
                                              f"its chunks in {folder} until it finishes") from None
    except Exception as exc:  # noqa: BLE001 - a torn or foreign file: one line, no traceback
        raise ConfigError("--resume", run_id, f"its kept config in {folder} cannot be read: "
                                              f"{(str(exc).splitlines() or [type(exc).__name__])[0]}") from None
    if not (isinstance(plain, dict) and isinstance(overrides, list) and all(isinstance(o, str) for o in overrides)):
        raise ConfigError("--resume", run_id, f"its kept config in {folder} is not an eval's")
    if (where := target_in(plain)) is not None:
        raise ConfigError("--resume", run_id, f"its kept config names a _target_ at {where}: auvctl builds a "
                                              "_target_ only from your own config tree, never from a run's files")
    if (found := resolver_in(plain)) is not None:
        raise ConfigError("--resume", run_id, f"its kept config calls a resolver at {found[0]} ({found[1]!r}): "
                                              "a run's files are data, auvctl resolves nothing from them")
    return stored, overrides


def resumed_eval_config(cfg_node: Any, runs_dir: Path) -> tuple[Any, list[str]]:
    """The chunked eval ``cfg_node.resume``'s own config, with mlflow.* from this command line, and
    its overrides."""
    from omegaconf import OmegaConf

    from auvctl.config.app import EvalConfig
    from auvctl.config.library import CONTROLLER_SCHEMAS
    from auvctl.errors import ConfigError

    run_id = cfg_node.resume
    if not isinstance(run_id, str) or not RUN_ID.fullmatch(run_id):
        raise ConfigError("--resume", run_id, "must be an MLflow run id (32 hex digits): the chunked eval's")
    stored, overrides = _resumable(run_id, runs_dir)
    try:
        controller = stored.pop("controller")
        schema = CONTROLLER_SCHEMAS[controller.name]
        merged = OmegaConf.merge(OmegaConf.structured(EvalConfig), stored)
        merged.controller = OmegaConf.merge(OmegaConf.structured(schema), controller)
    except Exception as exc:  # noqa: BLE001 - a key or a value the schema refuses
        raise ConfigError("--resume", run_id, "its kept config is not an eval's: "
                                              f"{(str(exc).splitlines() or [type(exc).__name__])[0]}") from None
    # (its store and experiment are the run's; only the tracking URI comes from this command line:
    # the kept one has its password redacted)
    merged.mlflow.tracking_uri = cfg_node.mlflow.tracking_uri
    merged.resume = run_id
    if merged.eval.chunks < 2:
        raise ConfigError("--resume", run_id, "is not a chunked eval (eval.chunks < 2): it kept no chunks")
    return merged, overrides


RUNNING_RULE = "is running: another auvctl holds its chunks (the eval itself, or a resume of it)"


def check_chunks(cfg: Any, scenario: Any = None, fetch: Any = None) -> None:
    """eval.chunks > 1 on an executor that can run here (Ray or submitit installed, SLURM here for
    slurm, parameters submitit takes, a folder for submitit's files); --resume names a chunked
    eval that kept its chunks here (ConfigError otherwise). Creates nothing."""
    from auvctl.app.session import RUNS_DIR
    from auvctl.errors import ConfigError

    if getattr(cfg, "resume", None) is not None:
        from omegaconf import OmegaConf

        from auvctl.app.executors import held

        resumed, _ = resumed_eval_config(cfg, RUNS_DIR)
        with held(chunks_folder(RUNS_DIR, cfg.resume)) as mine:
            if not mine:
                raise ConfigError("--resume", cfg.resume, RUNNING_RULE)
        cfg = OmegaConf.to_object(resumed)
        validate(cfg)
    if cfg.eval.chunks > 1:  # (a chunk returns its statistics here: any store works)
        from auvctl.app.checks import executor_refusal

        if (refused := executor_refusal(cfg, RUNS_DIR)) is not None:
            raise ConfigError(*refused)


def single_controller_job(session: Session, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """`simulate` (one seed) or `eval` (eval.seeds): one controller, one MLflow run."""
    command = session.command
    resume = cfg_node.get("resume") if command == "eval" else None
    if resume:  # (a chunked eval's run, going on with the chunks it kept)
        cfg_node, overrides = resumed_eval_config(cfg_node, session.runs_dir)
    cfg, container = config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario, session.fetcher(cfg.mlflow.tracking_uri))
    seeds = cfg.eval.seed_list() if command == "eval" else [cfg.seed]
    name = controller_name(cfg.controller)
    with_spread = command == "eval"
    # Simulate first, then render the figures in the background while MLflow is loaded and
    # written: the two overlap on two cores. A simulation error is recorded on a FAILED run.
    chunks = min(cfg.eval.chunks, len(seeds)) if command == "eval" else 1  # (a chunk holds a seed at least)
    opened = functools.partial(open_job_run, session, cfg, session.run_name(command, name, overrides=overrides),
                               overrides, {"controller": name}, session.parent_run_id, resume=resume)
    record = None
    if chunks > 1:  # a Monte-Carlo split over processes or a cluster (auvctl.app.executors)
        import shutil
        from contextlib import ExitStack

        from auvctl.app.executors import KeptChunks, chunk_map, held
        from auvctl.errors import ConfigError
        from auvctl.evaluation import evaluate_chunked, split_seeds

        key = chunks_key(container)
        kept: list[KeptChunks] = []

        def chunked() -> Any:  # (an executor that cannot start, e.g. Ray unreachable, fails the run too)
            with chunk_map(session.executor(cfg), session.runs_dir, chunks) as map_chunks:
                kept.append(KeptChunks(map_chunks, folder, key))
                ev = evaluate_chunked(scenario, controller, seeds, name, chunks, kept[0])
            if kept[0].kept:  # (its rate is of the chunks run now, not of those a run before it ran)
                bounds = np.cumsum([0] + [len(part) for part in split_seeds(list(seeds), chunks)])
                members = np.concatenate([np.arange(bounds[i], bounds[i + 1]) for i in kept[0].kept])
                ran = ev.vehicle_steps - int(np.sum(np.maximum(ev.batch.n_samples[members] - 1, 0)))
                ev = dataclasses.replace(ev, vehicle_steps=ran)
            return ev

        # Its run first, with its config: chunks on a cluster take long, and a kill -9 meanwhile
        # leaves a run the next command ends KILLED (see auvctl.tracking.owner), not nothing; each
        # chunk's statistics are kept as it finishes, for `auvctl eval --resume RUN_ID`, under a
        # lock that this command holds until it ends (a second resume of it is refused).
        with ExitStack() as stack:
            if resume:
                folder = chunks_folder(session.runs_dir, resume)
                if not stack.enter_context(held(folder)):
                    raise ConfigError("--resume", resume, RUNNING_RULE)
            run = stack.enter_context(opened())
            folder = chunks_folder(session.runs_dir, run.run_id)
            if not resume:
                stack.enter_context(held(folder))
                config_record(container).write(run)
                _keep_for_resume(folder, container, overrides)
            run.flush()
            ev, error = _attempt(chunked)
            if resume and kept:
                run.set_tags({"chunks_kept": f"{len(kept[0].kept)} of {chunks}"})
            with _figures(session, cfg, {name: ev.episode} if ev else {}) as log_figures:
                if error is None:
                    record, error = _attempt(lambda: evaluation_record(ev, cfg, with_spread))
                result = _write_evaluation(session, run, ev, record, error, log_figures, overrides)
            shutil.rmtree(folder, ignore_errors=True)  # (its result logged: nothing left to resume)
            if resume and kept:
                result["chunks_kept"] = len(kept[0].kept)
    else:  # simulate first, then the figures render while MLflow loads in the tracking process
        ev, error = _attempt(lambda: evaluate(scenario, controller, seeds, name))
        with _figures(session, cfg, {name: ev.episode} if ev else {}) as log_figures:
            if error is None:
                record, error = _attempt(lambda: evaluation_record(ev, cfg, with_spread))
            with opened() as run:
                config_record(container).write(run)
                result = _write_evaluation(session, run, ev, record, error, log_figures, overrides)
    result["run_id"] = run.run_id
    return {"run_id": run.run_id, "status": ev.status, "reason": ev.reason, "controllers": {name: result}}


def _write_evaluation(session: Session, run: Any, ev: Evaluation | None, record: Any, error: Exception | None,
                      log_figures: Callable[..., None], overrides: list[str]) -> dict[str, Any]:
    """An evaluation's statistics, tables and figures on its run, and its result; ``error``
    (the simulation's, or its record's) is raised instead, failing the run."""
    if error is not None:
        raise error
    record.write(run)
    log_figures(run, OWN_FIGURES_AT)
    result = _controller_result(ev, session.command == "eval")
    run.set_tags({NOTE_TAG: run_note(session.command, overrides, {ev.name: result},
                                     f"{ev.name} over {len(ev.seeds)} seed(s) of auvctl {session.command}")})
    return result


def _comparison_record(comparison: Comparison) -> tuple[RunRecord, dict[str, Any]]:
    """The parent run's tables and metrics, and the job result's comparison entries."""
    table, improvements, summary = comparison.table(), comparison.improvements(), comparison.summary()
    pairs = comparison.pairs()
    paper_headline = comparison.paper_headline()
    record = RunRecord(tables={"tables/table4": table, "tables/improvement": improvements,
                               "tables/summary": summary})
    if len(pairs):
        record.tables["tables/pairs"] = pairs
        record.metrics.update({f"{pair.replace(' vs ', '_vs_')}.{key}": value for pair, row in pairs.iterrows()
                               for key, value in row.items()})
    record.metrics.update({f"{name}.{key}": value for name, row in summary.iterrows()
                           for key, value in row.items() if key != "status"})
    record.metrics["paper_headline_pct"] = paper_headline
    diverged = [name for name, ev in comparison.evaluations.items() if ev.status != "completed"]
    status = "diverged" if diverged else "completed"
    reason = "; ".join(f"{name}: {comparison.evaluations[name].reason}" for name in diverged)
    record.tags = {"status": status, "reason": reason}
    record.failure = reason if diverged else None
    return record, {
        "status": status, "reason": reason, "baseline": comparison.baseline,
        "table4": _records(table), "improvement": _records(improvements),
        "summary": {name: {k: (v if isinstance(v, str) else json_number(v)) for k, v in row.items()}
                    for name, row in summary.iterrows()},
        "paper_headline_pct": paper_headline,
        "pairs": _records(pairs),
    }


def _compare_records(cfg: Any, container: dict[str, Any], evaluations: dict[str, Evaluation],
                     timeseries: bool = True) -> tuple[dict[str, RunRecord], RunRecord, dict[str, Any]]:
    """What a compare logs: a record per controller's child run, the parent's, and the result."""
    children = {}
    for name, ev in evaluations.items():
        children[name] = evaluation_record(ev, cfg, with_spread=True, timeseries=timeseries)
        children[name].params = flatten({"controller": container["controllers"][name]})
    return (children, *_comparison_record(Comparison(evaluations, cfg.baseline)))


def _log_compare(parent: Run, session: Session, evaluations: dict[str, Evaluation],
                 prepared: tuple[dict[str, RunRecord], RunRecord, dict[str, Any]], label: str = "",
                 log_figures: Callable[[Run, str, str], None] | None = None) -> dict[str, Any]:
    """Write a compare's child runs (one per controller, named ``compare <controller> <label>``,
    each with its own figures where ``log_figures`` is given) and its parent's record."""
    children, parent_record, result = prepared
    result["controllers"] = {}
    for name, record in children.items():
        tags = {"command": session.command, "controller": name}
        child_name = " ".join(w for w in ("compare", name, label) if w)
        entry = _controller_result(evaluations[name], True)
        with session.tracker.open_run(parent.info.experiment_id, child_name, tags, parent.run_id,
                                      staged=True) as child:
            record.write(child)
            if log_figures is not None:
                log_figures(child, OWN_FIGURES_AT, name)
            child.set_tags({NOTE_TAG: f"{headline_of(name, entry)}: one law of the compare {parent.run_id}."})
        result["controllers"][name] = {**entry, "run_id": child.run_id}
    parent_record.write(parent)
    return result


def headline_of(name: str, result: dict[str, Any]) -> str:
    from auvctl.app.report import headline

    return headline(name, result)


def compare_job(session: Session, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """`compare`: one run with a child per controller; the figures draw all on the same axes."""
    cfg, container = config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    seeds, fetch = cfg.eval.seed_list(), session.fetcher(cfg.mlflow.tracking_uri)
    evaluations, error = _attempt(lambda: {
        name: evaluate(scenario, build_controller(ctrl_cfg, scenario, fetch, f"controllers.{name}"), seeds, name)
        for name, ctrl_cfg in cfg.controllers.items()})
    episodes = {name: ev.episode for name, ev in (evaluations or {}).items()}
    with _figures(session, cfg, episodes, apart=tuple(episodes)) as log_figures:
        if error is None:  # while MLflow loads in the tracking process
            prepared, error = _attempt(lambda: _compare_records(cfg, container, evaluations))
        label = run_label(overrides, session.swept)
        with open_job_run(session, cfg, session.run_name("compare", overrides=overrides), overrides,
                          {"controller": ",".join(cfg.controllers)}, session.parent_run_id) as parent:
            config_record(container).write(parent)
            if error is not None:
                raise error
            result = _log_compare(parent, session, evaluations, prepared, label, log_figures)
            log_figures(parent, OVERLAYS_AT)
            parent.set_tags({NOTE_TAG: run_note("compare", overrides, result["controllers"],
                                                f"{', '.join(cfg.controllers)} compared over {len(seeds)} seed(s), "
                                                f"baseline {cfg.baseline}")})
    return {"run_id": parent.run_id, **result}


def _records(frame: pd.DataFrame) -> dict[str, dict[str, Any]]:
    flat = frame.copy()
    if hasattr(flat.columns, "levels"):
        flat.columns = [".".join(str(c) for c in col) for col in flat.columns]
    return {str(idx): {k: (bool(v) if isinstance(v, (bool, np.bool_)) else json_number(v)) for k, v in row.items()}
            for idx, row in flat.iterrows()}


# The controller fields that only set numbers of the gain array: eval jobs differing in
# nothing else (and in their seeds) are members of one batched evaluation.
GAIN_FIELDS = ("lam1", "mu", "xi", "lam", "beta", "a", "boundary_layer", "width", "observer_time_constant")


def _fixed_gain(controller_cfg: Any) -> bool:
    from auvctl.config.library import IISMCConfig, SMCConfig

    return isinstance(controller_cfg, (SMCConfig, IISMCConfig))


def batchable(command: str, configs: list[Any]) -> bool:
    """Eval or compare jobs whose configs differ only in numbers: the gains of fixed-gain
    controllers (SMC, IISMC) and the seeds. A DIISMC, whose gains come from its policy, must
    be the same in every job."""
    import dataclasses

    if command not in ("eval", "compare") or len(configs) < 2:
        return False
    controllers = [c.controller for c in configs] if command == "eval" else [
        ctrl for c in configs for ctrl in c.controllers.values()]
    if command == "eval" and not all(_fixed_gain(c) for c in controllers):
        return False

    def rest(cfg: Any) -> dict[str, Any]:
        tree = dataclasses.asdict(cfg)
        nodes = {"controller": cfg.controller} if command == "eval" else cfg.controllers
        for name, node in nodes.items():
            if _fixed_gain(node):
                for key in GAIN_FIELDS:
                    (tree["controller"] if command == "eval" else tree["controllers"][name]).pop(key, None)
        tree.pop("seed")  # (not read by eval or compare)
        tree["eval"].pop("seeds")
        return tree

    first = rest(configs[0])
    return all(rest(cfg) == first for cfg in configs[1:])


def _evaluate_jobs(scenario: Scenario, controller_cfgs: list[Any], seed_lists: list[list[int]], name: str,
                   fetch: Callable[[str], Any]) -> list[Evaluation]:
    """One controller name across the jobs: a single evaluation shared when its config and seeds
    are the same everywhere, else one batched call over the jobs' gain sets (fixed-gain laws)."""
    from auvctl.evaluation import evaluate_gain_sets

    if all(c == controller_cfgs[0] for c in controller_cfgs) and all(s == seed_lists[0] for s in seed_lists):
        controller = build_controller(controller_cfgs[0], scenario, fetch)
        shared = evaluate(scenario, controller, seed_lists[0], name)
        return [shared] * len(controller_cfgs)
    if not _fixed_gain(controller_cfgs[0]):  # the same DIISMC over each job's own seeds
        controller = build_controller(controller_cfgs[0], scenario, fetch)
        return [evaluate(scenario, controller, seeds, name) for seeds in seed_lists]
    controllers = [build_controller(c, scenario) for c in controller_cfgs]  # fixed gains: no policy to fetch
    return evaluate_gain_sets(scenario, controllers, seed_lists, name)


def batched_jobs(session: Session, configs: list[Any], job_overrides: list[list[str]], parent: Run) -> list[dict]:
    """The jobs of a :func:`batchable` multirun, evaluated together (:func:`_evaluate_jobs`),
    then logged as Hydra's jobs would be (eval: a child run per job; compare: a run per job
    with a child per controller), without time series or figures: `auvctl eval` or `auvctl
    compare` with a job's overrides draws them."""
    from omegaconf import OmegaConf

    command = session.command
    swept = swept_keys(job_overrides)
    scenario = Scenario.from_config(configs[0])
    seed_lists = [cfg.eval.seed_list() for cfg in configs]
    names = [configs[0].controller.name] if command == "eval" else list(configs[0].controllers)
    fetch = session.fetcher(configs[0].mlflow.tracking_uri)  # (the jobs of one multirun share a store)

    def evaluate_all() -> list[dict[str, Evaluation]]:
        per_job: list[dict[str, Evaluation]] = [{} for _ in configs]
        for name in names:
            nodes = [cfg.controller if command == "eval" else cfg.controllers[name] for cfg in configs]
            for evaluations, ev in zip(per_job, _evaluate_jobs(scenario, nodes, seed_lists, name, fetch), strict=True):
                evaluations[name] = ev
        return per_job

    per_job, error = _attempt(evaluate_all)
    results = []
    for job, (cfg, overrides) in enumerate(zip(configs, job_overrides, strict=True)):
        container = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True, enum_to_str=True)
        tags = {"command": command, "controller": ",".join(names), "overrides": " ".join(overrides),
                "batched": "true", "job": str(job)}
        label = run_label(overrides, swept)
        run_name = " ".join(w for w in (command, names[0] if command == "eval" else "", label) if w)
        with session.tracker.open_run(parent.info.experiment_id, run_name, tags, parent.run_id, staged=True) as run:
            config_record(container).write(run)
            if error is not None:
                reason = f"{type(error).__name__}: {error}"
                RunRecord(tags={"status": "failed"}, failure=reason).write(run)
                results.append({"job": job, "overrides": overrides, "run_id": run.run_id, "status": "failed",
                                "reason": reason, "controllers": {}})
                continue
            evaluations = per_job[job]
            if command == "eval":
                ev = evaluations[names[0]]
                evaluation_record(ev, cfg, with_spread=True, timeseries=False).write(run)
                result = {"status": ev.status, "reason": ev.reason,
                          "controllers": {names[0]: {**_controller_result(ev, True), "run_id": run.run_id}}}
            else:
                prepared = _compare_records(cfg, container, evaluations, timeseries=False)
                result = _log_compare(run, session, evaluations, prepared, label)
        results.append({"job": job, "overrides": overrides, "run_id": run.run_id, "output_dir": None, **result})
    return results
