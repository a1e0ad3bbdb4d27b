"""Issue 16: what a hostile user, a crash or a race must not break. (Item 1, checkpoints that
would run code, is in tests/test_train.py and tests/test_train_cli.py.)"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

UNKNOWN = "0123456789abcdef0123456789abcdef"


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}


def _start(folder: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "auvctl", *args], cwd=folder, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _store_state(db: Path) -> tuple[str, list[str], str]:
    with sqlite3.connect(db) as con:
        integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
        tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        revision = con.execute("SELECT version_num FROM alembic_version").fetchone()[0]
    return integrity, tables, revision


def test_an_unknown_run_id_creates_no_store(cli_in, tmp_path):
    for args in (("eval", "--controller", "diismc", f"policy=runs:/{UNKNOWN}/policy", "--seeds", "1"),
                 ("train", "--resume", UNKNOWN)):
        assert UNKNOWN in _one_line(cli_in(tmp_path, *args))
        assert not (tmp_path / "runs" / "mlflow.db").exists()


@pytest.mark.live
def test_concurrent_starts_on_a_fresh_folder_leave_a_sound_store(tmp_path):
    """compare, simulate, an unknown runs:/ policy and an unknown --resume, started together on a
    fresh folder, again and again: the store is whole and at the revision a lone start gives."""
    alone = tmp_path / "alone"
    alone.mkdir()
    first = _start(alone, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    assert first.wait(timeout=300) == 0, first.stderr.read()
    _, _, head = _store_state(alone / "runs" / "mlflow.db")
    short = ("sim.duration=0.3", "mlflow.log_figures=false", "mlflow.log_timeseries=false")
    for attempt in range(3):
        folder = tmp_path / f"race{attempt}"
        folder.mkdir()
        procs = {
            "compare": _start(folder, "compare", "--seeds", "1", *short),
            "simulate": _start(folder, "simulate", *short),
            "eval": _start(folder, "eval", "--controller", "diismc", f"policy=runs:/{UNKNOWN}/policy", "--seeds",
                           "1", *short),
            "train": _start(folder, "train", "--resume", UNKNOWN),
        }
        codes = {name: p.wait(timeout=600) for name, p in procs.items()}
        errors = {name: p.stderr.read() for name, p in procs.items()}
        assert codes == {"compare": 0, "simulate": 0, "eval": 2, "train": 2}, errors
        integrity, tables, revision = _store_state(folder / "runs" / "mlflow.db")
        assert integrity == "ok" and revision == head, (attempt, integrity, revision, head)
        assert not [t for t in tables if t.startswith("_alembic_tmp")], tables
        again = _start(folder, "simulate", *short)  # the store still works
        assert again.wait(timeout=300) == 0, again.stderr.read()



RACE_ROUNDS = int(os.environ.get("AUVCTL_RACE_ROUNDS", "2"))  # issue 30's acceptance: 10 (docs/benchmarks.md)


@pytest.mark.live
def test_commands_started_together_on_a_fresh_folder_keep_their_finished_runs(tmp_path):
    """Issue 30.1: tune, front, a sweep, simulate, report and ui started together on a fresh folder
    (2 of 5 tries: tune and front exit 0, their runs KILLED "its process was gone": a concurrent
    command's stale-owner clean-up read them RUNNING, then overwrote FINISHED). Every command that
    exits 0 has its runs FINISHED, round after round (AUVCTL_RACE_ROUNDS)."""
    from live import free_port

    short = ("sim.duration=0.5", "mlflow.log_figures=false")
    for attempt in range(RACE_ROUNDS):
        folder = tmp_path / f"race{attempt}"
        folder.mkdir()
        ui = _start(folder, "ui", "--port", str(free_port()))
        procs = {
            "tune": _start(folder, "tune", "--trials", "3", "eval.seeds=1", *short),
            "front": _start(folder, "front", "--trials", "4", "eval.seeds=1", *short),
            "sweep": _start(folder, "sweep", "controller=iismc", "controller.lam=2,3", "eval.seeds=1", *short),
            "simulate": _start(folder, "simulate", *short),
            "report": _start(folder, "report"),
        }
        try:
            codes = {name: p.wait(timeout=600) for name, p in procs.items()}
        finally:
            ui.terminate()
            ui.wait(timeout=60)
        errors = {name: p.stderr.read()[-2000:] for name, p in procs.items()}
        # (report: no compare in this folder, a one-line refusal)
        assert codes == {"tune": 0, "front": 0, "sweep": 0, "simulate": 0, "report": 2}, (attempt, codes, errors)
        db = folder / "runs" / "mlflow.db"
        runs, commands = _runs(db), _pairs(db, "SELECT run_uuid, value FROM tags WHERE key = 'command'")
        assert {"tune", "front", "eval", "simulate"} <= set(commands.values()), (attempt, commands)
        assert set(runs.values()) == {"FINISHED"}, (attempt, {r: (s, commands.get(r)) for r, s in runs.items()})


@pytest.mark.parametrize("args, key", [
    (("simulate", "controller.model.mass=11"), "controller.model"),
    (("simulate", "seed=99999999999999999999999"), "seed"),
    (("eval", "eval.seeds=1000000000"), "eval.seeds"),
    (("eval", "eval.seeds=[0,-1]"), "eval.seeds"),
    (("simulate", "sim.dt=1e-9"), "sim.dt"),
    (("simulate", "sim.duration=1e9"), "sim.duration"),
    (("train", "trainer.buffer_size=1000000000000"), "trainer.buffer_size"),
    (("tune", "tune.storage=junk://x", "--trials", "1"), "tune.storage"),
    (("ui", "--port", "-1"), "--port"),
    (("ui", "--port", "99999"), "--port"),
    (("ui", "--tracking-uri", "junk://x"), "--tracking-uri"),
    (("simulate", "mlflow.tracking_uri=bogus://x"), "mlflow.tracking_uri"),
    (("simulate", "mlflow.tracking_uri=http://127.0.0.1:abc"), "mlflow.tracking_uri"),
    (("simulate", "mlflow.tracking_uri=mysql://127.0.0.1:9/db"), "mlflow.tracking_uri"),  # no driver here
    (("ui", "--tracking-uri", "http://127.0.0.1:9"), "--tracking-uri"),  # a server has its own UI
    (("simulate", "mlflow.timeout_s=0"), "mlflow.timeout_s"),
    (("sweep", "controller.lam=range(1,200000)"), "controller.lam"),
    (("simulate", "hydra.output_subdir=../../.."), "hydra.output_subdir"),
    (("compare", "controllers={}"), "controllers"),
])
def test_bad_input_is_one_line_naming_the_key(cli, workdir, args, key):
    """Refused before anything is allocated or any run or store is created (issue 16, item 5)."""
    result = cli(*args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in result.output, result.output
    assert not (workdir / "runs" / "mlflow.db").exists()


def test_a_junk_optuna_store_is_named(cli, workdir):
    (workdir / "runs").mkdir(exist_ok=True)
    (workdir / "runs" / "optuna.db").write_bytes(b"not a database" * 100)
    try:
        result = cli("tune", "--trials", "1")
    finally:
        (workdir / "runs" / "optuna.db").unlink()
    assert result.exit_code == 2 and "tune.storage" in result.output and "optuna.db" in result.output, result.output


# --- item 3: no run left RUNNING, whatever ends the command -----------------------------------

TRAIN = ("train", "trainer.episodes=500", "trainer.eval_every=100000", "trainer.checkpoint_every=100000",
         "mlflow.log_figures=false")
# a multirun in joblib's worker processes whose jobs' runs stay open while they work (an eval
# job's run opens only once its simulations are done)
SWEEP = (*TRAIN, "--seeds", "2", "executor.jobs=2")


def _pairs(db: Path, query: str) -> dict:
    """The two columns ``query`` selects as a dict, read from a sqlite file directly (no MLflow
    or Optuna in the test process); empty while the file or its tables do not exist yet."""
    if not db.is_file():
        return {}
    try:
        with sqlite3.connect(db, timeout=30) as con:
            return dict(con.execute(query).fetchall())
    except sqlite3.OperationalError:
        return {}


def _runs(db: Path) -> dict[str, str]:
    """MLflow run id -> status."""
    return _pairs(db, "SELECT run_uuid, status FROM runs")


def _wait(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@contextlib.contextmanager
def _session(folder: Path, *args: str):
    """auvctl started as from a terminal (see _start_session); what is left of its group is killed after."""
    proc = _start_session(folder, *args)
    try:
        yield proc
    finally:  # the whole group: a worker may outlive the main process
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.wait(timeout=30)


def _start_session(folder: Path, *args: str) -> subprocess.Popen:
    """As a terminal would: its own process group, SIGINT and SIGHUP at their defaults (whatever
    this test process inherited: pytest started under nohup ignores SIGHUP, and auvctl then
    rightly leaves it ignored)."""
    return subprocess.Popen([sys.executable, "-m", "auvctl", *args], cwd=folder, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_terminal_signals)


def _terminal_signals() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def test_owner_of_a_run(tmp_path):
    from auvctl.tracking.owner import is_gone, owner

    host, pid, started, namespace = owner().split(":")
    assert int(pid) == os.getpid() and not is_gone(owner())
    assert namespace == str(os.stat("/proc/self/ns/pid").st_ino)
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    assert is_gone(f"{host}:{done.pid}:{started}:{namespace}")  # exited (and reaped)
    assert is_gone(f"{host}:{done.pid}:{started}")  # (a tag from before namespaces were recorded)
    assert is_gone(f"{host}:{pid}:{int(started) + 1}:{namespace}")  # the pid now names another process
    assert not is_gone(f"another-host:{done.pid}:{started}:{namespace}")  # not ours to judge
    assert not is_gone(f"{host}:{done.pid}:{started}:{int(namespace) + 1}")  # another container's pid
    assert not is_gone("junk")


def test_a_live_owner_in_another_pid_namespace_is_not_gone():
    """A container sharing the hostname (docker --net=host), here `unshare --pid`: its pid 1 is
    not this namespace's pid 1, and its run is not ended while it lives."""
    import shutil

    from auvctl.tracking.owner import is_gone

    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1)")
    inside = subprocess.Popen(["unshare", "--pid", "--fork", "--mount-proc", sys.executable, "-c",
                               "import sys, time; from auvctl.tracking.owner import owner; print(owner(), flush=True); "
                               "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        tag = inside.stdout.readline().strip()
        if not tag:
            pytest.skip(f"unshare --pid is not allowed here: {inside.stderr.read().strip()[:200]}")
        assert tag.split(":")[1] == "1"
        assert not is_gone(tag)
    finally:
        inside.stdin.close()
        inside.wait(timeout=30)


def test_a_forked_child_is_its_own_owner():
    from auvctl.tracking.owner import owner

    mine = owner()
    read, write = os.pipe()
    child = os.fork()
    if child == 0:
        os.write(write, owner().encode())
        os._exit(0)
    os.close(write)
    os.waitpid(child, 0)
    theirs = os.read(read, 200).decode()
    assert theirs.split(":")[1] == str(child) and theirs != mine


def test_a_run_that_ended_while_its_owner_was_judged_is_not_relabelled(tmp_path, monkeypatch):
    """The race of a concurrent command's clean-up: it reads the run RUNNING, the owner ends it
    FINISHED and exits, the clean-up finds the owner gone. The run stays FINISHED."""
    import mlflow

    from auvctl.tracking import owner as owners

    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    experiment = client.create_experiment("race", artifact_location=(tmp_path / "a").as_uri())
    finished = client.create_run(experiment, tags={owners.OWNER_TAG: "h:1:1:1"}).info.run_id
    orphan = client.create_run(experiment, tags={owners.OWNER_TAG: "h:2:1:1"}).info.run_id

    def gone_after_finishing(tag: str) -> bool:
        if tag == "h:1:1:1":  # the owner ends its run in the moment between the search and this check
            client.set_terminated(finished, status="FINISHED")
        return True

    monkeypatch.setattr(owners, "is_gone", gone_after_finishing)
    assert owners.end_orphaned_runs(client, [experiment]) == [orphan]
    assert client.get_run(finished).info.status == "FINISHED"
    assert "reason" not in client.get_run(finished).data.tags
    assert client.get_run(orphan).info.status == "KILLED"


@pytest.mark.live
def test_a_killed_process_group_leaves_its_run_to_the_next_command(tmp_path):
    """kill -9 of auvctl and its tracking process together: nobody can end the run, so the next
    command on the store finds its owner gone, ends it KILLED and says so in one line."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *TRAIN) as proc:
        (run_id,) = _wait(lambda: [r for r, s in _runs(db).items() if s == "RUNNING"], 120, "the training run")
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    time.sleep(0.5)
    assert _runs(db)[run_id] == "RUNNING"  # nothing could end it
    after = _start(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    _, err = after.communicate(timeout=300)
    assert after.returncode == 0, err
    said = [line for line in err.splitlines() if run_id in line]
    assert len(said) == 1 and "KILLED" in said[0], err
    assert _runs(db)[run_id] == "KILLED"


@pytest.mark.live
def test_kill_9_of_the_tracking_process_fails_the_run_at_once(tmp_path):
    """The run FAILED at once; the command exits 1, a fault: it exited 2, which says bad input."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *TRAIN) as proc:
        (run_id,) = _wait(lambda: [r for r, s in _runs(db).items() if s == "RUNNING"], 120, "the training run")
        (tracker,) = [c for c in _children(proc.pid)
                      if Path(f"/proc/{c}/comm").read_text().strip() == "auvctl-tracking"]
        os.kill(tracker, signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and err.count("tracking process ended unexpectedly") == 1, err
    assert "Traceback" not in err and "INFO" not in err, err
    assert _runs(db)[run_id] == "FAILED"


@pytest.mark.live
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_group_ends_the_run_killed(tmp_path, sig):
    """SIGHUP to the group, as when the terminal closes; SIGTERM or SIGINT to it (kill -- -PGID,
    Ctrl-C): the tracking process leaves them to its parent, which ends the run KILLED."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *TRAIN) as proc:
        (run_id,) = _wait(lambda: [r for r, s in _runs(db).items() if s == "RUNNING"], 120, "the training run")
        time.sleep(1.0)
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert _runs(db)[run_id] == "KILLED"


@pytest.mark.live
def test_under_nohup_the_terminal_closing_is_not_a_stop(tmp_path):
    """`nohup auvctl train ... &`: SIGHUP ignored from the start, as nohup leaves it. auvctl put
    its own handler over it, so the terminal closing ended the run KILLED, exit 130. It now
    keeps training; a SIGTERM still ends it KILLED."""
    db = tmp_path / "runs" / "mlflow.db"

    def nohup() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)

    proc = subprocess.Popen([sys.executable, "-m", "auvctl", *TRAIN], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=nohup)
    try:
        (run_id,) = _wait(lambda: [r for r, s in _runs(db).items() if s == "RUNNING"], 120, "the training run")
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGHUP)
        time.sleep(3.0)
        assert proc.poll() is None and _runs(db)[run_id] == "RUNNING", proc.communicate(timeout=60)
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert _runs(db)[run_id] == "KILLED"


def _processes_naming(folder: Path) -> list[int]:
    """The processes whose command line names ``folder`` (a submitit job's names its folder)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        with contextlib.suppress(OSError):
            if str(folder).encode() in cmdline.read_bytes():
                found.append(int(cmdline.parent.name))
    return found


def _comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


@pytest.mark.live
def test_the_terminal_closing_mid_figures_is_one_line(tmp_path):
    """Item 12: SIGHUP to the group while the figures were drawn printed the figure server's
    traceback (27 lines: forked, it kept the CLI's handler). Now the CLI's one line, exit 130."""
    with _session(tmp_path, "compare", "sim.duration=20") as proc:
        def drawing():
            servers = [c for c in _children(proc.pid) if _comm(c) == "auvctl-figures"]
            return servers and _children(servers[0])  # (its renderers: a request in hand)
        _wait(drawing, 240, "the figure server's renderers")
        os.killpg(proc.pid, signal.SIGHUP)
        _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip() and "\r" not in line]
    assert proc.returncode == 130 and "Traceback" not in err and "Process " not in err, err
    assert len(lines) == 1 and lines[0] in ("interrupted: runs ended as KILLED",  # (or drawn before the run opened)
                                            "interrupted before any run was created"), lines
    assert set(_runs(tmp_path / "runs" / "mlflow.db").values()) <= {"KILLED", "FINISHED"}


@pytest.mark.live
def test_the_terminal_closing_mid_tune_is_one_line(tmp_path):
    """Item 12: SIGHUP to the group mid-tune: each worker took the group's SIGHUP, then the
    CLI's SIGINT in its cleanup (63 lines, 4 tracebacks). A signal after the first, within
    seconds, is now the same stop."""
    db = tmp_path / "runs" / "mlflow.db"
    # (trials enough that the tune cannot end before the signal: with 8, a CI machine's tune ended
    # inside the second below and the signal reached a finished group, exit 0)
    with _session(tmp_path, "tune", "--workers", "2", "--trials", "400", "sim.duration=4", "mlflow.log_figures=false",
                  "tune.storage=journal:///runs/optuna.journal") as proc:
        # (a trial's run is RUNNING for milliseconds only: wait for one to exist, the tune run still RUNNING)
        _wait(lambda: len(_runs(db)) >= 2 and "RUNNING" in _runs(db).values(), 240, "the tune run and a trial's")
        time.sleep(1.0)
        assert proc.poll() is None, "the tune ended before the signal"
        os.killpg(proc.pid, signal.SIGHUP)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err and "Process " not in err, err
    assert "RUNNING" not in _runs(db).values(), _runs(db)


@pytest.mark.live
@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "kill -9 of the tracking process"])
def test_a_tune_stopped_mid_trial_prints_no_optuna_traceback(tmp_path, how):
    """An adversarial pass (issue 30): SIGTERM or SIGINT to a one-process tune's main pid, or its
    tracking process killed, printed Optuna's "Trial N failed ... Traceback" (20-52 lines) before
    auvctl's line. Now that line alone (and the trials' progress lines)."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, "tune", "--trials", "400", "sim.duration=4", "mlflow.log_figures=false") as proc:
        _wait(lambda: len(_runs(db)) >= 2 and "RUNNING" in _runs(db).values(), 240, "the tune run and a trial's")
        time.sleep(1.0)
        assert proc.poll() is None, "the tune ended before the signal"
        if how == "SIGTERM" or how == "SIGINT":
            os.kill(proc.pid, getattr(signal, how))
        else:
            (tracker,) = [c for c in _children(proc.pid) if _comm(c) == "auvctl-tracking"]
            os.kill(tracker, signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("trial ")]
    assert proc.returncode == (1 if how.startswith("kill") else 130), err
    assert "Traceback" not in err and "Trial " not in err and len(lines) == 1, err


@pytest.mark.live
@pytest.mark.parametrize("to_group", [False, True])
def test_stopping_submitit_chunks_prints_no_traceback(tmp_path, to_group):
    """Item 12: SIGTERM mid-chunks (executor=local_submitit): auvctl cancels the jobs, and
    each job's controller printed its KeyboardInterrupt's traceback (submitit starts it on
    auvctl's stderr; Ctrl-C to the group reaches it too). Its stderr is now the chunk folder's
    controllers.log; the terminal gets auvctl's one line, and no job outlives the command."""
    pytest.importorskip("submitit", reason="pip install -e '.[slurm]'")
    with _session(tmp_path, "eval", "eval.chunks=2", "executor=local_submitit", "eval.seeds=4000",
                  "mlflow.log_figures=false") as proc:
        _wait(lambda: list((tmp_path / "runs" / "submitit").glob("*/*_0_log.out")), 240, "the chunk jobs")
        time.sleep(2.0)
        (os.killpg if to_group else os.kill)(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err, err
        assert [line for line in err.splitlines() if line.strip()][-1].startswith("interrupted"), err
        _wait(lambda: not _processes_naming(tmp_path), 30, "every chunk job and controller gone")
    logs = list((tmp_path / "runs" / "submitit").glob("*/controllers.log"))
    assert logs, "the controllers' log"


@pytest.mark.live
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_a_parallel_multiruns_main_process_ends_every_run(tmp_path, sig):
    """To the main pid only (not its group): joblib SIGKILLs its workers, whose runs the parent
    then ends as KILLED with itself."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *SWEEP) as proc:
        _wait(lambda: list(_runs(db).values()).count("RUNNING") >= 3, 180, "the parent and two jobs' runs")
        time.sleep(1.0)
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    statuses = _runs(db)
    assert len(statuses) >= 3 and set(statuses.values()) == {"KILLED"}, statuses


@pytest.mark.live
def test_kill_9_of_a_parallel_multiruns_main_process_stops_its_workers(tmp_path):
    """The workers see their parent gone: each ends its job's run KILLED and exits at once,
    instead of running the rest of the sweep for nobody; the tracking process ends the parent."""
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *SWEEP) as proc:
        _wait(lambda: list(_runs(db).values()).count("RUNNING") >= 3, 180, "the parent and two jobs' runs")
        descendants = _children(proc.pid)
        descendants += [g for c in descendants for g in _children(c)]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        _wait(lambda: not any(_alive(p) for p in descendants), 40, "the workers to exit")
    try:
        statuses = _wait(lambda: (s := _runs(db)) and "RUNNING" not in s.values() and s, 30, "no run RUNNING")
    except AssertionError:
        raise AssertionError((_runs(db), proc.stderr.read()[-3000:])) from None
    assert len(statuses) >= 3 and set(statuses.values()) == {"KILLED"}, statuses


def _fill_up(folder: Path, *args: str, limit_bytes: int) -> subprocess.CompletedProcess:
    """Run auvctl with every file it writes capped at ``limit_bytes`` (RLIMIT_FSIZE: a full disk
    for the files that grow, the store among them)."""
    import resource

    def cap():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the cap fails instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([sys.executable, "-m", "auvctl", *args], cwd=folder, env=_env(), preexec_fn=cap,
                          capture_output=True, text=True, timeout=300)


@contextlib.contextmanager
def _tiny_tmpfs(folder: Path, size: str):
    """A tmpfs of ``size`` at ``folder`` (root only: a skip elsewhere), unmounted after."""
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True)
    if done.returncode != 0:
        pytest.skip("mounting a tmpfs needs root")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def _grow(folder: Path) -> None:
    subprocess.run(["mount", "-o", "remount,size=64m", str(folder)], check=True)


@pytest.mark.live
def test_a_store_that_cannot_grow_is_one_line_and_no_run_stays_running(tmp_path):
    first = _start(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    assert first.wait(timeout=300) == 0
    db = tmp_path / "runs" / "mlflow.db"
    done = _fill_up(tmp_path, "compare", "--seeds", "2", limit_bytes=db.stat().st_size + 4096)
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert len([line for line in done.stderr.splitlines() if line.strip()]) == 1, done.stderr
    after = _start(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    assert after.wait(timeout=300) == 0
    assert "RUNNING" not in _runs(db).values(), _runs(db)


@pytest.mark.live
def test_a_full_disk_is_one_line_and_the_next_command_ends_what_it_left(tmp_path):
    """A 2.2 MB tmpfs as the working folder (root only: elsewhere the RLIMIT_FSIZE test above
    stands in): the runs cannot even be marked ended; the next command, given room, ends them."""
    with _tiny_tmpfs(tmp_path / "tiny", "2200k") as tiny:
        compare = _start(tiny, "compare", "--seeds", "2")
        _, err = compare.communicate(timeout=300)
        assert compare.returncode == 1 and "Traceback" not in err, err
        assert len([line for line in err.splitlines() if line.strip()]) == 1, err
        left = [r for r, s in _runs(tiny / "runs" / "mlflow.db").items() if s == "RUNNING"]
        _grow(tiny)
        after = _start(tiny, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
        _, err = after.communicate(timeout=300)
        assert after.returncode == 0, err
        assert all(run_id in err for run_id in left), err
        assert "RUNNING" not in _runs(tiny / "runs" / "mlflow.db").values()


@pytest.mark.live
def test_a_disk_too_full_for_the_store_leaves_no_half_made_store(tmp_path):
    """A 1 MB tmpfs: the store (a megabyte once migrated) cannot be made. It was made in place, a
    migration cut short left a revision whose columns were half added, and every later command,
    given room, failed on it ("duplicate column name") for good. It is made whole or not at all."""
    with _tiny_tmpfs(tmp_path / "tiny", "1m") as tiny:
        first = _start(tiny, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
        _, err = first.communicate(timeout=300)
        assert first.returncode == 1 and "Traceback" not in err and "disk is full" in err, err
        assert [p.name for p in (tiny / "runs").glob("*mlflow.db*")] == []
        _grow(tiny)
        after = _start(tiny, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
        _, err = after.communicate(timeout=300)
        assert after.returncode == 0, err
        assert set(_runs(tiny / "runs" / "mlflow.db").values()) == {"FINISHED"}


# --- item 4: no hangs; item 5: a store that cannot be used is one line, exit 2 -----------------

def _one_line(done) -> str:
    """The one line a refusal says, exit 2: of a process (CompletedProcess) or of a command run in
    this process (the cli fixtures' Result)."""
    code = done.returncode if isinstance(done, subprocess.CompletedProcess) else done.exit_code
    lines = [line for line in (done.stderr + done.stdout).splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in lines[0], (code, lines)
    return lines[0]


def _run(folder: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvctl", *args], cwd=folder, env=_env(), capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.live
def test_a_server_that_answers_health_but_never_the_api_times_out(tmp_path):
    import http.server
    import threading

    class Mute(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802
            if self.path.startswith("/health"):
                self.send_response(200)
                self.end_headers()
                self.wfile.write(b"OK")
            else:
                time.sleep(3600)

        do_POST = do_GET  # noqa: N815

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Mute)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        t0 = time.monotonic()
        done = _run(tmp_path, "simulate", f"mlflow.tracking_uri=http://127.0.0.1:{server.server_port}",
                    "mlflow.timeout_s=3", "sim.duration=0.2", "mlflow.log_figures=false", timeout=120)
        elapsed = time.monotonic() - t0
    finally:
        server.shutdown()
    assert "did not answer within 3 s" in _one_line(done)
    assert elapsed < 60, elapsed


@pytest.mark.parametrize("make, said", [
    (lambda db: db.mkdir(), "not a sqlite file"),
    (lambda db: db.write_bytes(b"not a database" * 100), "not a sqlite database"),
    (lambda db: db.write_bytes(b"SQLite format 3\x00" + b"garbage" * 100), "not a sqlite database"),
])
def test_a_store_path_that_is_no_store_is_named(cli_in, tmp_path, make, said):
    (tmp_path / "runs").mkdir()
    make(tmp_path / "runs" / "mlflow.db")
    t0 = time.monotonic()
    line = _one_line(cli_in(tmp_path, "simulate", "sim.duration=0.2"))
    assert said in line and "runs/mlflow.db" in line, line
    assert time.monotonic() - t0 < 30


def test_a_store_in_a_folder_that_does_not_exist_outside_the_working_folder_is_refused(cli_in, tmp_path):
    """sqlite:////nonexistent/x.db made /nonexistent (as root) and a store there: a typo's folders
    at the root. Folders are made inside the working folder only (runs/ and below, as before)."""
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    line = _one_line(cli_in(work, "simulate", "sim.duration=0.2", f"mlflow.tracking_uri=sqlite:///{elsewhere}/x/m.db"))
    assert f"{elsewhere}/x does not exist" in line and not elsewhere.exists(), line
    done = cli_in(work, "simulate", "sim.duration=0.2", "mlflow.log_figures=false",
                  "mlflow.tracking_uri=sqlite:///stores/a/m.db")
    assert done.exit_code == 0 and (work / "stores" / "a" / "m.db").is_file(), done.output[-2000:]


@pytest.mark.live
@pytest.mark.parametrize("args, said", [
    (("eval", "--controller", "diismc", f"policy=runs:/{UNKNOWN}/policy", "--seeds", "1"), UNKNOWN),
    (("simulate", "mlflow.tracking_uri=http://someone:s3cret@127.0.0.1:9", "sim.duration=0.2"), "someone:***@"),
    (("simulate", "sim.duration=0.2"), "not a sqlite database"),
])
def test_bad_input_is_one_line_from_the_console_command_too(tmp_path, args, said):
    """What the in-process tests above check, from `python -m auvctl`: its forked processes and
    its way out included; no store created, no password echoed."""
    if said == "not a sqlite database":
        (tmp_path / "runs").mkdir()
        (tmp_path / "runs" / "mlflow.db").write_bytes(b"not a database" * 100)
    line = _one_line(_run(tmp_path, *args))
    assert said in line and "s3cret" not in line, line
    if said != "not a sqlite database":
        assert not (tmp_path / "runs" / "mlflow.db").exists()


@pytest.mark.parametrize("scheme", ["http", "mysql", "postgresql"])
def test_a_password_in_the_tracking_uri_is_never_echoed(cli_in, tmp_path, scheme):
    line = _one_line(cli_in(tmp_path, "simulate", f"mlflow.tracking_uri={scheme}://someone:s3cret@127.0.0.1:9/db",
                            "sim.duration=0.2"))
    assert "s3cret" not in line and "someone:***@127.0.0.1" in line, line


LONG = "c" * 300


@pytest.mark.parametrize("args, said", [
    # names past MLflow's limits, found after the whole compare ("Metric name exceeds 250")
    (("compare", f"controllers.iismc.name={LONG}"), "controllers.iismc.name="),
    (("simulate", "controller.name=a/b"), "controller.name='a/b': must be 1-64 letters"),
    (("simulate", "mlflow.experiment=" + "e" * 10_000), "must be at most 256 characters"),
    (("tune", "--study", LONG), "tune.study="),
    (("tune", "tune.output_dir=/proc/nope"), "tune.output_dir='/proc/nope': must be a folder auvctl can write"),
    (("simulate", "mlflow.artifact_root=/proc/nope"), "mlflow.artifact_root='/proc/nope': must be a folder"),
    (("front", "front.storage=junk://x"), "front.storage='junk://x': cannot be opened as an Optuna storage"),
    (("front", "front.storage=sqlite:////proc/nope/x.db"), "front.storage='sqlite:////proc/nope/x.db': cannot be"),
    (("train", "controller=smc"), "controller='smc': train sets the gains of the iismc law"),
    (("train", "trainer.actor_hidden=[100000,100000]"), "must be layer sizes of at most 4,096"),
    (("train", "trainer.updates_per_step=-1"), "trainer.updates_per_step=-1: must be a count"),
    (("eval", "eval.seeds=[1,1]"), "eval.seeds=[1, 1]: must list each seed once"),
    (("sweep", "controller.lam=2,3", "executor=local_submitit", "executor.submitit.timeout_min=-1"),
     "executor.submitit.timeout_min=-1: must be a whole number of minutes"),
    (("sweep", "controller.lam=2,3", "executor=local_submitit", "+executor.submitit.bogus=1"),
     "submitit refuses it: Parameter 'bogus' need to be prefixed"),
    (("eval", "eval.chunks=2", "executor=local_submitit", "executor.submitit.timeout_min=-1"),
     "executor.submitit.timeout_min=-1: must be a whole number of minutes"),
    # item 13: a yaw of 1e308 rad failed the run in the figures' tick layout (ValueError: arange)
    (("simulate", "sim.eta0=[0,0,0,0,0,1e308]"), "its angles (phi, theta, psi) in [-2 pi, 2 pi] rad"),
    (("simulate", "sim.eta0_spread=[0,0,0,0,0,1e308]"), "its angles' <= 2 pi rad"),
    # item 13: overflowing products of finite numbers printed RuntimeWarnings, then diverged
    (("simulate", "vehicle.mass=1e308"), "vehicle.mass=1e+308: the weight m g overflows"),
    (("simulate", "vehicle.rho=1e308"), "vehicle.rho=1e+308: the buoyancy rho g Delta overflows"),
    (("simulate", "vehicle.r_b=[0,0,1e308]"), "vehicle.r_b=[0.0, 0.0, 1e+308]: the hover thrust"),
    # item 13: 300 digits of steps and GiB
    (("simulate", "sim.dt=1e-308"), "sim.dt=1e-308: 2e+307 steps: a recorded episode needs ~3.22e+301 GiB"),
    # session 14's adversarial pass (exit 1, a traceback, or a hang before)
    (("simulate", "--controller", "c" * 300), "no such option 'c"),  # (ENAMETOOLONG looking for its file)
    (("report", "--out", "a" * 5000), "cannot be a file's path here (File name too long)"),
    (("simulate", "mlflow.tracking_uri=/dev/null"), "is MLflow's file store, which MLflow 3 refuses"),
    (("simulate", "mlflow.tracking_uri=sqlite:///" + "d" * 300 + "/x.db"), "cannot be opened: File name too long"),
    (("simulate", "=3"), "=3: names no key"),
    (("sweep", "controller.lam=range(0,100000000)"), "the sweep would be more than 10,000 jobs"),  # (was a hang)
    (("tune", "--trials", "1000000000000"), "n_trials=1000000000000: must be at most 1,000,000"),
    (("front", "--trials", "1000000000000"), "n_trials=1000000000000: must be at most 1,000,000"),
])
def test_what_failed_only_after_the_work_is_refused_before_any_run(cli_in, tmp_path, args, said):
    """Item 10: each of these was exit 1 and a FAILED (or RUNNING) run, sometimes after minutes
    of work. Now one line naming the key, exit 2, no store, nothing left in the folders."""
    if "submitit" in " ".join(args):
        pytest.importorskip("submitit", reason="pip install -e '.[slurm]'")
    line = _one_line(cli_in(tmp_path, *args, "sim.duration=0.2"))
    assert said in line and len(line) < 600, line
    assert not (tmp_path / "runs" / "mlflow.db").exists() and not list(Path("/proc").glob("nope*"))


@pytest.mark.parametrize("args, said", [
    (("sim.duration=1e308",), "sim.duration=1e+308: duration / dt steps overflow a float"),
    (("sim.dt=1e-308",), "sim.dt=1e-308: duration / dt steps overflow a float"),  # (20 s)
])
def test_a_step_count_past_the_float_limit_is_refused(cli_in, tmp_path, args, said):
    """Item 13: duration / dt = inf was an OverflowError (int(inf)) in the config check."""
    line = _one_line(cli_in(tmp_path, "simulate", *args))
    assert said in line, line
    assert not (tmp_path / "runs" / "mlflow.db").exists()


@pytest.mark.parametrize("extreme", ["noise.std=1e308", "noise.process_std=1e308", "sim.nu0=[1e308,0,0,0,0,0]"])
def test_numbers_near_the_float_limit_diverge_without_runtime_warnings(cli_in, tmp_path, extreme):
    """Item 13: noise of std 1e308, or a start at 1e308 m/s, printed numpy's RuntimeWarnings
    (overflow in multiply, in add) before the run said it diverged; now the run says only that."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        done = cli_in(tmp_path, "simulate", "controller=iismc", extreme, "sim.duration=0.2")
    assert done.exit_code == 0 and "diverged" in done.output, done.output[-2000:]
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert "RuntimeWarning" not in done.output


@pytest.mark.parametrize("when, said", [("check_jobs", "interrupted before any run was created"),
                                        ("run_job", "interrupted: runs ended as KILLED"),
                                        ("after_run", "interrupted after its runs had ended (they keep their status)")])
def test_an_interrupt_says_what_it_ended(cli_in, tmp_path, monkeypatch, when, said):
    """Item 13: Ctrl-C during the checks said "runs ended as KILLED" with no run created; after
    the run had FINISHED (the orphan sweep, the report) it said so too, of a run left FINISHED.
    With --json, stdout is one object that says the same."""
    from auvctl.app import launch
    from auvctl.app.jobs import evaluate

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    def interrupted_job(session, cfg_node, overrides):  # opens its run, then Ctrl-C in the middle of its work
        cfg, _ = evaluate.config_objects(cfg_node)
        with evaluate.open_job_run(session, cfg, "interrupted", overrides, {}, session.parent_run_id):
            raise KeyboardInterrupt

    if when == "check_jobs":
        monkeypatch.setattr(launch, "check_jobs", interrupted)
    elif when == "run_job":
        monkeypatch.setattr(evaluate, "single_controller_job", interrupted_job)
    else:
        monkeypatch.setattr(launch, "_say_orphans_ended", interrupted)
    done = cli_in(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false", "--json")
    assert done.exit_code == 130 and said in done.output, done.output[-2000:]
    answer = json.loads(done.output[done.output.index("{"):done.output.rindex("}") + 1])
    assert answer["status"] == "interrupted" and answer["reason"] == said and answer["command"] == "simulate"
    db = tmp_path / "runs" / "mlflow.db"
    if when == "check_jobs":
        assert not db.exists()
    else:
        assert set(_runs(db).values()) == {"KILLED" if when == "run_job" else "FINISHED"}, _runs(db)


@pytest.mark.parametrize("args, said", [
    (("tune", "tune.workers=100000", "tune.storage=journal:///runs/optuna.journal"),
     "tune.workers=100000: must be at most"),
    (("eval", "eval.chunks=100000", "executor=local_submitit"), "eval.chunks=100000: must be at most"),
    (("eval", "eval.chunks=100000"), "eval.chunks=100000: must be at most"),
    (("sweep", "--command", "simulate", "controller.lam=2,3", "--jobs", "100000"),
     "executor.jobs=100000: must be at most"),
])
def test_parallelism_past_the_machines_ceiling_is_refused_before_any_run(cli_in, tmp_path, args, said):
    """tune.workers=100000 and eval.chunks=100000 passed the checks (item 4): each worker is a
    process of this machine; refused in one line naming the ceiling and its reason, no store."""
    line = _one_line(cli_in(tmp_path, *args, "sim.duration=0.2"))
    assert said in line and "core" in line, line
    assert not (tmp_path / "runs" / "mlflow.db").exists()


def test_workers_beyond_the_work_are_not_started(cli_in, tmp_path, monkeypatch):
    """`sweep --jobs 8` with 2 jobs started 8 workers, `tune --workers 8 --trials 1` 18 processes:
    a joblib multirun gets no more workers than jobs, tune no more than trials, eval no more
    chunks than seeds."""
    import auvctl.evaluation
    from auvctl.app.jobs import tune
    started = []
    monkeypatch.setattr(tune, "run_workers", lambda *args, **kwargs: started.append(args[3]))
    done = cli_in(tmp_path, "tune", "--workers", "3", "--trials", "1", "tune.storage=journal:///runs/optuna.journal",
                  "sim.duration=0.2", "eval.seeds=1", "mlflow.log_figures=false", "--json")
    assert done.exit_code == 0 and started == [], (done.output[-800:], started)  # one trial: in this process
    chunked = auvctl.evaluation.evaluate_chunked
    monkeypatch.setattr(auvctl.evaluation, "evaluate_chunked",
                        lambda *args: started.append(args[4]) or chunked(*args))
    done = cli_in(tmp_path, "eval", "eval.seeds=2", "eval.chunks=5", "sim.duration=0.2", "mlflow.log_figures=false")
    assert done.exit_code == 0 and started == [2], (done.output[-800:], started)


@pytest.mark.parametrize("text, hidden", [
    ("postgresql://u:p4ss@db.lab:5432/mlflow", "postgresql://u:***@db.lab:5432/mlflow"),
    # a multirun job's overrides as Hydra writes them (every colon escaped), and that inside JSON
    (r"mlflow.tracking_uri=http\://u\:p4ss@127.0.0.1\:5000",
     r"mlflow.tracking_uri=http\://u\:***@127.0.0.1\:5000"),
    (r'["http\\://u\\:p4ss@h\\:1"]', r'["http\\://u\\:***@h\\:1"]'),
    ("a: 'mysql+pymysql://u:p:4ss@h/db' and http://u:p@h", "a: 'mysql+pymysql://u:***@h/db' and http://u:***@h"),
    ("http://127.0.0.1:5000/#/experiments/1, user@host, a://b", "http://127.0.0.1:5000/#/experiments/1, user@host, a://b"),
])
def test_every_written_form_of_a_uris_password_is_redacted(text, hidden):
    from auvctl.options import redact_text

    assert redact_text(text) == hidden


@pytest.mark.live
def test_read_only_runs_and_store_are_one_line(tmp_path):
    """(root only: a read-only tmpfs; root writes through file modes)"""
    with _tiny_tmpfs(tmp_path / "ro", "64m") as folder:
        assert _run(folder, "simulate", "sim.duration=0.2", "mlflow.log_figures=false").returncode == 0
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        line = _one_line(_run(folder, "simulate", "sim.duration=0.2"))
        assert "runs/" in line and "cannot be written" in line, line
        before = _runs(folder / "runs" / "mlflow.db")
        writable = tmp_path / "elsewhere"  # runs/ writable, the store not
        writable.mkdir()
        line = _one_line(_run(writable, "simulate", "sim.duration=0.2",
                              f"mlflow.tracking_uri=sqlite:///{folder}/runs/mlflow.db"))
        assert "mlflow.db" in line and "cannot be written" in line, line
        assert _runs(folder / "runs" / "mlflow.db") == before


@pytest.mark.live
def test_read_only_folders_below_runs_are_refused_before_any_run(tmp_path):
    """Item 13: runs/outputs (or runs/checkpoints for train) on a read-only mount failed the
    command only when Hydra or the trainer wrote there (OSError, exit 1). Now one line naming the
    folder, exit 2, no run; a command that does not write there is not refused."""
    assert _run(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false").returncode == 0
    db = tmp_path / "runs" / "mlflow.db"
    before = _runs(db)
    mounted = []
    try:
        for sub in ("outputs", "checkpoints"):
            folder = tmp_path / "runs" / sub
            folder.mkdir(exist_ok=True)  # (a mount over it hides what it holds)
            if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)]).returncode:
                pytest.skip("mounting a tmpfs needs root")
            mounted.append(folder)
            subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        line = _one_line(_run(tmp_path, "simulate", "sim.duration=0.2"))
        assert "runs/outputs/" in line and "cannot be written" in line, line
        line = _one_line(_run(tmp_path, "train", "--seeds", "2", "trainer.episodes=1"))
        assert "runs/checkpoints/" in line and "training checkpoints" in line, line
        if importlib.util.find_spec("submitit") is not None:  # (chunks as submitit jobs write runs/submitit)
            other = tmp_path / "other"
            folder = other / "runs" / "submitit"
            folder.mkdir(parents=True)
            subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)], check=True)
            mounted.append(folder)
            subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
            line = _one_line(_run(other, "eval", "--seeds", "2", "eval.chunks=2", "executor=local_submitit"))
            assert "executor.name='local_submitit'" in line and "runs/submitit/" in line, line
            assert not (other / "runs" / "mlflow.db").exists()
        assert _runs(db) == before
        sweep = _run(tmp_path, "sweep", "controller=iismc", "controller.lam=2,3", "sim.duration=0.2",
                     "mlflow.log_figures=false")  # (writes runs/multirun, not runs/outputs)
        assert sweep.returncode == 0, sweep.stderr[-2000:]
    finally:
        for folder in mounted:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True)


@pytest.mark.live
def test_resuming_a_run_killed_before_its_first_checkpoint_is_one_line(tmp_path):
    db = tmp_path / "runs" / "mlflow.db"
    with _session(tmp_path, *TRAIN) as proc:  # its first checkpoint only at the end
        (run_id,) = _wait(lambda: [r for r, s in _runs(db).items() if s == "RUNNING"], 120, "the training run")
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    line = _one_line(_run(tmp_path, "train", "--resume", run_id))
    assert "--resume" in line and run_id in line and "no checkpoint" in line, line


@pytest.mark.live
def test_tune_workers_whose_auvctl_is_killed_during_their_start_up_run_no_trial_for_nobody(tmp_path):
    """Issue 30.6, live: kill -9 of auvctl alone (its workers left running) as soon as its two trial
    workers are forked, while they start up (a tracker, the store, the study: seconds): they end by
    themselves, having run no more than the trial each may have begun (before: all the trials ran,
    as children of a KILLED parent)."""
    db = tmp_path / "runs" / "mlflow.db"
    args = ("tune", "--workers", "2", "--trials", "8", "sim.duration=4", "mlflow.log_figures=false",
            "tune.storage=journal:///runs/optuna.journal")
    with _session(tmp_path, *args) as proc:
        _wait(lambda: len([c for c in _children(proc.pid) if _comm(c) != "auvctl-tracking"]) >= 2, 240,
              "the two trial workers")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        _wait(lambda: not _group_alive(proc.pid), 120, "its workers and tracking process to end")
    trials = _pairs(db, "SELECT run_uuid, value FROM tags WHERE key = 'mlflow.parentRunId'")
    assert len(trials) <= 2, trials  # (one in flight per worker at most)
    after = _start(tmp_path, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    assert after.wait(timeout=300) == 0, after.stderr.read()
    assert "RUNNING" not in _runs(db).values(), _runs(db)


def _group_alive(pgid: int) -> bool:
    """A process of group ``pgid`` is still running (zombies aside: PID 1 may not reap them)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":  # (state, ppid, pgrp after the name)
            return True
    return False


def _trial_states(db: Path) -> dict[int, str]:
    """Optuna trial number -> state."""
    return _pairs(db, "SELECT number, state FROM trials")


@pytest.mark.live
def test_a_trial_killed_mid_tune_is_failed_by_the_next_tune(tmp_path):
    optuna_db = tmp_path / "runs" / "optuna.db"
    args = ("tune", "--trials", "50", "eval.seeds=20", "mlflow.log_figures=false")
    # a trial under way: RUNNING and tagged with its owner (a kill in the moment between Optuna
    # creating a trial and the objective tagging it leaves an untagged RUNNING trial, which no
    # later tune can judge: the README's known gaps)
    owned = ("SELECT t.number, t.state FROM trials t JOIN trial_user_attributes a ON a.trial_id = t.trial_id "
             "WHERE t.state = 'RUNNING' AND a.key = 'auvctl.owner'")
    with _session(tmp_path, *args) as proc:
        (number,) = _wait(lambda: list(_pairs(optuna_db, owned)), 180, "a running trial")
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert _trial_states(optuna_db)[number] == "RUNNING"
    again = _run(tmp_path, "tune", "--trials", "1", "eval.seeds=20", "mlflow.log_figures=false")
    assert again.returncode == 0, again.stderr
    said = [line for line in again.stderr.splitlines() if "left RUNNING" in line and "trial" in line]
    assert len(said) == 1 and str(number) in said[0], again.stderr
    assert _trial_states(optuna_db)[number] == "FAIL"
    assert "RUNNING" not in _runs(tmp_path / "runs" / "mlflow.db").values()  # (the parent: ended by the next command)


def test_without_procfs_a_live_owner_is_not_gone(monkeypatch):
    """(macOS has no /proc: the kernel is asked instead, and a live pid is never ended)"""
    from auvctl.tracking import owner as owners

    real = os.path.exists
    monkeypatch.setattr(owners.os.path, "exists", lambda p: False if str(p).startswith("/proc") else real(p))
    host = owners.owner().split(":")[0]
    assert not owners.is_gone(f"{host}:{os.getpid()}:")
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    assert owners.is_gone(f"{host}:{done.pid}:")


def _open_study_storage(url: str, barrier, answers) -> None:
    from auvctl.app.jobs.studies import open_storage

    barrier.wait()
    try:
        open_storage(url)
        answers.put("ok")
    except Exception as exc:  # noqa: BLE001 - what went wrong is the answer
        answers.put(f"{type(exc).__name__}: {str(exc).splitlines()[0]}")


def test_a_fresh_optuna_store_opened_by_six_processes_at_once_is_made_once(tmp_path):
    """tune and front on a fresh folder failed with "table study_directions already exists": Optuna
    creates a new sqlite store's tables unlocked. Six processes open one fresh store at once, three
    times over (before the lock, 6 of 8 such tries had a failure); every one opens it."""
    import multiprocessing

    import optuna  # noqa: F401 - imported once, before the fork

    ctx = multiprocessing.get_context("fork")
    for attempt in range(3):
        url = f"sqlite:///{tmp_path}/try{attempt}/runs/optuna.db"
        barrier, answers = ctx.Barrier(6), ctx.Queue()
        workers = [ctx.Process(target=_open_study_storage, args=(url, barrier, answers)) for _ in range(6)]
        for worker in workers:
            worker.start()
        said = [answers.get(timeout=120) for _ in workers]
        for worker in workers:
            worker.join(timeout=60)
        assert said == ["ok"] * 6, said


@pytest.mark.parametrize("args, said", [
    (("simulate", "--seed", "1e30"), "--seed='1e30': Input should be a valid integer"),
    (("sweep", "--jobs=0"), "--jobs='0': Input should be greater than or equal to 1"),
    (("ui", "--port", "abc"), "--port='abc': Input should be a valid integer"),
    (("evall",), "No such command 'evall'. Did you mean 'eval'?"),
])
def test_a_usage_error_of_the_console_command_is_one_line(tmp_path, args, said):
    """Item 13: click's usage errors were three lines (the usage, a hint, the error), naming no value."""
    line = _one_line(_run(tmp_path, *args))
    assert line.startswith("error: ") and said in line and "--help" in line, line


def test_a_ray_sweep_is_checked_without_submitit_installed(monkeypatch):
    """A review: the submitit launchers' check imported submitit first, so a Ray sweep without the
    slurm extra ended in ModuleNotFoundError (exit 1)."""
    from auvctl.app.executors import check_executor
    from auvctl.compose import compose_config

    monkeypatch.setitem(sys.modules, "submitit", None)  # (an import of it now raises ImportError)
    refused = check_executor(compose_config("eval", ["executor=ray"]).executor)
    assert refused is None or refused[0] == "executor.name" and "auvctl[ray]" in refused[2]
