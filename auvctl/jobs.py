"""What one run command does once its config is composed: simulate, log to MLflow, report.

A job returns a JSON-ready dict; the CLI prints it (as tables or JSON) and gathers the jobs
of a multirun. Every MLflow run a job opens ends FINISHED, FAILED (diverged or an error,
with the reason) or KILLED (Ctrl-C).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from auvctl.control import build_controller
from auvctl.control.tracking_error import CHANNELS
from auvctl.evaluation import Comparison, Evaluation, channel_stats, evaluate, json_number
from auvctl.schema import validate
from auvctl.sim import Scenario
from auvctl.tracking import PARENT_ENV, configured_store, flatten, open_experiment, open_run, tracking_uri

if TYPE_CHECKING:
    from auvctl.tracking import Run  # or its RemoteRun twin: the same methods


def _config_objects(cfg: Any) -> tuple[Any, dict[str, Any]]:
    """(schema object, resolved plain dict) of a composed DictConfig, every value rule checked."""
    from omegaconf import OmegaConf

    container = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    container.pop("hydra", None)
    obj = OmegaConf.to_object(cfg)
    validate(obj)
    return obj, container


def _timeseries(ev: Evaluation) -> str:
    """The first seed's episode as CSV: t, pose and reference, velocities, tau, u_p, errors."""
    import io

    ep = ev.episode
    names, columns = ["t"], [ep.t[:, None]]
    for i, name in enumerate(("x", "y", "z", "phi", "theta", "psi")):
        names += [name, f"{name}_d"]
        columns += [ep.eta[:, i:i + 1], ep.eta_d[:, i:i + 1]]
    names += ["u", "v", "w", "p", "q", "r", *(f"tau_{n}" for n in "XYZKMN"), *(f"u_p{i + 1}" for i in range(6)),
              *(f"e_{name}" for name in CHANNELS)]
    columns += [ep.nu, ep.tau, ep.u_p, ep.errors]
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


def _log_evaluation(run: Run, ev: Evaluation, cfg: Any, with_spread: bool) -> None:
    run.log_metrics(_metrics(ev, with_spread))
    table = ev.mean()
    if with_spread:
        table = pd.concat({"mean": table, "spread": ev.spread()}, axis=1)
    run.log_table(table, "tables/statistics")
    if cfg.mlflow.log_timeseries and len(ev.episode.t):
        run.log_text(_timeseries(ev), f"timeseries/seed{ev.seeds[0]}.csv")
    run.set_tags({"status": ev.status, "reason": ev.reason, "seeds": str(ev.seeds)})
    if ev.status != "completed":
        run.fail(ev.reason)


@contextmanager
def _figures(cfg: Any, episodes: dict[str, Any]) -> Iterator[Any]:
    """Start rendering the figures in a forked process (before mlflow is imported); the block
    calls ``log(run)`` once the run exists, which waits for them and logs them."""
    if not cfg.mlflow.log_figures:
        yield lambda run: None
        return
    from auvctl.figures import BackgroundFigures

    job = BackgroundFigures(episodes)
    try:
        yield lambda run: run.log_files(job.files(), "figures")
    finally:
        job.cleanup()


def _attempt(fn: Callable[[], Any]) -> tuple[Any, Exception | None]:
    """Run ``fn``; an exception is kept, to be recorded on the run that reports it."""
    try:
        return fn(), None
    except Exception as exc:  # noqa: BLE001 - re-raised inside the run, which ends FAILED
        return None, exc


def _controller_result(ev: Evaluation, run_id: str, with_spread: bool) -> dict[str, Any]:
    return {"run_id": run_id, "status": ev.status, "reason": ev.reason, "seeds": ev.seeds,
            "channels": channel_stats(ev, with_spread), "summary": {k: json_number(v) for k, v in ev.summary().items()}}


def _open(command: str, cfg: Any, name: str, overrides: list[str], tags: dict[str, str], parent: str | None) -> Any:
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    experiment_id = open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    return open_run(experiment_id, name, {"command": command, "overrides": " ".join(overrides), **tags}, parent)


def _log_config(run: Run, container: dict[str, Any]) -> None:
    """Every resolved config value as a param (flattened keys) and the config as YAML."""
    from omegaconf import OmegaConf

    run.log_params(flatten(container))
    run.log_text(OmegaConf.to_yaml(container), "config.yaml")


def single_controller_job(command: str, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """`simulate` (one seed) or `eval` (eval.seeds): one controller, one MLflow run."""
    cfg, container = _config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    seeds = cfg.eval.seed_list() if command == "eval" else [cfg.seed]
    name = cfg.controller.name
    # Simulate first, then render the figures in the background while MLflow is loaded and
    # written: the two overlap on two cores. A simulation error is recorded on a FAILED run.
    ev, error = _attempt(lambda: evaluate(scenario, controller, seeds, name))
    with _figures(cfg, {name: ev.episode} if ev else {}) as log_figures, \
            _open(command, cfg, f"{command}-{name}", overrides, {"controller": name},
                  os.environ.get(PARENT_ENV)) as run:
        _log_config(run, container)
        if error is not None:
            raise error
        _log_evaluation(run, ev, cfg, with_spread=command == "eval")
        log_figures(run)
    return {"run_id": run.run_id, "status": ev.status, "reason": ev.reason,
            "controllers": {name: _controller_result(ev, run.run_id, command == "eval")}}


def compare_job(command: str, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """`compare`: one run with a child per controller; the figures draw all on the same axes."""
    cfg, container = _config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    seeds = cfg.eval.seed_list()
    results: dict[str, Any] = {}
    evaluations, error = _attempt(lambda: {
        name: evaluate(scenario, build_controller(ctrl_cfg, scenario), seeds, name)
        for name, ctrl_cfg in cfg.controllers.items()})
    episodes = {name: ev.episode for name, ev in (evaluations or {}).items()}
    with _figures(cfg, episodes) as log_figures, \
            _open(command, cfg, "compare", overrides, {"controller": ",".join(cfg.controllers)},
                  os.environ.get(PARENT_ENV)) as parent:
        _log_config(parent, container)
        if error is not None:
            raise error
        for name, ev in evaluations.items():
            with open_run(parent.info.experiment_id, f"compare-{name}", {"command": command, "controller": name},
                     parent.run_id) as child:
                child.log_params(flatten({"controller": container["controllers"][name]}))
                _log_evaluation(child, ev, cfg, with_spread=True)
            results[name] = _controller_result(ev, child.run_id, True)
        comparison = Comparison(evaluations, cfg.baseline)
        table, improvements, summary = comparison.table(), comparison.improvements(), comparison.summary()
        parent.log_table(table, "tables/table4")
        parent.log_table(improvements, "tables/improvement")
        parent.log_table(summary, "tables/summary")
        pairs = comparison.pairs()
        if len(pairs):
            parent.log_table(pairs, "tables/pairs")
            parent.log_metrics({f"{pair.replace(' vs ', '_vs_')}.{key}": value for pair, row in pairs.iterrows()
                                for key, value in row.items()})
        parent.log_metrics({f"{name}.{key}": value for name, row in summary.iterrows()
                            for key, value in row.items() if key != "status"})
        paper_headline = comparison.paper_headline()
        parent.log_metrics({"paper_headline_pct": paper_headline})
        log_figures(parent)
        diverged = [name for name, ev in evaluations.items() if ev.status != "completed"]
        status = "diverged" if diverged else "completed"
        reason = "; ".join(f"{name}: {evaluations[name].reason}" for name in diverged)
        parent.set_tags({"status": status, "reason": reason})
        if diverged:
            parent.fail(reason)
    return {
        "run_id": parent.run_id, "status": status, "reason": reason, "baseline": cfg.baseline,
        "controllers": results,
        "table4": _records(table), "improvement": _records(improvements),
        "summary": {name: {k: (v if isinstance(v, str) else json_number(v)) for k, v in row.items()}
                    for name, row in summary.iterrows()},
        "paper_headline_pct": paper_headline,
        "pairs": _records(pairs),
    }


def _records(frame: pd.DataFrame) -> dict[str, dict[str, Any]]:
    flat = frame.copy()
    if hasattr(flat.columns, "levels"):
        flat.columns = [".".join(str(c) for c in col) for col in flat.columns]
    return {str(idx): {k: (bool(v) if isinstance(v, (bool, np.bool_)) else json_number(v)) for k, v in row.items()}
            for idx, row in flat.iterrows()}


def train_job(command: str, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """`train`: see :mod:`auvctl.rl.session` (torch loads only here)."""
    from auvctl.rl.session import train_job as run_training

    return run_training(command, cfg_node, overrides)


JOBS: dict[str, Callable[[str, Any, list[str]], dict[str, Any]]] = {
    "simulate": single_controller_job,
    "eval": single_controller_job,
    "compare": compare_job,
    "train": train_job,
}


def run_job(command: str, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """Run ``command`` on a composed config; exceptions propagate after the runs are ended."""
    t0 = time.perf_counter()
    with configured_store(cfg_node.mlflow.tracking_uri):  # runs:/ URIs resolve in the job's store
        result = JOBS[command](command, cfg_node, overrides)
    result["wall_time_s"] = time.perf_counter() - t0
    return result
