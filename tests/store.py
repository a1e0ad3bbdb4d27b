"""Reading a working folder's local MLflow store (runs/mlflow.db), for the CLI tests."""

from __future__ import annotations

from pathlib import Path


def client(workdir: Path):
    import mlflow

    return mlflow.MlflowClient(f"sqlite:///{workdir}/runs/mlflow.db")


def all_runs(workdir: Path):
    if not (workdir / "runs" / "mlflow.db").is_file():  # no store yet: no runs (and none created here)
        return []
    c = client(workdir)
    exp = c.get_experiment_by_name("auvctl")
    return [] if exp is None else c.search_runs([exp.experiment_id], max_results=10_000)
