"""The auvctl command line: options and overrides, JSON, MLflow runs, multirun, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from store import all_runs, client

SHORT = "sim.duration=1"
QUICK = (SHORT, "mlflow.log_figures=false")  # where no figure is checked: drawing is most of a short run




def parse(result, check: bool = True) -> dict:
    if check:
        assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_simulate_json_and_what_the_run_logs(cli, workdir):
    report = parse(cli("simulate", "--controller", "smc", SHORT, "--json"))
    assert report["command"] == "simulate" and report["status"] == "completed" and report["reason"] == ""
    (run,) = report["runs"]
    stats = run["controllers"]["smc"]["channels"]
    assert set(stats) == {"x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"}
    assert set(stats["x"]) == {"std", "min", "max", "rmse", "iae", "max_abs"}
    logged = client(workdir).get_run(run["run_id"])
    assert logged.info.status == "FINISHED"
    assert logged.data.params["vehicle.mass"] == "10.0"
    assert logged.data.params["controller.name"] == "smc"
    assert logged.data.tags["command"] == "simulate" and logged.data.tags["controller"] == "smc"
    assert logged.data.tags["status"] == "completed" and "git_commit" in logged.data.tags
    assert logged.data.metrics["x.std"] == pytest.approx(stats["x"]["std"])
    for key in ("effort", "chattering", "wall_time_s", "steps_per_s", "pose_rms"):
        assert key in logged.data.metrics
    artifacts = {a.path for a in client(workdir).list_artifacts(run["run_id"])}
    assert {"config.yaml", "tables", "timeseries"} <= artifacts
    # one law's figures at the root: MLflow's compare-runs view shows only root files
    figures = {a for a in artifacts if a.endswith(".png")}
    assert figures == {"trajectory_3d.png", "pose_tracking.png", "velocity_tracking.png", "tracking_errors.png",
                       "thruster_commands.png"}


def test_eval_reports_mean_and_spread_over_seeds(cli):
    report = parse(cli("eval", "--controller", "iismc", "--seeds", "3", *QUICK, "--json"))
    result = report["runs"][0]["controllers"]["iismc"]
    assert result["seeds"] == [0, 1, 2]
    x_std = result["channels"]["x"]["std"]
    assert set(x_std) == {"mean", "spread"} and x_std["spread"] > 0  # the noise differs between seeds


def test_compare_has_a_child_per_controller_and_table4(cli, workdir):
    report = parse(cli("compare", "--seeds", "2", SHORT, "--json"))
    run = report["runs"][0]
    assert list(run["controllers"]) == ["smc", "iismc", "diismc"]  # DIISMC: the shipped policy
    assert run["table4"]["x"]["smc.paper_std"] == pytest.approx(0.043)
    assert run["table4"]["x"]["diismc.paper_std"] == pytest.approx(0.027)
    assert run["paper_headline_pct"] == pytest.approx(18.8, abs=0.05)
    assert "iismc.improvement_pct" in run["improvement"]["x"] and "diismc.improvement_pct" in run["improvement"]["x"]
    assert set(run["pairs"]) == {"iismc vs smc", "diismc vs smc", "diismc vs iismc"}
    children = [r for r in all_runs(workdir) if r.data.tags.get("mlflow.parentRunId") == run["run_id"]]
    assert sorted(r.data.tags["controller"] for r in children) == ["diismc", "iismc", "smc"]
    artifacts = {a.path for a in client(workdir).list_artifacts(run["run_id"], "tables")}
    assert {"tables/table4.csv", "tables/table4.json", "tables/pairs.csv"} <= artifacts
    figures = {a.path for a in client(workdir).list_artifacts(run["run_id"], "figures")}
    assert "figures/gain_schedule.png" in figures  # the parameters DIISMC's policy chose
    for child in children:  # its own, so MLflow's compare-runs view of the children finds them
        own = [a.path for a in client(workdir).list_artifacts(child.info.run_id) if a.path.endswith(".png")]
        assert own == ["tracking_errors.png"]  # at the root: see test_simulate_json_and_what_the_run_logs


def test_multirun_two_jobs_are_two_children_of_one_parent(cli, workdir):
    report = parse(cli("simulate", "-m", "controller.lam=5,10", *QUICK, "--json"))
    assert len(report["runs"]) == 2 and report["parent_run_id"]
    assert [r["overrides"][0] for r in report["runs"]] == ["controller.lam=5", "controller.lam=10"]
    for r in report["runs"]:
        logged = client(workdir).get_run(r["run_id"])
        assert logged.data.tags["mlflow.parentRunId"] == report["parent_run_id"]
        assert logged.info.status == "FINISHED"
    assert client(workdir).get_run(report["parent_run_id"]).info.status == "FINISHED"


def test_diverged_run_is_failed_with_its_reason(cli, workdir):
    report = parse(cli("simulate", "experiment=unknown_disturbance", "--json"))
    assert report["status"] == "diverged" and "pitch limit" in report["reason"]
    logged = client(workdir).get_run(report["runs"][0]["run_id"])
    assert logged.info.status == "FAILED"
    assert "pitch limit" in logged.data.tags["reason"]


BAD = [
    (["simulate", "controller.lam=-1"], "controller.lam=-1: must be > 0"),
    (["simulate", "controller=pid"], "available: diismc, iismc, smc"),
    (["simulate", "vehicle.masss=3"], "vehicle.masss"),
    (["simulate", "vehicle.mass=heavy"], "vehicle.mass"),
    (["simulate", "controller.switching=foo"], "expected one of [sign, sat, tanh]"),
    (["simulate", "controller.lam=1,2"], "needs --multirun"),
    (["simulate", "-m", "controller.lam=1,-2"], "controller.lam=-2: must be > 0"),
    (["eval", "--controller", "smc", "controller=iismc"], "given twice"),
    (["eval", "eval.seeds=0"], "eval.seeds=0"),
    (["compare", "baseline=pid"], "baseline"),
    (["simulate", "sim.dt=0.5"], "sim.dt=0.5: must be in (0, 0.1]"),
    (["simulate", "--bogus"], "--bogus: no such option"),
    (["simulate", "-m", "--bogus"], "--bogus: no such option"),
    (["simulate", "+newkey=1"], "newkey is not a key of the config"),
    (["compare", "+controllers.foo.lam=1"], "controllers.foo.lam is not a key"),
    (["simulate", "hydra.run.dir=/tmp/x"], "is set by auvctl"),
    (["simulate", "-m", "controller=glob(*)"], "only choice"),
    (["simulate", "controller=pid", "--cfg", "job"], "available: diismc, iismc, smc"),
    (["simulate", "--resolve"], "--resolve: goes with --cfg"),  # (a run of its own ignored it)
    (["simulate", "-m", "controller.lam=1,2", "-p", "controller"], "-p: goes with --cfg"),
    (["eval", "eval.seeds=true"], "eval.seeds=True"),
    (["config", "show", "--bogus"], "--bogus: no such option"),
    (["eval", "--controller", "diismc", "policy=/no/such/policy.npz"], "controller.policy='/no/such/policy.npz'"),
    (["eval", "--controller", "diismc", "policy=runs:/0123/policy"], "cannot fetch runs:/0123/policy"),
    (["compare", f"controllers.diismc.policy={Path(__file__).resolve()}"], "is not a policy file"),  # a file, not one
    (["simulate", "--controller", "diismc", "sim.dt=0.02"], "trained at dt = 0.01 s"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_exits_2_with_one_message_and_no_run(cli, workdir, args, message):
    before = len(all_runs(workdir))
    result = cli(*args)
    assert result.exit_code == 2
    assert message in result.stderr
    assert "Traceback" not in result.output
    assert len(result.stderr.strip().splitlines()) == 1
    assert len(all_runs(workdir)) == before


def test_debug_shows_the_traceback(cli):
    result = cli("simulate", "controller.lam=-1", "--debug")
    assert result.exit_code == 2 and "Traceback" in result.stderr


def test_unreachable_tracking_server_fails_fast(cli, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:9")
    t0 = time.monotonic()
    result = cli("simulate", SHORT)
    assert result.exit_code == 2
    assert "unreachable" in result.stderr
    assert time.monotonic() - t0 < 10.0


def test_config_show(cli):
    result = cli("config", "show", "controller=smc", "controller.lam=7")
    assert result.exit_code == 0
    assert "lam: 7" in result.stdout and "name: smc" in result.stdout
    assert "compensation: feedforward" in result.stdout
    bad = cli("config", "show", "controller.nope=1")
    assert bad.exit_code == 2 and "controller.nope" in bad.stderr
    compare = cli("config", "show", "--command", "compare", "experiment=unknown_disturbance")
    assert compare.exit_code == 0 and "compensation: none" in compare.stdout


def test_readable_tables_without_json(cli):
    result = cli("compare", "--seeds", "1", *QUICK)
    assert result.exit_code == 0
    assert "Table 4" in result.stdout and "paper" in result.stdout and "auvctl ui" in result.stdout


def run_cli(*args: str, cwd: Path, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    return subprocess.run([sys.executable, "-m", "auvctl", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kwargs)


def test_help_imports_no_heavy_module(tmp_path):
    code = ("import sys\nfrom auvctl.app.cli import app\ntry:\n    app(['--help'], prog_name='auvctl')\n"
            "except SystemExit:\n    pass\n"
            "heavy = ('mlflow', 'torch', 'pandas', 'numba', 'hydra', 'numpy', 'omegaconf')\n"
            "print('HEAVY', [m for m in heavy if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    assert "HEAVY []" in out.stdout
    assert "simulate" in out.stdout and "compare" in out.stdout


def test_entry_point_as_subprocess(workdir):
    """The console entry point itself (the other tests of make test drive the app in process): a
    run, and bad input as one line on stderr, exit 2, no traceback."""
    done = run_cli("simulate", "--controller", "iismc", "sim.duration=0.5", "--json", cwd=workdir)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "completed"
    bad = run_cli("simulate", "controller.lam=-2", cwd=workdir)
    lines = [line for line in (bad.stderr + bad.stdout).splitlines() if line.strip()]
    assert bad.returncode == 2 and len(lines) == 1 and "controller.lam=-2: must be > 0" in lines[0], lines


@pytest.mark.parametrize("args, said", [
    (("simulate", "contoller.lam=2"), "contoller.lam=2: unknown key"),  # the names check, before the command
    (("eval", "controller.lam=-2"), "controller.lam=-2: must be > 0"),  # the config's checks
    (("sweep", "--command", "train"), "--command='train': must be one of"),  # the command's own option
    (("simulate", "controller.lam=${oc.select:x,}"), "controller.lam='': must be a number"),  # (OmegaConf warned too)
])
def test_a_refusal_with_json_is_one_object_on_stdout(tmp_path, args, said):
    """With --json a refusal printed nothing on stdout (`auvctl ... --json | jq` read nothing):
    now the one line on stderr, and on stdout an object with status "refused" and the same reason."""
    bad = run_cli(*args, "--json", cwd=tmp_path)
    answer = json.loads(bad.stdout)
    assert bad.returncode == 2 and answer["status"] == "refused" and answer["reason"].startswith(said), bad
    assert answer["command"] == args[0] and bad.stderr.strip() == f"error: {answer['reason']}", bad.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(("sig", "command"), [
    (signal.SIGINT, ["eval", "-m", "controller=smc,iismc", "eval.seeds=20000"]),  # Hydra's jobs
    (signal.SIGTERM, ["eval", "-m", "controller=smc,iismc", "eval.seeds=20000"]),
    (signal.SIGINT, ["sweep", "controller=iismc", "controller.lam=2,5", "eval.seeds=20000"]),  # one batch
])
@pytest.mark.live
def test_interrupt_leaves_no_run_running(workdir, sig, command):
    """Ctrl-C or kill in the middle of a multirun: the parent (created before the jobs) ends KILLED."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    before = {r.info.run_id for r in all_runs(workdir)}
    # SIGINT at its default: a shell starts background jobs with it ignored, and Python then
    # keeps ignoring it (as it should), which would make this test depend on how it was started.
    proc = subprocess.Popen([sys.executable, "-m", "auvctl", *command], cwd=workdir, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        new = []
        while time.monotonic() < deadline and not new:
            time.sleep(0.5)
            new = [r for r in all_runs(workdir) if r.info.run_id not in before]
        assert new, "the parent run never started"
        time.sleep(1.0)  # inside the first job's simulation
        proc.send_signal(sig)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, proc.stderr.read()
    assert "Traceback" not in proc.stderr.read()
    created = [r for r in all_runs(workdir) if r.info.run_id not in before]
    assert {r.info.status for r in created} == {"KILLED"}
    assert not [r for r in all_runs(workdir) if r.info.status == "RUNNING"]


def test_ui_serves_the_local_store_on_localhost(cli, monkeypatch):
    """(tests/test_ui.py runs it for real, in a browser.)"""
    import auvctl.app.browse

    calls = []

    class Server:  # a server that has exited at once, in a group that is gone
        pid = 2**22 + 12345

        def __init__(self, argv, env):
            calls.append((argv, env))

        def wait(self):
            return 0

        def poll(self):
            return 0

    monkeypatch.setattr(auvctl.app.browse, "start_server", Server)
    result = cli("ui", "--port", "5055", "--no-open")
    assert result.exit_code == 0
    ((argv, env),) = calls
    assert argv[1:4] == ["-m", "mlflow", "server"]
    assert argv[argv.index("--backend-store-uri") + 1] == "sqlite:///runs/mlflow.db"
    assert argv[argv.index("--host") + 1] == "127.0.0.1" and argv[argv.index("--port") + 1] == "5055"
    assert argv[argv.index("--workers") + 1] == "1" and env["MLFLOW_SERVER_ENABLE_JOB_EXECUTION"] == "false"
    from auvctl.tracking.store import experiment_id_in, runs_page

    experiment = experiment_id_in("sqlite:///runs/mlflow.db", "auvctl")  # (earlier tests may have made it)
    said = (f"/{runs_page(experiment)}  (the auvctl experiment's runs" if experiment
            else "/  (no auvctl runs yet")
    assert f"http://127.0.0.1:5055{said}" in result.stderr
    assert "Creating initial MLflow database tables" not in result.stderr


def test_ui_on_a_busy_port_or_a_foreign_host_is_one_line_before_any_server(cli, monkeypatch):
    import socket

    import auvctl.app.browse

    monkeypatch.setattr(auvctl.app.browse, "start_server", lambda *a: pytest.fail("a server was started"))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = cli("ui", "--port", str(port), "--no-open")
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"error: --port={port}: already in use on 127.0.0.1 (another server listens "
                                     "there); choose another --port")
    for host, said in (("999.1.1.1", "error: --host=999.1.1.1: not an address or host name"),
                       ("192.0.2.1", "error: --host=192.0.2.1: cannot listen there")):  # (TEST-NET-1: not ours)
        result = cli("ui", "--host", host, "--no-open")
        assert result.exit_code == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert result.stderr.startswith(said), result.stderr


def test_the_ui_servers_log_is_relayed_less_the_assistants_records():
    """Record by record: a traceback belongs to the record it follows; a record that names the
    MLflow Assistant, auvctl ui's own /health polling, or MLflow's start-up notes is left out;
    the rest in order."""
    import io
    import threading

    from auvctl.app.browse import relay_server_log

    log = (b"Registry store URI not provided. Using backend store URI.\n"
           b"[MLflow] Security middleware enabled with default settings (localhost-only). To allow ...\n"
           b"/x/mlflow/server/fastapi_app.py:24: StarletteDeprecationWarning: starlette.middleware.wsgi is deprecated\n"
           b"  from starlette.middleware.wsgi import WSGIResponder, build_environ\n"
           b"2026/12/22 08:00:00 INFO:     Started server process [1]\n"
           b"2026/12/22 08:00:01 INFO:     127.0.0.1:1 - \"GET /health HTTP/1.1\" 200 OK\n"
           b"2026/12/22 08:00:02 ERROR mlflow.server: Exception in the request\n"
           b"Traceback (most recent call last):\n"
           b'  File "/x/mlflow/server/assistant/api.py", line 3, in stream\n'
           b"    raise RuntimeError\n"
           b"RuntimeError: no provider\n"
           b"2026/12/22 08:00:03 INFO:     127.0.0.1:2 - \"GET /ajax-api/3.0/mlflow/assistant/config HTTP/1.1\" 200\n"
           b"WARNING:root:a warning of the server's own\n"
           b"Traceback (most recent call last):\n"
           b"ValueError: kept\n")
    read, write = os.pipe()
    out = io.BytesIO()
    relay = threading.Thread(target=relay_server_log, args=(read, out))
    relay.start()
    for i in range(0, len(log), 7):  # in pieces, cut mid-line
        os.write(write, log[i:i + 7])
    os.close(write)
    relay.join(timeout=10)
    os.close(read)
    assert out.getvalue() == (b"2026/12/22 08:00:00 INFO:     Started server process [1]\n"
                              b"WARNING:root:a warning of the server's own\n"
                              b"Traceback (most recent call last):\nValueError: kept\n")


@pytest.mark.live
def test_local_jobs_run_in_parallel_processes(cli, workdir):
    report = parse(cli("simulate", "-m", "controller=smc,iismc", *QUICK, "executor.jobs=2", "--json"))
    assert [r["status"] for r in report["runs"]] == ["completed", "completed"]
    for r in report["runs"]:
        assert client(workdir).get_run(r["run_id"]).data.tags["mlflow.parentRunId"] == report["parent_run_id"]


@pytest.mark.live
def test_four_parallel_jobs_on_a_brand_new_store_and_the_pipe_closes_with_auvctl(tmp_path):
    """executor.jobs=2 (joblib's workers), 4 jobs, no store yet: 4 of 4 child runs. auvctl's stdout is a
    pipe here: it must reach EOF when auvctl exits, not when joblib's idle workers (which
    inherit it) time out 300 s later."""
    t0 = time.monotonic()
    done = run_cli("simulate", "-m", "controller.lam=2,4,6,8", *QUICK, "executor.jobs=2", "--json", cwd=tmp_path,
                   timeout=280)
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - t0 < 150
    assert "leaked" not in done.stderr  # joblib's shared-memory folders removed at exit
    report = json.loads(done.stdout)
    assert [r["status"] for r in report["runs"]] == ["completed"] * 4
    store = client(tmp_path)
    children = store.search_runs([store.get_run(report["parent_run_id"]).info.experiment_id],
                                 f"tags.mlflow.parentRunId = '{report['parent_run_id']}'")
    assert sorted(r.info.run_id for r in children) == sorted(report["run_ids"])
    assert all(r.info.status == "FINISHED" for r in children)


def test_diverged_compare_parent_is_failed(cli, workdir):
    report = parse(cli("compare", "--seeds", "1", "experiment=unknown_disturbance", "--json"))
    assert report["status"] == "diverged"
    assert client(workdir).get_run(report["runs"][0]["run_id"]).info.status == "FAILED"


def test_an_interrupt_that_surfaces_as_another_exception_is_still_an_interrupt(cli, workdir, monkeypatch):
    """Ctrl-C inside OmegaConf can come out as an AttributeError: the run still ends KILLED, exit 130."""
    import signal

    import auvctl.app.jobs.evaluate

    def interrupted_mid_write(record, run):
        interrupt = signal.getsignal(signal.SIGTERM).args[0]  # the flag the command's signal handler sets
        monkeypatch.setattr(interrupt, "requested", True)  # what it records on Ctrl-C
        raise AttributeError("'NoneType' object has no attribute '_invalidate_flags_cache'")

    monkeypatch.setattr(auvctl.app.jobs.evaluate.RunRecord, "write", interrupted_mid_write)
    before = {r.info.run_id for r in all_runs(workdir)}
    result = cli("simulate", SHORT)
    assert result.exit_code == 130 and "interrupted" in result.stderr
    (run,) = [r for r in all_runs(workdir) if r.info.run_id not in before]
    assert (run.info.status, run.data.tags["reason"]) == ("KILLED", "interrupted")


@pytest.mark.parametrize("command", ["simulate", "eval", "compare"])
def test_a_run_of_its_own_is_composed_once_and_runs_what_the_checks_passed(cli, workdir, monkeypatch, command):
    """Issue 27.3: a job was composed by the checks, then again by hydra.main (with sys.argv
    swapped and Hydra's private Hydra.get_mode patched), and validated twice. Now one
    composition: the DictConfig the checks validated is the one the job gets, and no hydra.main."""
    import hydra

    import auvctl.compose
    from auvctl.app import launch, registry

    composed, checked, ran = [], [], []
    real_compose, real_check, real_run_job = auvctl.compose.compose_raw, launch.check_jobs, registry.run_job

    def counting(*args, **kwargs):
        node = real_compose(*args, **kwargs)
        composed.append(node)
        return node

    def checking(*args, **kwargs):
        checked.extend(real_check(*args, **kwargs))
        return checked

    def recording(session, cfg_node, overrides):
        ran.append(cfg_node)
        return real_run_job(session, cfg_node, overrides)

    monkeypatch.setattr(auvctl.compose, "compose_raw", counting)
    monkeypatch.setattr(launch, "check_jobs", checking)
    monkeypatch.setattr(registry, "run_job", recording)
    monkeypatch.setattr(hydra, "main", lambda *a, **k: pytest.fail("hydra.main ran a run of its own"))
    report = parse(cli(command, SHORT, "eval.seeds=1", "mlflow.log_figures=false", "--json"))
    assert report["status"] == "completed" and len(composed) == 1, len(composed)
    assert len(ran) == 1 and ran[0] is checked[0].node and checked[0].whole is composed[0]
    hydra_files = Path(report["runs"][0]["output_dir"]) / ".hydra"
    assert sorted(p.name for p in hydra_files.iterdir()) == ["config.yaml", "hydra.yaml", "overrides.yaml"]
    assert "sim.duration=" in (hydra_files / "overrides.yaml").read_text()


def test_a_multirun_on_hydras_basic_launcher_runs_the_checked_compositions(cli, workdir, monkeypatch):
    """Issue 27.3: a multirun composed each job for its checks, then Hydra composed the sweep and
    each job again (8 compositions for 2 jobs). On the basic launcher (the jobs here, one after the
    other) auvctl now runs the checked compositions itself: one per job, no hydra.main, and the
    folders Hydra's launcher makes (sweep_dir/<job>/.hydra, multirun.yaml)."""
    import hydra
    from omegaconf import OmegaConf

    import auvctl.compose
    from auvctl.app import launch, registry

    composed, checked, ran = [], [], []
    real_compose, real_check, real_run_job = auvctl.compose.compose_raw, launch.check_jobs, registry.run_job
    monkeypatch.setattr(auvctl.compose, "compose_raw", lambda *a, **k: composed.append(real_compose(*a, **k))
                        or composed[-1])
    monkeypatch.setattr(launch, "check_jobs", lambda *a, **k: checked.extend(real_check(*a, **k)) or checked)
    monkeypatch.setattr(registry, "run_job", lambda session, node, overrides: ran.append(node)
                        or real_run_job(session, node, overrides))
    monkeypatch.setattr(hydra, "main", lambda *a, **k: pytest.fail("hydra.main ran a basic multirun"))
    report = parse(cli("eval", "-m", "controller=smc,iismc", "eval.seeds=1", *QUICK, "--json"))
    assert report["status"] == "completed" and len(composed) == 2 and ran == [job.node for job in checked]
    assert [r["overrides"][0] for r in report["runs"]] == ["controller=smc", "controller=iismc"]
    sweep_dir = Path(report["runs"][0]["output_dir"]).parent
    assert [Path(r["output_dir"]) for r in report["runs"]] == [sweep_dir / "0", sweep_dir / "1"]
    env = OmegaConf.load(sweep_dir / "multirun.yaml").hydra.job.env_set
    assert env.AUVCTL_PARENT_RUN_ID == report["parent_run_id"] and env.AUVCTL_SWEPT == "controller"
    assert OmegaConf.load(sweep_dir / "1" / ".hydra" / "hydra.yaml").hydra.job.num == 1
    children = [client(workdir).get_run(r) for r in report["run_ids"]]
    assert {c.data.tags["mlflow.parentRunId"] for c in children} == {report["parent_run_id"]}
    assert [c.data.tags["job"] for c in children] == ["0", "1"]
    assert "AUVCTL_PARENT_RUN_ID" not in os.environ  # (set for each job only)


@pytest.mark.parametrize("args", [(), ("-m", "controller.lam=2,3")])
def test_a_presets_env_set_is_set_for_the_job_and_written_as_typed(cli_in, tmp_path, monkeypatch, args):
    """A review: auvctl's own launching wrote hydra.job.env_set resolved (an ${oc.env:TOKEN} as the
    token, in hydra.yaml and multirun.yaml) and re-rooted multirun.yaml's hydra node (an env_set
    that reads ${mlflow.experiment} failed every multirun). Written as typed; set for the job."""
    from auvctl.app.jobs import evaluate

    monkeypatch.setenv("AUVCTL_TEST_TOKEN", "tok123")
    (tmp_path / "runs" / "conf" / "experiment").mkdir(parents=True)
    (tmp_path / "runs" / "conf" / "experiment" / "with_env.yaml").write_text(
        "# @package _global_\nhydra:\n  job:\n    env_set:\n      MY_TOKEN: ${oc.env:AUVCTL_TEST_TOKEN}\n"
        "      MY_EXPERIMENT: ${mlflow.experiment}\n")
    seen = []
    real = evaluate.single_controller_job
    monkeypatch.setattr(evaluate, "single_controller_job", lambda session, node, overrides: seen.append(
        (os.environ.get("MY_TOKEN"), os.environ.get("MY_EXPERIMENT"))) or real(session, node, overrides))
    done = cli_in(tmp_path, "simulate", "experiment=with_env", *args, *QUICK, "--json")
    assert done.exit_code == 0, done.output[-2000:]
    assert set(seen) == {("tok123", "auvctl")} and os.environ.get("MY_TOKEN") is None
    written = [p for p in (tmp_path / "runs").rglob("*.yaml") if "MY_TOKEN" in p.read_text()]
    assert written and not [p for p in written if "tok123" in p.read_text()]


def test_a_sweep_past_the_kept_compositions_composes_its_jobs_again_when_they_run(cli, workdir, monkeypatch):
    """Past KEPT_COMPOSITIONS jobs only job 0's composition is kept (memory); the others are
    composed again as they run, to the same results."""
    from auvctl.app import checks

    monkeypatch.setattr(checks, "KEPT_COMPOSITIONS", 1)
    kept = parse(cli("eval", "-m", "controller=smc,iismc", "eval.seeds=1", *QUICK, "--json"))
    assert [r["status"] for r in kept["runs"]] == ["completed", "completed"]
    monkeypatch.setattr(checks, "KEPT_COMPOSITIONS", 256)
    again = parse(cli("eval", "-m", "controller=smc,iismc", "eval.seeds=1", *QUICK, "--json"))
    def numbers(report):
        return [{law: c["channels"] for law, c in r["controllers"].items()} for r in report["runs"]]

    assert numbers(kept) == numbers(again)


def test_no_module_patches_hydras_private_parts_or_swaps_sys_argv():
    """The app layer uses Hydra's public seams only (the Compose API, its config store and
    override parser): no private part patched, no hydra.main (which reads sys.argv), no
    sys.argv swapped for it, no launcher plugin (each executor runs the checked compositions)."""
    import re

    import auvctl

    sources = {p.name: p.read_text() for p in Path(auvctl.__file__).parent.rglob("*.py")}
    assert not [n for n, s in sources.items() if "hydra._internal" in s or "get_mode" in s]
    assert not [n for n, s in sources.items() if re.search(r"sys\.argv\s*=|hydra\.main\(|hydra_plugins\.", s)]


@pytest.mark.parametrize(("flags", "shown"), [
    (["--cfg", "job"], "executor:\n  name: local\n  jobs: 1"),
    (["-c", "job", "-p", "controller.name"], "iismc"),
    (["--cfg", "job", "--package", "eval"], "# @package eval\nseeds: 10"),
    (["--cfg", "hydra"], "hydra:\n  run:"),
    (["--cfg", "all", "-p", "hydra.runtime.choices.executor"], "local"),
    (["--info", "defaults"], "  executor: local"),
    (["--info"], "Config search path"),
])
def test_hydras_inspection_flags_show_the_checked_composition(cli, workdir, flags, shown):
    """--cfg (job, hydra, all; --package, --resolve) and --info, answered by auvctl from the
    composition its checks made: the same YAML as Hydra's, no run, no folder."""
    before = sorted((workdir / "runs").rglob("*"))
    result = cli("eval", "controller=iismc", *flags)
    assert result.exit_code == 0 and shown in result.stdout, result.output
    assert sorted((workdir / "runs").rglob("*")) == before


@pytest.mark.parametrize(("flags", "said"), [
    (["--cfg"], "--cfg: must be followed by one of job, hydra, all"),
    (["--cfg", "jobs"], "--cfg jobs: must be followed by one of job, hydra, all"),
    (["--cfg", "job", "-p"], "-p: needs a value"),
    (["--cfg", "job", "--info"], "--cfg and --info: only one of them"),
    (["--info", "plugin"], "--info plugin: must be one of all, config, defaults, searchpath, plugins"),
    (["--cfg", "job", "-p", "nothing.here"], "--package nothing.here: not found in the config"),
])
def test_bad_inspection_flags_are_refused_in_one_line(cli, flags, said):
    result = cli("eval", *flags)
    assert result.exit_code == 2 and said in result.stderr and len(result.stderr.strip().splitlines()) == 1, \
        result.output


def test_cfg_hydra_is_hydras_node_without_its_help_texts(cli):
    shown = cli("eval", "--cfg", "hydra").stdout
    assert shown.startswith("hydra:\n") and "\n  help:" not in shown and "\n  hydra_help:" not in shown
    assert "\n  runtime:" in shown and "\n  job:" in shown


def test_a_multiruns_jobs_all_run_on_one_executor(cli, workdir):
    """Sweeping the executor would run every job where job 0 says: refused, naming the field."""
    before = sorted((workdir / "runs").rglob("*"))
    for sweep, said in ((["executor=local,local_submitit"], "executor.name='local in job 0, local_submitit in job 1'"),
                        (["executor.jobs=1,2"], "executor.jobs='1 in job 0, 2 in job 1'")):
        result = cli("sweep", "controller.lam=2", *sweep, SHORT)
        assert result.exit_code == 2 and said in result.stderr and "must be the same in every job" in result.stderr
    assert sorted((workdir / "runs").rglob("*")) == before


def test_inspection_redacts_a_password_and_resolves_on_request(cli):
    shown = cli("eval", "mlflow.tracking_uri=http://user:secret@127.0.0.1:1", "--cfg", "job", "-p", "mlflow").stdout
    assert "secret" not in shown and "user:***@" in shown
    typed = ("eval", "eval.transient_s=${sim.duration}", "--cfg", "job", "-p", "eval")
    assert "transient_s: ${sim.duration}" in cli(*typed).stdout
    assert "transient_s: 20.0" in cli(*typed, "--resolve").stdout


# --- sweep -------------------------------------------------------------------------------


def test_sweep_ranks_the_jobs_and_names_the_best(cli, workdir):
    report = parse(cli("sweep", "controller=iismc", "controller.lam=2,10", "eval.seeds=2", *QUICK, "--json"))
    sweep = report["sweep"]
    assert (sweep["objective"], sweep["direction"]) == ("mean_std_12", "minimize")
    values = [r["controllers"]["iismc"]["summary"]["mean_std_12"] for r in report["runs"]]
    best = int(np.argmin(values))
    assert [j["objective"] for j in sweep["jobs"]] == pytest.approx(values)
    assert (sweep["best_job"], sweep["best_run_id"]) == (best, report["runs"][best]["run_id"])
    assert [j["varied"] for j in sweep["jobs"]] == [["controller.lam=2"], ["controller.lam=10"]]
    parent = client(workdir).get_run(report["parent_run_id"])
    assert parent.data.tags["best_run_id"] == report["runs"][best]["run_id"]
    assert parent.data.tags["best_overrides"].split()[1] == f"controller.lam={(2, 10)[best]}"
    assert parent.data.metrics["best.mean_std_12"] == pytest.approx(min(values))
    table = client(workdir).load_table(parent.info.experiment_id, "tables/jobs.json", run_ids=[parent.info.run_id])
    # (no dots: tests/test_ui.py; the UI's copy: 4 significant digits, the objective beside the job)
    assert list(table.columns[:3]) == ["job", "objective mean_std_12", "status"]
    assert list(table["objective mean_std_12"]) == pytest.approx([float(f"{v:.4g}") for v in values], rel=1e-12)
    for job, r in enumerate(report["runs"]):
        tags = client(workdir).get_run(r["run_id"]).data.tags
        assert (tags["mlflow.parentRunId"], tags["job"]) == (parent.info.run_id, str(job))  # (which job a run was)
    assert "AUVCTL_JOB" not in os.environ  # (the jobs ran in this process: each set it for itself only)


def test_a_failed_jobs_row_names_the_run_it_left_and_a_retried_job_its_dead_attempts(tmp_path):
    """A job that wrote no result (scancel, its node lost) is reported with the KILLED run it left
    (it was run_id null); a job Ray ran again lists the dead attempt's run; the failed job's
    overrides are its own, as Hydra shows them (not hydra.run.dir=a)."""
    from auvctl.app.launch import _collect_results

    (tmp_path / "0").mkdir()
    (tmp_path / "0" / "result.json").write_text(json.dumps({"job": 0, "overrides": ["controller.lam=3"],
                                                            "status": "completed", "run_id": "r2"}))
    jobs = [["controller.lam=3", "executor=slurm"],
            ["controller.lam=4", "executor=slurm", "+hydra.job.x=1", "~hydra.y", "hydra.run.dir=a"]]
    runs = [("r3", "1", "KILLED"), ("r2", "0", "FINISHED"), ("r9", None, "KILLED"), ("r1", "0", "KILLED")]
    done, failed = _collect_results(tmp_path, jobs, runs)
    assert (done["run_id"], done["killed_attempts"]) == ("r2", ["r1"])
    assert (failed["status"], failed["run_id"], failed["overrides"]) == ("failed", "r3",
                                                                         ["controller.lam=4", "executor=slurm"])
    assert "killed_attempts" not in failed
    done, failed = _collect_results(tmp_path, jobs)  # the store could not be read: no run named
    assert failed["run_id"] is None and "killed_attempts" not in done


def test_sweep_of_compares_by_a_named_controller_and_can_maximize(cli):
    report = parse(cli("sweep", "--command", "compare", "--of", "smc", "--objective", "chattering", "--maximize",
                       "controllers.smc.lam=2,10", "eval.seeds=1", *QUICK, "--json"))
    values = [r["controllers"]["smc"]["summary"]["chattering"] for r in report["runs"]]
    assert report["sweep"]["best_job"] == int(np.argmax(values))
    assert all(j["controller"] == "smc" for j in report["sweep"]["jobs"])


@pytest.mark.live
def test_sweep_jobs_option_runs_in_parallel_workers(cli, workdir):
    report = parse(cli("sweep", "--command", "simulate", "--jobs", "2", "controller.lam=3,6", *QUICK, "--json"))
    assert [r["status"] for r in report["runs"]] == ["completed", "completed"]
    launched = client(workdir).get_run(report["parent_run_id"]).data.tags["overrides"].split()
    assert {"executor.jobs=2"} <= set(launched)
    for r in report["runs"]:
        assert client(workdir).get_run(r["run_id"]).data.tags["mlflow.parentRunId"] == report["parent_run_id"]


def test_a_job_that_raises_is_failed_and_the_sweep_goes_on(cli, workdir, monkeypatch):
    import auvctl.app.jobs.evaluate

    real = auvctl.app.jobs.evaluate.evaluate

    def evaluate(scenario, controller, seeds, name):
        if controller.gains[0, 0] == 7.0:  # the job with controller.lam=7
            raise FloatingPointError("the plant blew up")
        return real(scenario, controller, seeds, name)

    monkeypatch.setattr(auvctl.app.jobs.evaluate, "evaluate", evaluate)
    result = cli("sweep", "--command", "simulate", "controller=smc", "controller.lam=7,3", *QUICK, "--json")
    assert result.exit_code == 1
    report = parse(result, check=False)
    assert [r["status"] for r in report["runs"]] == ["failed", "completed"]
    assert "the plant blew up" in report["runs"][0]["reason"]
    assert report["sweep"]["best_job"] == 1
    failed = client(workdir).get_run(report["runs"][0]["run_id"])
    assert failed.info.status == "FAILED" and "the plant blew up" in failed.data.tags["reason"]
    parent = client(workdir).get_run(report["parent_run_id"])
    assert parent.info.status == "FAILED" and "job 0" in parent.data.tags["reason"]


@pytest.mark.parametrize(("args", "message"), [
    (["--objective", "speed"], "--objective='speed': must be one of pose_rms, mean_std_12"),
    (["--command", "train"], "--command='train': must be one of simulate, eval, compare"),
    (["--command", "simulate", "--of", "smc"], "--of=smc: names a controller of a compare"),
    (["--command", "compare", "--of", "pid"], "--of=pid: not among the compared controllers"),
])
def test_sweep_bad_input_exits_2_and_leaves_no_run(cli, workdir, args, message):
    before = {r.info.run_id for r in all_runs(workdir)}
    result = cli("sweep", *args, SHORT)
    assert result.exit_code == 2 and message in result.stderr
    assert {r.info.run_id for r in all_runs(workdir)} == before


def test_a_cluster_executor_needs_its_library_slurm_and_a_tracking_server(cli, workdir, monkeypatch, tmp_path):
    """executor=slurm for a sweep: submitit installed, srun on PATH, a tracking server; one line
    each, no run. (executor=ray: Ray installed, a tracking server.)"""
    import importlib.util

    real_find_spec = importlib.util.find_spec
    before = {r.info.run_id for r in all_runs(workdir)}
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("submitit", "ray") else real_find_spec(name, *a))
    result = cli("sweep", "executor=slurm", "controller.lam=1,2", SHORT)
    assert result.exit_code == 2 and 'pip install "auvctl[slurm]"' in result.stderr, result.output
    result = cli("sweep", "executor=ray", "controller.lam=1,2", SHORT)
    assert result.exit_code == 2 and 'pip install "auvctl[ray]"' in result.stderr, result.output
    monkeypatch.setattr(importlib.util, "find_spec", real_find_spec)
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    monkeypatch.setenv("PATH", str(tmp_path))  # no srun
    result = cli("sweep", "executor=slurm", "controller.lam=1,2", SHORT)
    assert result.exit_code == 2 and "srun is not on PATH" in result.stderr, result.output
    (tmp_path / "srun").write_text("#!/bin/sh\n")
    (tmp_path / "srun").chmod(0o755)
    result = cli("sweep", "executor=slurm", "controller.lam=1,2", SHORT)
    assert result.exit_code == 2 and "need a tracking server" in result.stderr and "sqlite" in result.stderr
    assert {r.info.run_id for r in all_runs(workdir)} == before


def test_a_multiruns_jobs_get_absolute_folders_and_this_processs_mlflow_settings(cli, workdir):
    """What a job in a process that is no child of auvctl (a Ray worker, started in the folder of
    its `ray start`) needs: the sweep folder by its absolute path, where auvctl reads result.json,
    and the MLflow settings auvctl set in its own environment, as the job's env_set."""
    from omegaconf import OmegaConf

    report = parse(cli("sweep", "controller=iismc", "controller.lam=1,2", "eval.seeds=1", *QUICK, "--no-batch",
                       "--json"))
    sweep_dir = Path(report["runs"][0]["output_dir"]).parent
    hydra = OmegaConf.load(sweep_dir / "multirun.yaml").hydra
    assert Path(hydra.sweep.dir).is_absolute() and Path(hydra.sweep.dir) == sweep_dir
    env = hydra.job.env_set
    assert env.MLFLOW_LOGGING_LEVEL == "CRITICAL" and env.MLFLOW_HTTP_REQUEST_TIMEOUT == "60"
    assert env.MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT == "true"
    assert "MLFLOW_TRACKING_URI" not in env  # (neither the config nor the environment names a store)


def test_the_stores_uri_travels_to_remote_jobs_only(monkeypatch):
    """It may hold a password, and env_set lands in the sweep's Hydra files: a local job (basic,
    joblib, local_submitit) inherits it from auvctl; a Ray or SLURM job needs it."""
    from omegaconf import OmegaConf

    from auvctl.app.launch import _job_mlflow_env

    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://user:secret@127.0.0.1:5000")
    monkeypatch.setenv("MLFLOW_LOGGING_LEVEL", "CRITICAL")
    unset = OmegaConf.create({"mlflow": {"tracking_uri": None}})
    assert _job_mlflow_env(unset, remote=True)["MLFLOW_TRACKING_URI"] == "http://user:secret@127.0.0.1:5000"
    local = _job_mlflow_env(unset, remote=False)
    assert "MLFLOW_TRACKING_URI" not in local and local["MLFLOW_LOGGING_LEVEL"] == "CRITICAL"
    named = OmegaConf.create({"mlflow": {"tracking_uri": "http://127.0.0.1:5000"}})
    assert "MLFLOW_TRACKING_URI" not in _job_mlflow_env(named, remote=True)  # the config's store wins


def test_an_executors_own_options_may_be_added():
    """+executor.submitit.KEY=VALUE, +executor.ray.KEY=VALUE: a submitit parameter or ray.init
    keyword the preset does not list."""
    from auvctl.app.errors import BadInput
    from auvctl.app.overrides import expand_sweeps

    assert expand_sweeps(["+executor.ray.namespace=x", "+executor.submitit.slurm_qos=high"], True) == [
        ["+executor.ray.namespace=x", "+executor.submitit.slurm_qos=high"]]
    with pytest.raises(BadInput, match="not a key of the config"):
        expand_sweeps(["+hydra.job.name=x"], True)


def test_a_multiruns_jobs_are_spelled_as_hydras_sweeper_spells_them():
    """One entry per key, at its first place, with its last value, in Hydra's form: a batched
    sweep reports the overrides its Hydra jobs (--no-batch) get. A single run keeps them as typed."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from auvctl.app.errors import BadInput
    from auvctl.app.overrides import expand_sweeps

    typed = ["mlflow.log_figures=false", "controller.lam=2,10", "sim.duration=1.50", "eval.seeds=[0, 1]",
             "mlflow.log_figures=true", "controller.lam=3,4", "~noise"]
    hydras = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(typed), None)[0]
    assert expand_sweeps(typed, True) == hydras == [
        ["mlflow.log_figures=True", f"controller.lam={lam}", "sim.duration=1.5", "eval.seeds=[0,1]", "~noise=null"]
        for lam in (3, 4)]
    assert expand_sweeps(typed[:1] + typed[2:5], False) == [typed[:1] + typed[2:5]]
    # a sweep overridden by a plain value is one job, as Hydra runs it (it used to be two, and
    # the second was reported as a job that wrote no result)
    assert expand_sweeps(["controller.lam=2,10", "controller.lam=3"], True) == [["controller.lam=3"]]
    assert expand_sweeps(["controller.lam=range(0,20000)", "controller.lam=3"], True) == [["controller.lam=3"]]
    with pytest.raises(BadInput, match=r"^controller.lam=range\(0,200\) controller.xi=range\(0,200\): the sweep would "
                       "be 40,000 jobs, more than 10,000"):
        expand_sweeps(["controller.lam=range(0,200)", "sim.duration=1", "controller.xi=range(0,200)"], True)


def test_eval_jobs_that_differ_only_in_gains_run_as_one_batch(cli, workdir):
    """The batched sweep: one engine call for every job's members, the same numbers as a Hydra
    job each (--no-batch), the same parent, children and summary."""
    sweep = ["sweep", "controller=iismc", "controller.lam=2,10", "controller.xi=0.01,0.03", "eval.seeds=2", *QUICK,
             "--json"]
    batched = parse(cli(*sweep))
    one_each = parse(cli(*sweep, "--no-batch"))
    assert [r["overrides"] for r in batched["runs"]] == [r["overrides"] for r in one_each["runs"]]
    for a, b in zip(batched["runs"], one_each["runs"], strict=True):
        assert a["output_dir"] is None and b["output_dir"]  # no Hydra job folder: no Hydra job
        sa, sb = a["controllers"]["iismc"]["summary"], b["controllers"]["iismc"]["summary"]
        assert sa["mean_std_12"] == pytest.approx(sb["mean_std_12"], rel=1e-12)
        for channel, stats in a["controllers"]["iismc"]["channels"].items():
            for stat, value in stats.items():
                assert value == pytest.approx(b["controllers"]["iismc"]["channels"][channel][stat], rel=1e-12)
        child = client(workdir).get_run(a["run_id"])
        assert child.data.tags["batched"] == "true"
        assert child.data.tags["mlflow.parentRunId"] == batched["parent_run_id"]
        assert float(child.data.params["controller.lam"]) == float(a["overrides"][1].split("=")[1])
    assert batched["sweep"]["best_job"] == one_each["sweep"]["best_job"]
    # each child named by what tells it apart, the same both ways: "eval iismc lam=2 xi=0.01", ...
    names = [[client(workdir).get_run(r["run_id"]).info.run_name for r in report["runs"]]
             for report in (batched, one_each)]
    assert names[0] == names[1] == [f"eval iismc lam={lam} xi={xi}" for lam in (2, 10) for xi in (0.01, 0.03)]
    assert client(workdir).get_run(batched["parent_run_id"]).info.run_name == "eval sweep lam=2,10 xi=0.01,0.03"
    jobs = [[client(workdir).get_run(r["run_id"]).data.tags["job"] for r in report["runs"]]
            for report in (batched, one_each)]
    assert jobs[0] == jobs[1] == ["0", "1", "2", "3"]  # each run's job number, a Hydra job's too


def test_compare_children_are_named_by_controller_and_sweep(cli, workdir):
    report = parse(cli("sweep", "--command", "compare", "--no-batch", "controllers.smc.lam=2,5", "eval.seeds=1",
                       *QUICK, "--json"))
    for job, lam in zip(report["runs"], (2, 5), strict=True):
        assert client(workdir).get_run(job["run_id"]).info.run_name == f"compare smc.lam={lam}"
        children = {client(workdir).get_run(c["run_id"]).info.run_name for c in job["controllers"].values()}
        assert children == {f"compare {name} smc.lam={lam}" for name in ("smc", "iismc", "diismc")}


def test_jobs_differing_in_more_than_gains_are_hydra_jobs(cli):
    report = parse(cli("sweep", "controller=iismc", "controller.switching=sign,tanh", "eval.seeds=1", *QUICK,
                       "--json"))
    assert all(r["output_dir"] for r in report["runs"])


def test_a_seed_sweep_is_one_batch_too(cli):
    report = parse(cli("sweep", "controller=smc", "eval.seeds=[0],[1,2]", *QUICK, "--json"))
    assert [r["output_dir"] for r in report["runs"]] == [None, None]
    assert [r["controllers"]["smc"]["seeds"] for r in report["runs"]] == [[0], [1, 2]]


def test_compare_jobs_differing_in_one_controllers_gains_run_as_one_batch(cli, workdir):
    sweep = ["sweep", "--command", "compare", "controllers.smc.lam=2,10", "eval.seeds=1", *QUICK, "--json"]
    batched, one_each = parse(cli(*sweep)), parse(cli(*sweep, "--no-batch"))
    for a, b in zip(batched["runs"], one_each["runs"], strict=True):
        assert a["output_dir"] is None and b["output_dir"]
        assert a["paper_headline_pct"] == pytest.approx(b["paper_headline_pct"], rel=1e-12)
        for name in ("smc", "iismc", "diismc"):
            assert a["controllers"][name]["summary"]["mean_std_12"] == pytest.approx(
                b["controllers"][name]["summary"]["mean_std_12"], rel=1e-12)
            child = client(workdir).get_run(a["controllers"][name]["run_id"])
            assert child.data.tags["mlflow.parentRunId"] == a["run_id"]  # job run -> controller runs
        assert client(workdir).get_run(a["run_id"]).data.tags["mlflow.parentRunId"] == batched["parent_run_id"]
    assert batched["sweep"]["best_job"] == one_each["sweep"]["best_job"]


@pytest.mark.parametrize("command", ["compare", "eval"])
def test_the_terminal_tables_fit_80_columns_whole(cli, command):
    """At 80 columns no header or number is cut (rich's '…'); the units and the paper's numbers are shown."""
    from rich.console import Console

    from auvctl.app.report import print_report

    report = parse(cli(command, "--seeds", "2", *QUICK, "--json"))
    console = Console(width=80, record=True, force_terminal=False, file=open(os.devnull, "w"))  # noqa: SIM115
    print_report(report, console)
    text = console.export_text()
    assert "…" not in text and max(len(line) for line in text.splitlines() if not line.startswith("  http")) <= 80
    assert "x [m]" in text and "r [rad/s]" in text
    if command == "compare":
        assert "paper 0.043" in text and "paper 0.224 / 0.040" in text  # Table 4's SMC x: std and bounds
        assert "headline_vs_smc_pct" in text and "channels_below_floor" in text  # summary names whole
    else:
        assert "spread: the standard deviation" in text
        summary = report["runs"][0]["controllers"]["iismc"]["summary"]  # the closing summary line
        assert (f"iismc: pose RMS {summary['pose_rms']:.4g}, mean of the 12 stds {summary['mean_std_12']:.4g}, "
                f"chattering {summary['chattering']:.4g} N, effort {summary['effort']:.4g} N^2 s (mean of 2 "
                "seeds)") in " ".join(text.split())


def test_a_sweeps_jobs_are_ranked_by_the_objective_with_digits_that_tell_them_apart():
    import io

    from rich.console import Console

    from auvctl.app.report import print_report

    def job(n, value):
        return {"job": n, "varied": [f"controller.lam={n}"], "status": "completed" if value else "failed",
                "objective": value, "controller": "iismc", "run_id": f"run{n}"}

    for direction, order in (("minimize", ["2", "3", "0", "1"]), ("maximize", ["0", "3", "2", "1"])):
        jobs = [job(0, 0.0566), job(1, None), job(2, 0.0224001), job(3, 0.02240049)]
        best = 2 if direction == "minimize" else 0
        out = io.StringIO()
        print_report({"command": "eval", "status": "finished", "runs": [], "tracking_uri": "sqlite:///nowhere.db",
                      "sweep": {"objective": "mean_std_12", "direction": direction, "jobs": jobs, "best_job": best,
                                "best_run_id": f"run{best}"}}, Console(file=out, width=200))
        rows = [line.split("│") for line in out.getvalue().splitlines() if "run" in line and "│" in line]
        assert [r[2].strip() for r in rows] == order  # the job column, best first, no value last
        assert [r[1].strip() for r in rows] == ["1", "2", "3", "-"]
        values = [r[5].split("(")[0].strip() for r in rows]
        assert values[:2] == (["0.0224001", "0.0224005"] if direction == "minimize" else ["0.0566000", "0.0224005"])
        assert "best" in rows[0][4]


def test_a_run_name_carries_its_experiment_preset(monkeypatch):
    from auvctl.app.jobs.sweep import SWEPT_ENV
    from auvctl.app.session import Session
    from auvctl.tracking import Tracker

    session = Session("compare", Tracker(), False, Path("runs"))
    monkeypatch.delenv(SWEPT_ENV, raising=False)
    assert session.run_name("compare", overrides=["experiment=observed_disturbance", "eval.seeds=2"]) == \
        "compare observed_disturbance eval.seeds=2"  # (a run of its own: what it ran with, too)
    monkeypatch.setenv(SWEPT_ENV, "experiment")  # swept: named once, as the swept override
    assert session.run_name("compare", overrides=["experiment=paper_table4"]) == "compare experiment=paper_table4"


def test_the_closing_hint_names_the_server_the_runs_went_to():
    """A tracking server is its own UI (auvctl ui serves a local store)."""
    import io

    from rich.console import Console

    from auvctl.app.report import print_report

    def hint(uri, width=200):
        out = io.StringIO()
        print_report({"command": "simulate", "status": "finished", "runs": [], "tracking_uri": uri},
                     Console(file=out, width=width))
        return out.getvalue().strip().splitlines()[-1]

    assert hint("http://127.0.0.1:8080") == "See the runs, tables and figures at http://127.0.0.1:8080"
    assert hint("sqlite:///runs/mlflow.db").startswith("  http://127.0.0.1:5000")  # after "... with: auvctl ui, at"
    assert hint("sqlite:///runs/mlflow.db", width=20).startswith("  http://127.0.0.1:5000")  # the URL whole


def test_a_sweeps_cfg_shows_its_first_jobs_composition(cli, workdir):
    """Hydra's --cfg composes one config, and refuses sweep values: auvctl hands it job 0's, says so, runs nothing."""
    before = sorted((workdir / "runs").rglob("*"))
    result = cli("sweep", "controller=iismc", "controller.lam=3,4", "--cfg", "job")
    assert result.exit_code == 0, result.output
    assert "(job 0 of 2: " in result.output and "lam: 3" in result.output and "lam: 4" not in result.output
    assert sorted((workdir / "runs").rglob("*")) == before


@pytest.mark.parametrize("command, job_overrides, draws", [
    ("simulate", [[]], True),
    ("simulate", [["mlflow.log_figures=false"]], False),
    ("simulate", [["++mlflow.log_figures=False"]], False),
    ("simulate", [["mlflow.log_figures=false", "mlflow.log_figures=true"]], True),  # the last one holds
    ("eval", [["mlflow.log_figures=false"], ["mlflow.log_figures=true"]], True),  # one job draws
    ("compare", [["mlflow.log_figures=false", "controller.lam=2"]] * 2, False),
    ("train", [[]], False),  # a command that never draws
])
def test_the_figure_server_starts_only_where_a_job_may_draw(command, job_overrides, draws):
    from auvctl.app.launch import draws_figures

    assert draws_figures(command, job_overrides) is draws


def test_a_run_without_figures_forks_no_figure_server(cli, monkeypatch):
    """matplotlib's import (~0.5 s of CPU) is not paid by a command whose figures are off."""
    from auvctl.figures import render

    started = []
    real = render.figure_server

    def counted():
        started.append(True)
        return real()

    monkeypatch.setattr(render, "figure_server", counted)
    parse(cli("simulate", "sim.duration=0.2", "mlflow.log_figures=false", "mlflow.log_timeseries=false", "--json"))
    assert started == []
    report = parse(cli("simulate", "sim.duration=0.2", "mlflow.log_timeseries=false", "--json"))
    assert started == [True]
    assert report["runs"][0]["status"] == "completed"


def test_every_default_that_help_names_is_the_composed_configs():
    """`--help` says "default: X" for an option a user relies on unseen (eval without --controller
    runs IISMC): X must be what the command's composed config holds."""
    import re

    import typer.main
    from omegaconf import OmegaConf

    from auvctl.app.cli import app
    from auvctl.compose import compose_raw

    named = 0
    for name, command in typer.main.get_command(app).commands.items():
        if not hasattr(command, "params") or name in ("config", "ui", "report", "sweep"):
            continue
        cfg = compose_raw(name, [])
        for param in command.params:
            found = re.match(r"\+?([\w./]+)=<\w+>.*default:? (\w+)", param.help or "", re.S)
            if not found:
                continue
            key, said = found.groups()
            value = OmegaConf.select(cfg, key)
            if value is None:  # resolved when the job runs (front's n_trials: 200, or 0 with --save)
                continue
            if OmegaConf.is_dict(value):  # a group: its option's name
                value = value.name
            assert str(value) == said, f"auvctl {name} {param.opts}: --help says {said}, the config holds {value}"
            named += 1
    assert named >= 10


def test_runs_say_what_ran_in_their_name_description_and_source(cli, workdir):
    """The UI's runs list: `eval --controller iismc controller.lam=5` was named `eval iismc` like a
    plain eval, no run had a description or a source; a multirun parent was `eval multirun`."""
    from auvctl.tracking.run import git_commit

    report = parse(cli("eval", "--controller", "iismc", "controller.lam=5", "eval.seeds=2", *QUICK, "--json"))
    run = client(workdir).get_run(report["runs"][0]["run_id"])
    assert run.info.run_name == f"eval iismc lam=5 eval.seeds=2 {SHORT}"
    note = run.data.tags["mlflow.note.content"]
    summary = report["runs"][0]["controllers"]["iismc"]["summary"]
    assert f"pose RMS {summary['pose_rms']:.4g}" in note and "(mean of 2 seeds)" in note, note
    assert "Command: `auvctl eval controller.lam=5 eval.seeds=2" in note and "controller=iismc" in note, note
    assert run.data.tags["mlflow.source.name"] == "auvctl eval"
    if git_commit() != "unknown":
        assert run.data.tags["mlflow.source.git.commit"] == git_commit()
    swept = parse(cli("sweep", "--command", "compare", "--no-batch", "controllers.smc.lam=2,5", "eval.seeds=1",
                      *QUICK, "--json"))
    parent = client(workdir).get_run(swept["parent_run_id"])
    assert parent.info.run_name == "compare sweep smc.lam=2,5"
    assert "A sweep of 2 jobs, minimize" in parent.data.tags["mlflow.note.content"]
    child = client(workdir).get_run(swept["runs"][0]["run_id"])
    assert "smc: pose RMS" in child.data.tags["mlflow.note.content"]
