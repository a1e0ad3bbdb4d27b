"""What a sweep ranks its jobs by, and its summary: one row per job, the best one named.

Every multirun (``auvctl sweep``, or a run command with ``-m``) logs this summary on its
parent run: the table ``tables/jobs`` (each job's overrides, status, run id, headline
statistics and objective) and the best job as tags (``best_job``, ``best_run_id``,
``best_overrides``) and the metric ``best.<statistic>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvctl.options import OBJECTIVES


@dataclass(frozen=True)
class Objective:
    """Rank jobs by ``statistic`` of one controller: the job's own for simulate and eval, the
    controller named ``controller`` in a compare job (default: the last one it lists, the
    proposed controller by auvctl's convention: smc, iismc, diismc)."""

    statistic: str = "mean_std_12"
    maximize: bool = False
    controller: str | None = None

    def __post_init__(self) -> None:
        if self.statistic not in OBJECTIVES:
            raise ValueError(f"--objective={self.statistic!r}: must be one of {', '.join(OBJECTIVES)}")

    @property
    def direction(self) -> str:
        return "maximize" if self.maximize else "minimize"

    def controller_of(self, result: dict[str, Any]) -> str | None:
        names = list(result.get("controllers", {}))
        if not names:
            return None
        return self.controller if self.controller is not None else names[-1]

    def value(self, result: dict[str, Any]) -> float | None:
        """The job's objective; None for a job that failed or diverged (it cannot be best)."""
        if result.get("status") != "completed":
            return None
        name = self.controller_of(result)
        entry = result.get("controllers", {}).get(name)
        value = None if entry is None else entry.get("summary", {}).get(self.statistic)
        return float(value) if value is not None and math.isfinite(value) else None


SWEPT_ENV = "AUVCTL_SWEPT"  # in a multirun job's environment: the keys its jobs differ in (run names)
JOB_ENV = "AUVCTL_JOB"  # set by a multirun's job for itself: its number, the `job` tag of its run


def swept_keys(jobs: list[list[str]]) -> list[str]:
    """The override keys whose values differ between the jobs, in the order first given."""
    if len(jobs) < 2:
        return []
    everywhere = set.intersection(*(set(job) for job in jobs))
    keys: list[str] = []
    for job in jobs:
        for override in job:
            key = override.partition("=")[0].lstrip("+~")
            if override not in everywhere and not key.startswith("hydra") and key not in keys:
                keys.append(key)
    return keys


def sweep_label(jobs: list[list[str]], longest: int = 40) -> str:
    """What a multirun swept, for its parent's name: each swept key once with its values in job
    order (``lam=2,10 xi=0.01,0.03``), a key's values cut at ``longest`` characters."""
    words = []
    for key in swept_keys(jobs):
        values = [o.partition("=")[2] for job in jobs for o in job if o.partition("=")[0].lstrip("+~") == key]
        shown = ",".join(dict.fromkeys(values))
        shown = shown if len(shown) <= longest else shown[:longest - 3] + "..."
        words.append(f"{key.removeprefix('controller.').removeprefix('controllers.')}={shown}")
    return " ".join(words)


# Overrides a single run's name leaves out: where it is tracked and how figures are written
# say nothing of what ran; the controller and the preset are named already
UNNAMED_KEYS = ("mlflow.", "hydra", "figures.", "controller", "experiment")


def single_label(overrides: list[str], longest: int = 120) -> str:
    """What a single run (no multirun) ran with, for its name: its overrides, short, but those
    UNNAMED_KEYS begin (``controller.lam=5`` is named, ``controller=iismc`` is not)."""
    kept = [o for o in overrides if not o.lstrip("+~").startswith(UNNAMED_KEYS) or
            o.lstrip("+~").startswith(("controller.", "controllers."))]
    label = run_label(kept, [o.partition("=")[0].lstrip("+~") for o in kept])
    return label if len(label) <= longest else label[:longest - 3] + "..."


def run_label(overrides: list[str], swept: list[str] | tuple[str, ...]) -> str:
    """What tells a job's run apart from its siblings: its swept overrides, short (``lam=2
    xi=0.01``, ``smc.lam=2``: a controller's keys without ``controller.`` or ``controllers.``)."""
    label = []
    for override in overrides:
        key, _, value = override.partition("=")
        key = key.lstrip("+~")
        if key in swept:
            label.append(f"{key.removeprefix('controller.').removeprefix('controllers.')}={value}")
    return " ".join(label)


def summarise(results: list[dict[str, Any]], objective: Objective) -> dict[str, Any]:
    """The sweep's summary: every job with its objective, and the best job (None if none completed)."""
    everywhere = set.intersection(*(set(r.get("overrides", [])) for r in results)) if len(results) > 1 else set()
    jobs = []
    for r in results:
        overrides = list(r.get("overrides", []))
        jobs.append({"job": r["job"], "overrides": overrides, "status": r["status"], "run_id": r.get("run_id"),
                     "varied": [o for o in overrides if o not in everywhere],  # what tells the jobs apart
                     "controller": objective.controller_of(r), "objective": objective.value(r)})
    ranked = [j for j in jobs if j["objective"] is not None]
    best = None
    if ranked:
        pick = max if objective.maximize else min
        best = pick(ranked, key=lambda j: j["objective"])
    return {"objective": objective.statistic, "direction": objective.direction, "jobs": jobs,
            "best_job": None if best is None else best["job"],
            "best_run_id": None if best is None else best["run_id"],
            "best_overrides": None if best is None else best["overrides"],
            "best_value": None if best is None else best["objective"]}


# What a multirun of `auvctl train` (one job per training seed) reports over its seeds.
TRAINING_STATISTICS = ("eval.pose_rms", "eval.mean_std_12", "final_return", "wall_time_s", "steps_per_s")


def training_seeds(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Every training job's seed and final evaluation (a failed job too, its seed from its
    overrides), and each statistic's mean and spread (population std) over the completed ones."""
    rows = []
    for r in results:
        train = r.get("train") or {}
        seed = train.get("seed")
        if seed is None:  # a failed job has no result: its seed is what it was given
            seed = next((o.partition("=")[2] for o in r.get("overrides", []) if o.startswith("seed=")), None)
        rows.append({"job": r["job"], "seed": None if seed is None else int(seed), "run_id": r.get("run_id"),
                     "status": r["status"], "policy": r.get("policy"),
                     **{k: train.get(k) for k in TRAINING_STATISTICS}})
    done = [row for row in rows if row["status"] == "completed"]
    stats = {}
    for key in TRAINING_STATISTICS:
        values = [float(row[key]) for row in done if row[key] is not None and math.isfinite(row[key])]
        if values:
            mean = sum(values) / len(values)
            spread = math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))
            stats[key] = {"mean": mean, "spread": spread, "min": min(values), "max": max(values), "n": len(values)}
    return {"seeds": rows, "statistics": stats, "completed": len(done), "total": len(rows)}


def overall_status(results: list[dict[str, Any]]) -> str:
    statuses = {r["status"] for r in results}
    for status in ("failed", "diverged"):
        if status in statuses:
            return status
    return "completed"



def log_sweep_summary(parent: Any, results: list[dict[str, Any]], objective: Objective,
                       training: bool = False, figures: Any = None) -> dict[str, Any]:
    """The jobs table and the best job on the multirun's parent, and (``figures``: the config's
    figures settings, None for none) the objective against the swept values; returns the summary."""
    import pandas as pd

    from auvctl.app.jobs.sweep import summarise, training_seeds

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
        if any(x.get("killed_attempts") for x in results):  # a job run again (Ray): its dead attempts' runs
            row["killed_attempts"] = " ".join(r.get("killed_attempts", []))
        for name, c in r.get("controllers", {}).items():
            for key, value in c.get("summary", {}).items():
                row[f"{name}.{key}"] = value
        rows.append(row)
    if rows:
        jobs = pd.DataFrame(rows).set_index("job")
        jobs.attrs["key_columns"] = [f"objective.{objective.statistic}", "status"]  # (the UI's copy: first)
        parent.log_table(jobs, "tables/jobs")
    swept = swept_keys([list(r.get("overrides", [])) for r in results])
    if figures is not None and swept and any(j["objective"] is not None for j in summary["jobs"]):
        _log_sweep_figure(parent, summary["jobs"], swept, objective, figures)
    failed = [r for r in results if r["status"] == "failed"]
    tags = {"status": overall_status(results), "jobs": str(len(results)),
            "objective": f"{objective.direction} {objective.statistic}"}
    if summary["best_job"] is not None:
        tags.update({"best_job": str(summary["best_job"]), "best_run_id": str(summary["best_run_id"]),
                     "best_overrides": " ".join(summary["best_overrides"]) or "(defaults)"})
        parent.log_metrics({f"best.{objective.statistic}": summary["best_value"]})
    best = (f"best job {summary['best_job']} ({' '.join(summary['best_overrides']) or 'the defaults'}): "
            f"{objective.statistic} {summary['best_value']:.4g}" if summary["best_job"] is not None else
            "no job completed")
    tags["mlflow.note.content"] = (f"A sweep of {len(results)} jobs, {objective.direction} "
                                   f"{objective.statistic}: {best}; {len(failed)} failed. Its jobs are its children "
                                   "(press + beside it), ranked in tables/jobs.")
    parent.set_tags(tags)
    if failed:
        parent.fail("; ".join(f"job {r['job']}: {r['reason']}" for r in failed))
    return summary


def _log_sweep_figure(parent: Any, jobs: list[dict[str, Any]], swept: list[str], objective: Objective,
                      figures: Any) -> None:
    import tempfile

    from auvctl.figures.plots import FigureStyle, save_figure, sweep_objective

    with tempfile.TemporaryDirectory(prefix="auvctl-sweep-") as folder:
        fig = sweep_objective(jobs, swept, objective.statistic, objective.direction)
        parent.log_files(save_figure(fig, Path(folder) / "sweep_objective.png", FigureStyle.of(figures)), "figures")

