"""Beyond one process, for real: a live `mlflow server` as the shared store, sweeps through a
live local Ray head (hydra/launcher=ray_cluster) and through submitit's local executor
(hydra/launcher=local_submitit), a job forced to raise. Skipped where Ray or submitit is not
installed (`pip install -e ".[ray,slurm]"`; .ci/run installs them). Every fixture stops what it
started by its process group."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live import ray_env, start_mlflow, start_ray, stop_group

HERE = Path(__file__).resolve().parent
JOBS = 8


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """`mlflow server` on 127.0.0.1: a sqlite backend and the artifacts it serves (every client
    uploads over HTTP), in a process group of its own."""
    started: list[subprocess.Popen] = []
    try:
        yield start_mlflow(tmp_path_factory.mktemp("mlflow-server"), started)
    finally:
        for proc in started:
            stop_group(proc)


@pytest.fixture(scope="module")
def ray_head(tmp_path_factory):
    """A local Ray head (2 CPUs, 127.0.0.1) started in a folder of its own: its workers start
    there, not in the folder auvctl runs in; they import tests/extensions."""
    pytest.importorskip("ray", reason="no Ray (pip install -e '.[ray]')")
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="no hydra-ray-launcher (pip install -e '.[ray]')")
    folder = tmp_path_factory.mktemp("ray")
    extra = {"PYTHONPATH": str(HERE / "extensions")}
    started: list[subprocess.Popen] = []
    try:
        address = start_ray(folder, started, extra)
        yield address, {**os.environ, **ray_env(folder), **extra}
    finally:
        for proc in started:
            stop_group(proc)


def _sweep(workdir: Path, env: dict[str, str], *args: str, timeout: int = 900) -> tuple[int, dict, str]:
    workdir.mkdir(parents=True, exist_ok=True)
    done = subprocess.run([sys.executable, "-m", "auvctl", "sweep", *args, "--json"], cwd=workdir, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert done.stdout.strip().startswith("{"), f"--json: stdout is not one JSON object: {done.stdout[:2000]}"
    return done.returncode, json.loads(done.stdout), done.stderr


def _client(url: str):
    import mlflow

    return mlflow.MlflowClient(url)


def _check_sweep_on_server(url: str, report: dict, jobs: int) -> None:
    """One parent; every child FINISHED with its metrics, tables and figures; nothing RUNNING."""
    client = _client(url)
    parent = client.get_run(report["parent_run_id"])
    assert parent.info.status == "FINISHED"
    children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert len(children) == jobs
    for child in children:
        assert child.info.status == "FINISHED", child.data.tags.get("reason")
        assert {"x.std", "mean_std_12", "pose_rms"} <= set(child.data.metrics)
        paths = {a.path for a in client.list_artifacts(child.info.run_id)}
        assert {"config.yaml", "tables", "tracking_errors.png", "pose_tracking.png"} <= paths
        tables = {a.path for a in client.list_artifacts(child.info.run_id, "tables")}
        assert "tables/statistics.json" in tables
    assert {a.path for a in client.list_artifacts(parent.info.run_id, "tables")} >= {"tables/jobs.json"}
    assert not client.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


def _lams(n: int) -> str:
    return ",".join(str(1 + k) for k in range(n))


def test_a_sweep_through_a_live_ray_head_lands_on_the_server(server, ray_head, tmp_path):
    address, env = ray_head
    code, report, err = _sweep(tmp_path / "elsewhere", env, "controller=iismc", f"controller.lam={_lams(JOBS)}",
                               "sim.duration=1", "eval.seeds=1", "hydra/launcher=ray_cluster",
                               f"hydra.launcher.ray.init.address={address}", f"mlflow.tracking_uri={server}")
    assert code == 0, err[-3000:]
    assert len(report["runs"]) == JOBS and all(r["status"] == "completed" for r in report["runs"])
    _check_sweep_on_server(server, report, JOBS)
    assert not (tmp_path / "elsewhere" / "runs" / "mlflow.db").exists()  # nothing went to a sqlite store


def _raising_law(workdir: Path) -> None:
    conf = workdir / "runs" / "conf" / "controller"
    conf.mkdir(parents=True, exist_ok=True)
    (conf / "raising.yaml").write_text("_target_: raising_law.RaisingLaw\nfail_at: -1.0\n")


def test_a_job_that_raises_on_ray_fails_its_child_alone(server, ray_head, tmp_path):
    address, env = ray_head
    workdir = tmp_path / "raising"
    _raising_law(workdir)
    code, report, err = _sweep(workdir, env, "controller=raising", "controller.fail_at=-1,0.3,-2", "sim.duration=1",
                               "eval.seeds=1", "hydra/launcher=ray_cluster",
                               f"hydra.launcher.ray.init.address={address}", f"mlflow.tracking_uri={server}")
    assert code == 1, err[-3000:]
    by_job = {r["job"]: r for r in report["runs"]}
    assert [by_job[j]["status"] for j in range(3)] == ["completed", "failed", "completed"]
    assert "forced failure at t=0.30 s" in by_job[1]["reason"]
    client = _client(server)
    failed = client.get_run(by_job[1]["run_id"])
    assert failed.info.status == "FAILED" and "forced failure" in failed.data.tags["reason"]
    for j in (0, 2):
        assert client.get_run(by_job[j]["run_id"]).info.status == "FINISHED"
    parent = client.get_run(report["parent_run_id"])
    jobs = client.load_table(parent.info.experiment_id, "tables/jobs.json", run_ids=[parent.info.run_id])
    assert sorted(jobs["status"]) == ["completed", "completed", "failed"]
    assert not client.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


def test_a_sweep_through_submitits_local_executor_lands_on_the_server(server, tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="no hydra-submitit-launcher "
                        "(pip install -e '.[slurm]')")
    env = {**os.environ, "PYTHONPATH": str(HERE / "extensions")}
    jobs = 4
    code, report, err = _sweep(tmp_path / "submitit", env, "controller=iismc", f"controller.lam={_lams(jobs)}",
                               "sim.duration=1", "eval.seeds=1", "hydra/launcher=local_submitit",
                               f"mlflow.tracking_uri={server}")
    assert code == 0, err[-3000:]
    _check_sweep_on_server(server, report, jobs)
    sweep_dir = Path(report["runs"][0]["output_dir"]).parent
    assert list(sweep_dir.glob(".submitit/*/*_result.pkl"))  # submitit's own pickled results, as on SLURM


def _ray_job_pids() -> set[int]:
    out = subprocess.run(["pgrep", "-f", "ray::_run_job"], capture_output=True, text=True).stdout
    return {int(p) for p in out.split()}


def test_a_ray_worker_killed_mid_sweep_ends_its_run_killed(server, ray_head, tmp_path):
    """kill -9 of the Ray worker running a job: Ray runs the job again (max_retries), the sweep
    completes, and the dead attempt's run ends KILLED with the reason (not RUNNING for ever)."""
    import threading

    address, env = ray_head
    client = _client(server)
    before = {r.info.run_id for r in client.search_runs([e.experiment_id for e in client.search_experiments()])}
    killed: list[int] = []

    def kill_one_running_job() -> None:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            running = [r for r in client.search_runs([e.experiment_id for e in client.search_experiments()],
                                                     "attributes.status = 'RUNNING'")
                       if r.info.run_id not in before and "mlflow.parentRunId" in r.data.tags]
            pids = _ray_job_pids()
            if running and pids:
                pid = min(pids)
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.3)

    killer = threading.Thread(target=kill_one_running_job, daemon=True)
    killer.start()
    code, report, err = _sweep(tmp_path / "killed", env, "controller=iismc", "controller.lam=3,4", "sim.duration=20",
                               "eval.seeds=30", "hydra/launcher=ray_cluster",
                               f"hydra.launcher.ray.init.address={address}", f"mlflow.tracking_uri={server}")
    killer.join(timeout=10)
    assert killed, "no job was seen running to kill"
    assert code == 0, err[-3000:]
    assert all(r["status"] == "completed" for r in report["runs"])
    parent = client.get_run(report["parent_run_id"])
    children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    statuses = sorted(c.info.status for c in children)
    assert statuses.count("FINISHED") == 2 and set(statuses) <= {"FINISHED", "KILLED"}
    for child in children:
        if child.info.status == "KILLED":
            assert "ended without ending it" in child.data.tags["reason"]
    assert not client.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


def test_killing_auvctl_mid_submitit_sweep_ends_its_jobs_and_their_runs(tmp_path):
    """kill -9 of auvctl while submitit's local jobs run: the jobs (grandchildren of auvctl,
    through submitit's controller) see it gone, end their runs KILLED and exit; nothing RUNNING."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="no hydra-submitit-launcher "
                        "(pip install -e '.[slurm]')")
    import mlflow

    workdir = tmp_path / "killed"
    workdir.mkdir()
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "sweep", "controller=iismc", "controller.lam=3,4",
                               "sim.duration=20", "eval.seeds=200", "hydra/launcher=local_submitit"], cwd=workdir,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        store = workdir / "runs" / "mlflow.db"
        deadline = time.monotonic() + 180
        while True:  # both jobs' runs open (read-only sqlite: MLflow opening a store being created migrates it twice)
            if len(_running_children(store)) == 2:
                break
            assert auvctl.poll() is None and time.monotonic() < deadline, "the jobs' runs never opened"
            time.sleep(0.5)
        jobs = subprocess.run(["pgrep", "-f", f"submitit.core._submit {workdir}"], capture_output=True,
                              text=True).stdout.split()
        assert jobs
        os.kill(auvctl.pid, signal.SIGKILL)
        auvctl.wait()
        deadline = time.monotonic() + 60
        while any(_alive(int(pid)) for pid in jobs):
            assert time.monotonic() < deadline, "submitit's jobs outlived auvctl"
            time.sleep(0.5)
    finally:
        try:
            os.killpg(auvctl.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    client = mlflow.MlflowClient(f"sqlite:///{store}")
    runs = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])]
    assert runs and all(r.info.status == "KILLED" for r in runs), [(r.info.run_name, r.info.status) for r in runs]


def _running_children(store: Path) -> list[str]:
    import sqlite3

    if not store.is_file():
        return []
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5) as db:
            return [row[0] for row in db.execute(
                "SELECT runs.run_uuid FROM runs JOIN tags ON tags.run_uuid = runs.run_uuid "
                "WHERE runs.status = 'RUNNING' AND tags.key = 'mlflow.parentRunId'")]
    except sqlite3.Error:  # (not created yet)
        return []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
