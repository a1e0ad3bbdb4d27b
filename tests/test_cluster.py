"""The cluster tier (`make test-cluster`, marked ``cluster``): auvctl against services brought up
on this machine as a cluster would run them, each torn down by the process group it was started
in (tests/cluster.py): a PostgreSQL server as Optuna's storage and as an `mlflow server`'s store,
and a Ray cluster of two nodes (a head and a worker node, both 127.0.0.1), one of them killed
mid-evaluation. Every result equals the serial run's, seed for seed; nothing is left RUNNING.

and a single-node SLURM with accounting (munged, MariaDB, slurmdbd, slurmctld, slurmd): chunked
evals, a sweep and a front through it, `scancel`, and `kill -9` of auvctl mid-eval then `--resume`.

A part this machine cannot run is skipped with its reason (PostgreSQL or psycopg missing, Ray
missing, the SLURM daemons missing or not root).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cluster import (
    HEAD_IP,
    MULTI_NODE,
    NODE_IP,
    Unavailable,
    ray_nodes,
    start_postgres,
    start_ray_worker_node,
    start_slurm,
)
from live import ray_env, start_mlflow, start_ray, stop_group

pytestmark = pytest.mark.cluster
HERE = Path(__file__).resolve().parent


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}


@pytest.fixture(scope="module")
def postgres():
    pytest.importorskip("psycopg", reason="no psycopg (pip install -e '.[postgres]')")
    started: list[subprocess.Popen] = []
    folder = None
    try:
        try:
            uris, folder = start_postgres(started)
        except (Unavailable, RuntimeError, subprocess.SubprocessError) as exc:  # (installed, not startable here)
            pytest.skip(f"PostgreSQL: {str(exc)[-800:]}")
        yield uris
    finally:
        for proc in started:
            stop_group(proc)
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def pg_server(postgres, tmp_path_factory):
    """`mlflow server` on the PostgreSQL database (artifacts it serves)."""
    started: list[subprocess.Popen] = []
    try:
        yield start_mlflow(tmp_path_factory.mktemp("mlflow-pg"), started, postgres["mlflow"])
    finally:
        for proc in started:
            stop_group(proc)


def _auvctl(workdir: Path, *args: str, env: dict[str, str] | None = None, timeout: int = 900) -> dict:
    workdir.mkdir(parents=True, exist_ok=True)
    done = subprocess.run([sys.executable, "-m", "auvctl", *args, "--json"], cwd=workdir, env=env or _env(),
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def _pg_rows(uri: str, sql: str) -> list[tuple]:
    import psycopg

    with psycopg.connect(uri) as con:
        return con.execute(sql).fetchall()


TUNE = ("tune", "--trials", "6", "sim.duration=2", "eval.seeds=2", "mlflow.log_figures=false")


def test_tune_on_postgres_storage_equals_the_journal_study(postgres, tmp_path):
    """tune.storage=postgresql://...: the study lives in PostgreSQL, trial for trial the one a
    journal file holds (one worker: the same sampler draws); two workers on it share one study of
    exactly n_trials trials, none left RUNNING."""
    import optuna

    postgres = postgres["optuna"]
    on_pg = _auvctl(tmp_path / "pg", *TUNE, "--study", "one", f"tune.storage={postgres}")["runs"][0]
    on_file = _auvctl(tmp_path / "file", *TUNE, "--study", "one", "tune.storage=journal:///runs/optuna.journal")
    on_file = on_file["runs"][0]
    assert on_pg["tune"]["best_value"] == on_file["tune"]["best_value"]
    assert on_pg["tune"]["best_params"] == on_file["tune"]["best_params"]
    study = optuna.load_study(study_name="one", storage=postgres)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 6
    _auvctl(tmp_path / "pg2", *TUNE, "--workers", "2", "--study", "two", f"tune.storage={postgres}")
    two = optuna.load_study(study_name="two", storage=postgres)
    assert sorted(t.number for t in two.trials) == list(range(6))
    assert all(t.state.name == "COMPLETE" for t in two.trials)
    assert _pg_rows(postgres, "SELECT count(*) FROM studies")[0][0] == 2


def test_a_sweep_on_an_mlflow_server_backed_by_postgres_equals_the_local_store(pg_server, postgres, tmp_path):
    """A 4-job joblib sweep with an `mlflow server` on PostgreSQL as its store: every job a
    FINISHED child on the server (its rows in PostgreSQL), the numbers of the same sweep on the
    local sqlite store."""
    import mlflow

    sweep = ("sweep", "controller=iismc", "controller.lam=2,4,6,8", "sim.duration=2", "eval.seeds=2",
             "mlflow.log_figures=false", "executor.jobs=2")
    served = _auvctl(tmp_path / "served", *sweep, f"mlflow.tracking_uri={pg_server}")
    local = _auvctl(tmp_path / "local", *sweep)

    def by_lam(report: dict) -> dict[str, float]:
        return {next(o for o in r["overrides"] if o.startswith("controller.lam=")):
                r["controllers"]["iismc"]["summary"]["mean_std_12"] for r in report["runs"]}

    assert by_lam(served) == by_lam(local) and len(by_lam(local)) == 4
    client = mlflow.MlflowClient(pg_server)
    parent = client.get_run(served["parent_run_id"])
    children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert parent.info.status == "FINISHED" and len(children) == 4
    assert all(c.info.status == "FINISHED" for c in children)
    statuses = dict(_pg_rows(postgres["mlflow"], "SELECT status, count(*) FROM runs GROUP BY status"))
    assert statuses == {"FINISHED": 5}, statuses  # (the parent and its 4 children, in PostgreSQL's rows)


@pytest.fixture(scope="module")
def two_nodes(tmp_path_factory):
    """A Ray head (1 CPU) and a worker node (1 CPU), each on a loopback address of its own: a
    chunk per node."""
    pytest.importorskip("ray", reason="no Ray (pip install -e '.[ray]')")
    folder = tmp_path_factory.mktemp("ray2")
    head: list[subprocess.Popen] = []
    node: list[subprocess.Popen] = []
    try:
        try:
            address = start_ray(folder, head, MULTI_NODE, cpus=1, ip=HEAD_IP)
            start_ray_worker_node(address, folder, node, cpus=1)
        except (RuntimeError, subprocess.SubprocessError) as exc:  # (a node that cannot start here)
            pytest.skip(f"Ray: {str(exc)[-800:]}")
        yield address, {**_env(), **ray_env(folder), **MULTI_NODE, "RAY_ADDRESS": address}, node
    finally:
        for proc in node + head:
            stop_group(proc)


def test_every_ray_node_is_on_loopback(two_nodes):
    address, env, _ = two_nodes
    nodes = ray_nodes(address, env)
    assert len(nodes) == 2, nodes
    assert {n["NodeManagerAddress"] for n in nodes} == {HEAD_IP, NODE_IP}, nodes  # never the machine's interface


def _parent(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return 0


def _chunk_processes(ancestor: int) -> list[int]:
    """The processes below ``ancestor`` running a Ray chunk (Ray titles a busy worker by its task)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if b"_ray_chunk" not in cmdline.read_bytes():
                continue
        except OSError:
            continue
        pid = int(cmdline.parent.name)
        up = _parent(pid)
        while up > 1 and up != ancestor:
            up = _parent(up)
        if up == ancestor:
            found.append(pid)
    return found


def test_an_eval_over_two_ray_nodes_survives_one_killed_and_equals_the_serial_run(two_nodes, tmp_path):
    """executor=ray, 2 chunks over two nodes; the worker node killed (its process group, as
    a machine lost) while it runs its chunk: Ray runs that chunk again on the head, and the
    statistics are the serial run's, seed for seed; the run FINISHED."""
    address, env, node = two_nodes
    args = ("eval", "--controller", "iismc", "--seeds", "300", "sim.duration=20", "mlflow.log_figures=false")
    serial = _auvctl(tmp_path / "serial", *args)["runs"][0]["controllers"]["iismc"]
    workdir = tmp_path / "ray"
    workdir.mkdir()
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", *args, "eval.chunks=2", "executor=ray", "--json"],
                              cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not _chunk_processes(node[0].pid):
            assert auvctl.poll() is None and time.monotonic() < deadline, auvctl.communicate()[1][-3000:]
            time.sleep(0.2)
        stop_group(node[0])  # (SIGTERM, then SIGKILL: the node and its workers gone)
        out, err = auvctl.communicate(timeout=600)
    finally:
        if auvctl.poll() is None:
            auvctl.kill()
    assert auvctl.returncode == 0, err[-3000:]
    on_ray = json.loads(out)["runs"][0]["controllers"]["iismc"]
    assert on_ray["seeds"] == serial["seeds"] and on_ray["channels"] == serial["channels"]
    for key in ("pose_rms", "mean_std_12", "effort", "chattering"):
        assert on_ray["summary"][key] == serial["summary"][key], key


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    """A single-node SLURM with accounting; the environment its commands need."""
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    started: list[subprocess.Popen] = []
    try:
        try:
            extra = start_slurm(tmp_path_factory.mktemp("slurm"), started)
        except (Unavailable, RuntimeError, subprocess.SubprocessError) as exc:  # (installed, not startable here)
            pytest.skip(f"SLURM: {str(exc)[-800:]}")
        yield {**_env(), **extra}
    finally:
        for proc in reversed(started):
            stop_group(proc)


def _queue(env: dict[str, str]) -> list[str]:
    """The states of the jobs SLURM has queued or running."""
    out = subprocess.run(["squeue", "-h", "-o", "%T"], env=env, capture_output=True, text=True, timeout=60).stdout
    return out.split()


def _accounted(env: dict[str, str]) -> dict[str, str]:
    """sacct's job id -> state of every auvctl chunk job (what submitit polls)."""
    out = subprocess.run(["sacct", "-n", "-P", "-X", "--name", "auvctl-chunk", "-o", "JobID,State"], env=env,
                         capture_output=True, text=True, timeout=60).stdout
    return dict(line.split("|")[:2] for line in out.splitlines() if "|" in line)


EVAL = ("eval", "--controller", "iismc", "mlflow.log_figures=false")


def test_chunks_as_slurm_jobs_equal_the_serial_run(slurm, tmp_path):
    """executor=slurm: a job array through sbatch, polled with sacct; the statistics of the
    serial run, seed for seed; the jobs COMPLETED in the accounting."""
    serial = _auvctl(tmp_path / "serial", *EVAL, "--seeds", "20", "sim.duration=5")["runs"][0]
    chunked = _auvctl(tmp_path / "slurm", *EVAL, "--seeds", "20", "sim.duration=5", "eval.chunks=2",
                      "executor=slurm", env=slurm)["runs"][0]
    a, b = serial["controllers"]["iismc"], chunked["controllers"]["iismc"]
    assert a["seeds"] == b["seeds"] and a["channels"] == b["channels"] and a["summary"]["pose_rms"] == \
        b["summary"]["pose_rms"]
    # (submitit reads a job's result as it is written; squeue and the accounting see the job end a
    # moment later, seconds on a loaded machine: ci10 read RUNNING there)
    _wait(lambda: set(_accounted(slurm).values()) == {"COMPLETED"} and not _queue(slurm), 120,
          "the chunk jobs COMPLETED in the accounting")


def test_a_front_on_slurm_chunks_equals_the_front_here(slurm, tmp_path):
    front = ("front", "controller=iismc", "sim.duration=1", "eval.seeds=2", "front.population=4", "n_trials=8",
             "mlflow.log_figures=false")
    here = _auvctl(tmp_path / "here", *front)["runs"][0]["front"]
    there = _auvctl(tmp_path / "there", *front, "eval.chunks=2", "executor=slurm", env=slurm)["runs"][0]["front"]
    assert there["trials"] == here["trials"] and there["front"] == here["front"]


def test_tune_workers_as_slurm_jobs_share_out_exactly_the_trials(slurm, tmp_path):
    """tune --workers 2 executor=slurm: two SLURM jobs on one journal study (the single node's
    file system is the shared one), 5 trials shared out 3 and 2, each a FINISHED child run on
    the mlflow server; nothing RUNNING."""
    pytest.importorskip("submitit", reason="pip install -e '.[slurm]'")
    import mlflow
    import optuna

    from auvctl.app.jobs.studies import open_storage

    started: list[subprocess.Popen] = []
    try:
        server = start_mlflow(tmp_path, started)
        journal = tmp_path / "study.journal"
        run = _auvctl(tmp_path / "tune", "tune", "--workers", "2", "--trials", "5", "--study", "on_slurm",
                      "executor=slurm", f"tune.storage=journal:///{journal}", f"mlflow.tracking_uri={server}",
                      "sim.duration=1", "eval.seeds=1", "mlflow.log_figures=false", env=slurm)["runs"][0]
        study = optuna.load_study(study_name="on_slurm", storage=open_storage(f"journal:///{journal}"))
        assert sorted(t.number for t in study.trials) == list(range(5))
        assert run["tune"]["trials_now"] == 5
        client = mlflow.MlflowClient(server)
        parent = client.get_run(run["run_id"])
        children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{run['run_id']}'")
        assert parent.info.status == "FINISHED" and sorted(c.info.status for c in children) == ["FINISHED"] * 5
        assert {t.user_attrs["run_id"] for t in study.trials} == {c.info.run_id for c in children}
    finally:
        for proc in started:
            stop_group(proc)


def test_a_sweep_of_slurm_jobs_lands_on_the_server_as_the_local_sweep(slurm, tmp_path):
    """executor=slurm: a SLURM job per sweep job, its run on an mlflow server; the numbers of
    the same sweep run here."""
    pytest.importorskip("submitit", reason="pip install -e '.[slurm]'")
    started: list[subprocess.Popen] = []
    try:
        server = start_mlflow(tmp_path, started)
        sweep = ("sweep", "controller=iismc", "controller.lam=2,4,6", "sim.duration=2", "eval.seeds=2",
                 "mlflow.log_figures=false")
        there = _auvctl(tmp_path / "there", *sweep, "executor=slurm", f"mlflow.tracking_uri={server}",
                        env=slurm)
        here = _auvctl(tmp_path / "here", *sweep)

        def by_lam(report: dict) -> dict[str, float]:
            return {next(o for o in r["overrides"] if o.startswith("controller.lam=")):
                    r["controllers"]["iismc"]["summary"]["mean_std_12"] for r in report["runs"]}

        assert by_lam(there) == by_lam(here) and len(by_lam(here)) == 3
        import mlflow

        client = mlflow.MlflowClient(server)
        parent = client.get_run(there["parent_run_id"])
        runs = client.search_runs([parent.info.experiment_id])
        assert parent.info.status == "FINISHED" and {r.info.status for r in runs} == {"FINISHED"}
    finally:
        for proc in started:
            stop_group(proc)
    _wait(lambda: not _queue(slurm), 120, "the queue to empty")  # (see above: squeue lags the result)


def _start(workdir: Path, env: dict[str, str], *args: str) -> subprocess.Popen:
    workdir.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "auvctl", *args], cwd=workdir, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.3)
    return value


def _status(db: Path, run_id: str) -> str:
    import sqlite3

    with sqlite3.connect(db) as con:
        return con.execute("SELECT status FROM runs WHERE run_uuid = ?", (run_id,)).fetchone()[0]


LONG = ("--seeds", "400", "sim.duration=10", "eval.chunks=2", "executor=slurm")  # (~10 s a chunk here)


def test_kill_9_mid_slurm_eval_leaves_a_killed_run_whose_resume_equals_the_eval_whole(slurm, tmp_path):
    """kill -9 of auvctl's group while its chunks run as SLURM jobs: the jobs run on and keep
    their chunks; the next command ends the run KILLED; `eval --resume` runs nothing again and
    gives the statistics of the eval run whole."""
    workdir = tmp_path / "killed"
    auvctl = _start(workdir, slurm, *EVAL, *LONG)
    try:
        _wait(lambda: _queue(slurm).count("RUNNING") == 2, 300, "the two chunk jobs running")
        os.killpg(auvctl.pid, signal.SIGKILL)  # (auvctl and its tracking process: nobody ends the run)
        auvctl.wait(timeout=60)
    finally:
        if auvctl.poll() is None:
            os.killpg(auvctl.pid, signal.SIGKILL)
    (folder,) = (workdir / "runs" / "chunks").iterdir()
    _wait(lambda: not _queue(slurm), 600, "the orphaned jobs to finish")
    assert len(list(folder.glob("chunk-*.npz"))) == 2  # (written by the jobs, after auvctl died)
    db = workdir / "runs" / "mlflow.db"
    assert _status(db, folder.name) == "RUNNING"
    subprocess.run([sys.executable, "-m", "auvctl", "simulate", "sim.duration=0.5", "mlflow.log_figures=false"],
                   cwd=workdir, env=slurm, capture_output=True, timeout=600, check=True)
    assert _status(db, folder.name) == "KILLED"  # (the stale-owner cleanup)
    before = len(_accounted(slurm))
    resumed = _auvctl(workdir, "eval", "--resume", folder.name, env=slurm)["runs"][0]["controllers"]["iismc"]
    assert resumed["chunks_kept"] == 2 and len(_accounted(slurm)) == before  # (no job submitted again)
    whole = _auvctl(tmp_path / "whole", *EVAL, *LONG[:4])["runs"][0]["controllers"]["iismc"]
    assert resumed["seeds"] == whole["seeds"] and resumed["channels"] == whole["channels"]
    assert _status(db, folder.name) == "FINISHED"


def test_scancel_mid_eval_fails_the_run_in_one_line(slurm, tmp_path):
    """`scancel` of the chunk jobs (an admin, a time limit): auvctl's run FAILED with the reason, exit
    1, one line, nothing left RUNNING; its kept chunks stay for a resume."""
    workdir = tmp_path / "cancelled"
    auvctl = _start(workdir, slurm, *EVAL, *LONG)
    try:
        _wait(lambda: _queue(slurm).count("RUNNING") == 2, 300, "the two chunk jobs running")
        subprocess.run(["scancel", "--name", "auvctl-chunk"], env=slurm, check=True, timeout=60)
        _, err = auvctl.communicate(timeout=300)
    finally:
        if auvctl.poll() is None:
            os.killpg(auvctl.pid, signal.SIGKILL)
    assert auvctl.returncode == 1 and "Traceback" not in err, err[-3000:]
    import sqlite3

    with sqlite3.connect(workdir / "runs" / "mlflow.db") as con:
        assert [s for (s,) in con.execute("SELECT status FROM runs")] == ["FAILED"]
    _wait(lambda: not _queue(slurm), 120, "the queue to empty")  # (see above: squeue lags the result)
