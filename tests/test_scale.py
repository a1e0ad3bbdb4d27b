"""Beyond one process, for real: a live `mlflow server` as the shared store, sweeps through a
live local Ray head (executor=ray) and through submitit's local executor
(executor=local_submitit), a job forced to raise. Skipped where Ray or submitit is not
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

from auvctl.processes import alive as pid_alive

HERE = Path(__file__).resolve().parent
pytestmark = pytest.mark.live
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
                               "sim.duration=1", "eval.seeds=1", "executor=ray",
                               f"executor.ray.address={address}", f"mlflow.tracking_uri={server}")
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
                               "eval.seeds=1", "executor=ray",
                               f"executor.ray.address={address}", f"mlflow.tracking_uri={server}")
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
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    env = {**os.environ, "PYTHONPATH": str(HERE / "extensions")}
    jobs = 4
    code, report, err = _sweep(tmp_path / "submitit", env, "controller=iismc", f"controller.lam={_lams(jobs)}",
                               "sim.duration=1", "eval.seeds=1", "executor=local_submitit",
                               f"mlflow.tracking_uri={server}")
    assert code == 0, err[-3000:]
    _check_sweep_on_server(server, report, jobs)
    folder = tmp_path / "submitit" / "runs" / "submitit"  # one job array: its logs stay, its pickles go
    assert len(list(folder.glob("*/*_log.out"))) == jobs and not list(folder.glob("*/*.pkl"))


def test_a_submitit_job_runs_the_composition_auvctl_checked(tmp_path, monkeypatch):
    """Issue 27.3 on submitit's jobs: a job is pickled with the composition auvctl's checks made
    and runs that (it used to be composed again in the job, by Hydra's launcher plugin): a value
    set on the checked node alone (no override says it) reaches the job's run."""
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    import mlflow
    from typer.testing import CliRunner

    from auvctl.app import launch
    from auvctl.app.cli import app

    real = launch.check_jobs

    def marked(*args, **kwargs):
        checked = real(*args, **kwargs)
        for job in checked:
            job.node.mlflow.log_timeseries = False  # (the default, and every override, say true)
        return checked

    monkeypatch.setattr(launch, "check_jobs", marked)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["sweep", "controller=iismc", "controller.lam=3,4", "sim.duration=0.5",
                                      "eval.seeds=1", "executor=local_submitit", "--json"])
    assert result.exit_code == 0, result.output[-3000:]
    report = json.loads(result.stdout)
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path / 'runs' / 'mlflow.db'}")
    for run_id in report["run_ids"]:
        run = client.get_run(run_id)
        assert run.data.params["mlflow.log_timeseries"] == "False"
        assert run.data.params["executor.name"] == "local_submitit"  # (what the sweep was given)


def _ray_job_pids() -> set[int]:
    out = subprocess.run(["pgrep", "-f", "ray::_ray_chunk"], capture_output=True, text=True).stdout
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
                               "eval.seeds=30", "executor=ray",
                               f"executor.ray.address={address}", f"mlflow.tracking_uri={server}")
    killer.join(timeout=10)
    assert killed, "no job was seen running to kill"
    assert code == 0, err[-3000:]
    assert all(r["status"] == "completed" for r in report["runs"])
    parent = client.get_run(report["parent_run_id"])
    children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    statuses = sorted(c.info.status for c in children)
    assert statuses.count("FINISHED") == 2 and set(statuses) <= {"FINISHED", "KILLED"}
    jobs = client.load_table(parent.info.experiment_id, "tables/jobs.json", run_ids=[parent.info.run_id])
    for child in children:
        if child.info.status == "KILLED":
            assert "ended without ending it" in child.data.tags["reason"]
            # the retried job's row names its dead attempt
            assert jobs.loc[jobs["job"] == int(child.data.tags["job"]), "killed_attempts"].item() == child.info.run_id
    assert not client.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


def test_killing_auvctl_mid_submitit_sweep_ends_its_jobs_and_their_runs(tmp_path):
    """kill -9 of auvctl while submitit's local jobs run: the jobs (grandchildren of auvctl,
    through submitit's controller) see it gone, end their runs KILLED and exit; nothing RUNNING."""
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    import mlflow

    workdir = tmp_path / "killed"
    workdir.mkdir()
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "sweep", "controller=iismc", "controller.lam=3,4",
                               "sim.duration=20", "eval.seeds=200", "executor=local_submitit"], cwd=workdir,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        store = workdir / "runs" / "mlflow.db"
        deadline = time.monotonic() + 180
        while True:  # both jobs' runs open (read-only sqlite: MLflow opening a store being created migrates it twice)
            if len(_running_children(store)) == 2:
                break
            assert auvctl.poll() is None and time.monotonic() < deadline, "the jobs' runs never opened"
            time.sleep(0.1)
        jobs = subprocess.run(["pgrep", "-f", f"submitit.core._submit {workdir}"], capture_output=True,
                              text=True).stdout.split()
        assert jobs
        os.kill(auvctl.pid, signal.SIGKILL)
        auvctl.wait()
        deadline = time.monotonic() + 60
        while any(pid_alive(int(pid)) for pid in jobs):
            assert time.monotonic() < deadline, "submitit's jobs outlived auvctl"
            time.sleep(0.5)
    finally:
        try:
            os.killpg(auvctl.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    client = mlflow.MlflowClient(f"sqlite:///{store}")
    runs = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])]
    statuses = {r.info.run_name: r.info.status for r in runs}
    # (a job whose run was already being written when the kill reached it may end FINISHED: a
    # staged run opens at the end of its job; the parent and the other one are KILLED)
    assert statuses.pop("eval sweep lam=3,4") == "KILLED", statuses
    assert "KILLED" in statuses.values() and set(statuses.values()) <= {"KILLED", "FINISHED"}, statuses


def test_a_submitit_job_killed_by_pid_fails_alone_and_the_sweep_waits_for_the_others(tmp_path):
    """kill -9 of one local submitit job mid-sweep (hydra-submitit-launcher, which auvctl used
    before its executors, gave up at the first job without a result): auvctl waits for the
    others, and reports: that child KILLED with why, the rest FINISHED, the parent's jobs table
    naming the failed job, exit 1, stdout one JSON object."""
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    import mlflow

    workdir = tmp_path / "job-killed"
    workdir.mkdir()
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "sweep", "controller=iismc", "controller.lam=3,4,5",
                               "sim.duration=20", "eval.seeds=1000", "executor=local_submitit", "--json"],
                              cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        store = workdir / "runs" / "mlflow.db"
        deadline = time.monotonic() + 180
        while len(_running_children(store)) < 3:  # every job's run open
            assert auvctl.poll() is None and time.monotonic() < deadline, "the jobs' runs never opened"
            time.sleep(0.5)
        first = min(int(pid) for pid in subprocess.run(["pgrep", "-f", f"submitit.core._submit {workdir}"],
                                                         capture_output=True, text=True).stdout.split())
        os.kill(first, signal.SIGKILL)  # (the first job started: the launcher waits on it first)
        out, err = auvctl.communicate(timeout=300)
    finally:
        try:
            os.killpg(auvctl.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert auvctl.returncode == 1 and "Traceback" not in err, err[-3000:]
    report = json.loads(out)
    statuses = [r["status"] for r in report["runs"]]
    assert sorted(statuses) == ["completed", "completed", "failed"], report["runs"]
    failed = statuses.index("failed")
    client = mlflow.MlflowClient(f"sqlite:///{store}")
    parent = client.get_run(report["parent_run_id"])
    children = {r.data.tags["mlflow.runName"]: r for r in client.search_runs(
        [parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")}
    assert sorted(r.info.status for r in children.values()) == ["FINISHED", "FINISHED", "KILLED"]
    killed = next(r for r in children.values() if r.info.status == "KILLED")
    assert killed.data.tags["reason"] == "the job's process (a launcher's worker) was killed"
    jobs = client.load_table(parent.info.experiment_id, "tables/jobs.json", run_ids=[parent.info.run_id])
    assert jobs.loc[jobs["job"] == failed, "status"].item() == "failed"
    assert jobs.loc[jobs["job"] == failed, "run_id"].item() == killed.info.run_id  # (it was null)
    assert f"job {failed}: the job wrote no result" in parent.data.tags["reason"]
    assert not client.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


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


def test_tune_workers_as_ray_tasks_share_one_study(tmp_path, ray_head, server):
    """tune --workers 2 executor=ray: two Ray tasks on one journal study, exactly n_trials
    trials (numbers 0..n-1, none twice), every trial a FINISHED child run on the server."""
    import optuna

    address, env = ray_head
    workdir = tmp_path / "tune-ray"
    workdir.mkdir()
    journal = tmp_path / "optuna.journal"  # (one machine: a shared file system's file on a cluster)
    done = subprocess.run([sys.executable, "-m", "auvctl", "tune", "--workers", "2", "--trials", "4", "--study", "ray",
                           "executor=ray", f"tune.storage=journal:///{journal}", "sim.duration=2",
                           "eval.seeds=2", "mlflow.log_figures=false", f"mlflow.tracking_uri={server}", "--json"],
                          cwd=workdir, env={**env, "RAY_ADDRESS": address}, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    run = json.loads(done.stdout)["runs"][0]
    from optuna.storages.journal import JournalFileBackend

    storage = optuna.storages.JournalStorage(JournalFileBackend(str(journal)))
    study = optuna.load_study(study_name="ray", storage=storage)
    assert sorted(t.number for t in study.trials) == [0, 1, 2, 3]
    assert all(t.state.is_finished() and t.state != optuna.trial.TrialState.FAIL for t in study.trials)
    client = _client(server)
    parent = client.get_run(run["run_id"])
    assert parent.info.status == "FINISHED"
    children = client.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert sorted(c.info.run_name for c in children) == [f"trial {n}" for n in range(4)]
    assert all(c.info.status == "FINISHED" for c in children)
    assert {t.user_attrs["run_id"] for t in study.trials} == {c.info.run_id for c in children}
    assert done.stderr.count("trial ") >= 4  # a progress line per trial, from the driver


def test_tune_workers_on_ray_need_a_tracking_server(tmp_path):
    pytest.importorskip("ray", reason="no Ray (pip install -e '.[ray]')")
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    done = subprocess.run([sys.executable, "-m", "auvctl", "tune", "--workers", "2", "--trials", "2",
                           "executor=ray", "tune.storage=journal:///runs/optuna.journal"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    said = "executor.name='ray': tune's workers on other machines log their trials to a tracking server"
    assert done.returncode == 2 and said in done.stderr, done.stderr
    assert not (tmp_path / "runs" / "mlflow.db").exists()


def _sigterm_once(auvctl: subprocess.Popen, ready, what: str) -> str:
    """SIGTERM to ``auvctl`` once ``ready()`` (within 180 s, else fail with ``what``); its stderr."""
    try:
        deadline = time.monotonic() + 180
        while not ready():
            assert auvctl.poll() is None and time.monotonic() < deadline, what
            time.sleep(0.3)
        auvctl.send_signal(signal.SIGTERM)
        return auvctl.communicate(timeout=120)[1]
    finally:
        if auvctl.poll() is None:
            auvctl.kill()


def test_sigterm_to_auvctl_mid_ray_sweep_ends_the_runs_killed(tmp_path, ray_head, server):
    """ray.init replaces the driver's SIGTERM handler with a sys.exit (the runs then ended FAILED,
    "SystemExit: 15", exit 1); auvctl starts Ray itself and keeps its own: KILLED, exit 130."""
    address, env = ray_head
    client = _client(server)
    before = {r.info.run_id for r in client.search_runs([e.experiment_id for e in client.search_experiments()])}
    workdir = tmp_path / "sigterm"
    workdir.mkdir()
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "sweep", "controller=iismc", "controller.lam=3,4,5",
                               "sim.duration=20", "eval.seeds=3000", "executor=ray",
                               f"executor.ray.address={address}", f"mlflow.tracking_uri={server}"],
                              cwd=workdir, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = _sigterm_once(auvctl, lambda: bool(_ray_job_pids()), "no job started on the cluster")
    assert auvctl.returncode == 130, err[-3000:]
    runs = [r for r in client.search_runs([e.experiment_id for e in client.search_experiments()])
            if r.info.run_id not in before]
    parent = next(r for r in runs if "mlflow.parentRunId" not in r.data.tags)
    assert parent.info.status == "KILLED" and parent.data.tags["reason"] == "interrupted"
    assert not [r.info.run_name for r in runs if r.info.status in ("RUNNING", "FAILED")]


def test_eval_and_front_chunks_as_ray_tasks_equal_one_batched_call(tmp_path, ray_head):
    """executor=ray: an evaluation's seeds, and a front's generations, split into Ray tasks
    on the head RAY_ADDRESS names: the same statistics as one batched call in this process."""
    address, env = ray_head
    workdir = tmp_path / "chunks-ray"
    workdir.mkdir()

    def run(*args: str) -> dict:
        done = subprocess.run([sys.executable, "-m", "auvctl", *args, "mlflow.log_figures=false", "--json"],
                              cwd=workdir, env={**env, "RAY_ADDRESS": address}, capture_output=True, text=True,
                              timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        return json.loads(done.stdout)["runs"][0]

    evaluation = ("eval", "--controller", "iismc", "--seeds", "9", "sim.duration=2")
    plain = run(*evaluation)["controllers"]["iismc"]
    on_ray = run(*evaluation, "eval.chunks=3", "executor=ray")["controllers"]["iismc"]
    assert on_ray["channels"] == plain["channels"] and on_ray["seeds"] == plain["seeds"]
    for key in ("pose_rms", "mean_std_12", "effort", "chattering"):
        assert on_ray["summary"][key] == plain["summary"][key]
    front = ("front", "controller=iismc", "sim.duration=1", "eval.seeds=2", "front.population=4", "n_trials=8")
    alone = run(*front, "front.study=alone")["front"]
    split = run(*front, "front.study=split", "eval.chunks=2", "executor=ray")["front"]
    assert split["trials"] == alone["trials"] and split["front"] == alone["front"]


def test_sigterm_mid_tune_on_ray_fails_the_trials_in_flight(tmp_path, ray_head, server):
    """SIGTERM to auvctl while Ray tasks run trials: the tasks are cancelled, their trials FAILED
    by auvctl (a later tune could not tell: the workers' processes are Ray's, maybe elsewhere),
    the tune run KILLED, no run RUNNING, exit 130."""
    import optuna
    from optuna.storages.journal import JournalFileBackend

    address, env = ray_head
    workdir = tmp_path / "tune-sigterm"
    workdir.mkdir()
    journal = tmp_path / "sigterm.journal"
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "tune", "--workers", "2", "--trials", "20",
                               "--study", "sigterm", "executor=ray", f"tune.storage=journal:///{journal}",
                               "sim.duration=20", "eval.seeds=400", "mlflow.log_figures=false",
                               f"mlflow.tracking_uri={server}"], cwd=workdir, env={**env, "RAY_ADDRESS": address},
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def trials(*states):
        if not journal.is_file():
            return []
        study = optuna.load_study(study_name="sigterm",
                                  storage=optuna.storages.JournalStorage(JournalFileBackend(str(journal))))
        return study.get_trials(deepcopy=False, states=states)

    err = _sigterm_once(auvctl, lambda: len(trials(optuna.trial.TrialState.RUNNING)) >= 2,
                        "the two workers never were in a trial at once")
    assert auvctl.returncode == 130, err[-3000:]
    assert not trials(optuna.trial.TrialState.RUNNING)
    assert len(trials(optuna.trial.TrialState.FAIL)) >= 2
    client = _client(server)
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()],
                              "attributes.status = 'RUNNING'")
    assert not runs, [r.info.run_name for r in runs]
    tune_runs = [r for r in client.search_runs([e.experiment_id for e in client.search_experiments()])
                 if r.data.tags.get("study") == "sigterm" and "mlflow.parentRunId" not in r.data.tags]
    assert [r.info.status for r in tune_runs] == ["KILLED"]


def test_a_password_in_the_tracking_uri_lands_nowhere(server, tmp_path):
    """A password typed in mlflow.tracking_uri was redacted on screen and in params but plain in
    the runs' overrides tags on the server, in Hydra's .hydra/*.yaml and multirun.yaml and in
    result.json: a single run and a multirun on the live server, then every file under the
    folder and every tag, param and name of the runs, none holds it."""
    base = server.rstrip("/")
    secret_uri = base.replace("http://", "http://someone:s3cret@")
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    for args in (("simulate", "sim.duration=0.2"), ("simulate", "-m", "controller.lam=2,3", "sim.duration=0.2")):
        done = subprocess.run([sys.executable, "-m", "auvctl", *args, f"mlflow.tracking_uri={secret_uri}",
                               "mlflow.log_figures=false", "--json"], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        assert "s3cret" not in done.stdout + done.stderr
        report = json.loads(done.stdout)
        for run_id in [r for r in report["run_ids"] if r] + [report.get("parent_run_id")] * bool(
                report.get("parent_run_id")):
            run = _client(base).get_run(run_id)
            stored = json.dumps([run.info.run_name, run.data.tags, run.data.params])
            assert "s3cret" not in stored and ":***@" in stored, stored[:500]
    leaked = [p for p in tmp_path.rglob("*") if p.is_file() and b"s3cret" in p.read_bytes()]
    assert leaked == []
    assert list(tmp_path.rglob(".hydra/overrides.yaml")) and list(tmp_path.rglob("multirun.yaml"))
