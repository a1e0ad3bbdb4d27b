"""MLflow calls made by the tracking process: the same runs as in-process, errors that come
back with their type, and no run left RUNNING when the CLI process is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from contextlib import nullcontext
from pathlib import Path

import pandas as pd
import pytest

from auvctl import tracking
from auvctl.tracking.owner import OWNER_TAG
from auvctl.tracking.process import RemoteRun


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory) -> Path:
    """One store for the module: creating a sqlite store costs seconds."""
    return tmp_path_factory.mktemp("tracking")


@pytest.fixture()
def store(store_dir, monkeypatch) -> str:
    monkeypatch.chdir(store_dir)
    return f"sqlite:///{store_dir}/mlflow.db"


def client(uri: str):
    import mlflow

    return mlflow.MlflowClient(uri)


def _log_everything(run, tmp_path: Path) -> None:
    run.log_params({"a.b": 1, "c": [1, 2]})
    run.log_metrics({"x.std": 0.5, "nan_is_dropped": float("nan")})
    run.set_tags({"status": "completed"})
    run.log_text("hello", "notes/hello.txt")
    run.log_table(pd.DataFrame({"std": [0.1, 0.2]}, index=pd.Index(["x", "y"], name="channel")), "tables/t")
    (tmp_path / "fig.png").write_bytes(b"png")
    run.log_files([tmp_path / "fig.png"], "figures")


def _snapshot(uri: str, run_id: str) -> dict:
    c = client(uri)
    run = c.get_run(run_id)
    # (the owner tag names the process that wrote the run: the tracking process, where it is forked)
    assert run.data.tags.get(OWNER_TAG, "").count(":") == 3
    tags = {k: v for k, v in run.data.tags.items() if not k.startswith("mlflow.") and k != OWNER_TAG}
    artifacts = sorted(a.path for folder in ("notes", "tables", "figures") for a in c.list_artifacts(run_id, folder))
    return {"status": run.info.status, "params": run.data.params, "metrics": run.data.metrics, "tags": tags,
            "artifacts": artifacts}


def test_remote_run_logs_what_a_local_run_logs(store, tmp_path):
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Run(experiment, "local", {"command": "test"}) as local:
        _log_everything(local, tmp_path)
    with tracking.Tracker.forked() as tracker:
        assert tracker.open_experiment(store, "test", str(tmp_path / "artifacts")) == experiment
        with tracker.open_run(experiment, "remote", {"command": "test"}) as remote:
            assert isinstance(remote, RemoteRun)
            _log_everything(remote, tmp_path)
    assert _snapshot(store, remote.run_id) == _snapshot(store, local.run_id)
    assert _snapshot(store, remote.run_id)["status"] == "FINISHED"


@pytest.mark.parametrize("remote", [False, True])
def test_a_staged_run_logs_what_an_unstaged_run_logs(store, tmp_path, remote):
    """Staged: everything gathered and written at the end; the same params, metrics, tags,
    artifacts, and tables that mlflow's own load_table finds."""
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Run(experiment, "direct", {"command": "test"}) as direct:
        _log_everything(direct, tmp_path)
    with tracking.Tracker.forked() if remote else nullcontext(tracking.Tracker()) as tracker:
        with tracker.open_run(experiment, "staged", {"command": "test"}, staged=True) as staged:
            _log_everything(staged, tmp_path)
            assert client(store).get_run(staged.run_id).data.params == {}  # nothing written yet
    assert _snapshot(store, staged.run_id) == _snapshot(store, direct.run_id)
    table = client(store).load_table(experiment, "tables/t.json", run_ids=[staged.run_id])
    assert table.to_dict("list") == {"channel": ["x", "y"], "std": [0.1, 0.2]}


def test_a_staged_run_that_dies_is_written_and_ended_killed(store, tmp_path):
    """Ctrl-C before the end: what was staged is still written, the run ends KILLED."""
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with pytest.raises(KeyboardInterrupt), tracking.Run(experiment, "staged", {}, staged=True) as run:
        run.log_metrics({"x.std": 0.5})
        run.log_text("partial", "notes/partial.txt")
        raise KeyboardInterrupt
    logged = client(store).get_run(run.run_id)
    assert (logged.info.status, logged.data.tags["reason"]) == ("KILLED", "interrupted")
    assert logged.data.metrics == {"x.std": 0.5}
    assert [a.path for a in client(store).list_artifacts(run.run_id, "notes")] == ["notes/partial.txt"]


@pytest.mark.parametrize("ending", ["exception", "fail", "interrupt"])
def test_remote_run_ends_as_a_local_one(store, tmp_path, ending):
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        run = None
        with pytest.raises((ValueError, KeyboardInterrupt)) if ending != "fail" else nullcontext():
            with tracker.open_run(experiment, ending, {}) as run:
                if ending == "exception":
                    raise ValueError("bad gain")
                if ending == "interrupt":
                    raise KeyboardInterrupt
                run.fail("diverged at 4.3 s")
    logged = client(store).get_run(run.run_id)
    expected = {"exception": ("FAILED", "ValueError: bad gain"), "fail": ("FAILED", "diverged at 4.3 s"),
                "interrupt": ("KILLED", "interrupted")}[ending]
    assert (logged.info.status, logged.data.tags["reason"]) == expected


def test_an_error_in_the_tracking_process_comes_back_with_its_type(store, tmp_path):
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        with tracker.open_run(experiment, "errors", {}) as run:
            with pytest.raises(ValueError, match="not a Run method"):
                tracker.process.call("run", run.run_id, "__del__", ())
            run.log_metrics({"after": 1.0})  # the process is still serving
    assert client(store).get_run(run.run_id).data.metrics == {"after": 1.0}


def test_metrics_are_posted_and_an_error_they_meet_is_raised_by_the_next_call(store, tmp_path):
    """A training run's metrics go without waiting for the answer; what went wrong still surfaces."""
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        worker = tracker.process
        with tracker.open_run(experiment, "posted", {}) as run:
            for step in range(50):
                run.log_metrics({"x": float(step)}, step=step)  # (none waited for)
            worker.post("run", run.run_id, "__del__", ())  # refused in the worker: not a Run method
            with pytest.raises(ValueError, match="not a Run method"):
                run.set_tags({"next": "call"})
            run.set_tags({"after": "it"})  # said once, then the calls go on
    logged = client(store).get_run(run.run_id)
    assert logged.data.metrics == {"x": 49.0} and logged.info.status == "FINISHED"
    assert len(client(store).get_metric_history(run.run_id, "x")) == 50


def test_a_call_interrupted_before_its_answer_does_not_shift_the_answers(store, tmp_path):
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        worker = tracker.process
        with tracker.open_run(experiment, "interrupted", {}) as run:
            worker._send("run", (run.run_id, "log_metrics", ({"lost": 1.0},)), object())  # as if Ctrl-C
            # struck while waiting for that answer: nobody waits for it any more
            assert worker.call("prepare_store", store, "test", str(tmp_path / "artifacts")) == experiment
    assert client(store).get_run(run.run_id).info.status == "FINISHED"


def test_a_call_sent_ahead_is_collected_by_the_same_call_later(store, tmp_path):
    artifacts = str(tmp_path / "artifacts")
    experiment = tracking.prepare_store(store, "test", artifacts)
    with tracking.Tracker.forked() as tracker:
        worker = tracker.process
        tracker.expect_experiment(store, "test", artifacts)
        with tracker.open_run(experiment, "meanwhile", {}) as run:  # its answer comes after the one sent ahead
            run.log_metrics({"x": 1.0})
        assert worker._ahead  # read on the way, kept for its caller
        assert tracker.open_experiment(store, "test", artifacts) == experiment
        assert not worker._ahead and not worker._outstanding
        nobody = "http://127.0.0.1:9"  # an error sent ahead comes back to its caller, with its type
        tracker.expect_experiment(nobody, "test", artifacts)
        with pytest.raises(tracking.TrackingError, match="unreachable"):
            tracker.open_experiment(nobody, "test", artifacts)
    assert client(store).get_run(run.run_id).info.status == "FINISHED"


def test_runs_the_parent_never_saw_are_ended_when_the_process_closes(store, tmp_path):
    """Ctrl-C while the parent waited for a run to open: the run exists only in the tracking
    process, which ends it KILLED when it is closed."""
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        run_id, _ = tracker.process.call("open", experiment, "orphan", {}, None, None)
    logged = client(store).get_run(run_id)
    assert (logged.info.status, logged.data.tags["reason"]) == ("KILLED", "interrupted")


def test_the_tracking_process_leaves_signals_to_its_parent(store, tmp_path):
    """SIGTERM, SIGINT or SIGHUP (to the group: a terminal, `kill -- -PGID`) are the parent's to
    handle: it ends the runs KILLED. Were the tracking process to end them too and leave, the
    parent would find it gone and end them FAILED."""
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    with tracking.Tracker.forked() as tracker:
        worker = tracker.process
        with tracker.open_run(experiment, "signalled", {}) as run:
            for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                os.kill(worker._process.pid, signum)
            time.sleep(0.5)
            run.set_tags({"still": "serving"})
    logged = client(store).get_run(run.run_id)
    assert logged.info.status == "FINISHED" and logged.data.tags["still"] == "serving"


@pytest.fixture()
def silent_server():
    """http://127.0.0.1:<port> of a socket that takes connections (the kernel's backlog) and never
    answers: a tracking server stuck for good."""
    import socket

    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(64)
        yield f"http://127.0.0.1:{listener.getsockname()[1]}"


def _slowed(monkeypatch, seconds: float, busy: bool) -> None:
    """The worker's prepare_store takes ``seconds`` more: idle (sleeping, as on a lock or a
    socket) or busy (computing, as a process starved on a loaded machine still gets slices)."""
    from auvctl.tracking import process

    real = process.prepare_store

    def slow(uri, *args):
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            if not busy:
                time.sleep(left)
        return real(uri, *args) if uri.startswith("sqlite") else "0"

    monkeypatch.setattr(process, "prepare_store", slow)  # (the worker is forked after this)


@pytest.mark.parametrize("busy", [False, True])
def test_a_local_stores_call_is_waited_for_past_the_timeout(store, tmp_path, monkeypatch, busy):
    """A loaded machine makes a sqlite call slow, not broken: it is waited for as long as the
    tracking process lives, however short mlflow.timeout_s, even while it spends no CPU."""
    artifacts = str(tmp_path / "artifacts")
    experiment = tracking.prepare_store(store, "test", artifacts)
    _slowed(monkeypatch, 2.0, busy)
    with tracking.Tracker.forked() as tracker:
        tracker.process.timeout_s = 0.2
        t0 = time.monotonic()
        assert tracker.open_experiment(store, "test", artifacts) == experiment
        assert time.monotonic() - t0 > 2.0
        with tracker.open_run(experiment, "slow store", {}) as run:
            run.set_tags({"after": "it"})
    assert client(store).get_run(run.run_id).info.status == "FINISHED"


def test_ctrl_c_interrupts_a_wait_that_has_no_timeout(store, tmp_path, monkeypatch):
    """Waited for as long as it takes, a local call is still cut short by Ctrl-C; the answer it
    left in the pipe is not taken for the next call's."""
    import threading

    artifacts = str(tmp_path / "artifacts")
    experiment = tracking.prepare_store(store, "test", artifacts)
    _slowed(monkeypatch, 2.0, busy=False)
    class CtrlC(Exception):  # (what the CLI's handler raises, KeyboardInterrupt, would end pytest's session
        pass                 # were it to strike elsewhere)

    def handler(signum, frame):
        raise CtrlC

    previous = signal.signal(signal.SIGINT, handler)
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    try:
        with tracking.Tracker.forked() as tracker:
            tracker.process.timeout_s = 0.2
            timer.start()
            t0 = time.monotonic()
            with pytest.raises(CtrlC):
                tracker.open_experiment(store, "test", artifacts)
            assert time.monotonic() - t0 < 1.9
            with tracker.open_run(experiment, "after ctrl-c", {}) as run:
                pass
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert client(store).get_run(run.run_id).info.status == "FINISHED"


def test_a_remote_stores_call_is_waited_for_while_the_process_works(tmp_path, monkeypatch):
    """A remote store's call that outlives mlflow.timeout_s while the tracking process spends CPU
    (starved, or working) is waited for: it shows signs of life."""
    _slowed(monkeypatch, 2.0, busy=True)
    with tracking.Tracker.forked() as tracker:
        tracker.process.timeout_s = 0.3
        assert tracker.open_experiment("http://127.0.0.1:9", "test", str(tmp_path)) == "0"


def test_a_remote_store_that_never_answers_times_out(silent_server, tmp_path):
    """The process blocked on the socket of a server that accepts and never answers spends no
    CPU: mlflow.timeout_s after its last sign of life the call fails, and so do the later ones."""
    with tracking.Tracker.forked() as tracker:
        worker = tracker.process
        worker.timeout_s = 1.0
        t0 = time.monotonic()
        with pytest.raises(tracking.TrackingError, match=r"at http://127.0.0.1:\d+ did not answer within 1 s"):
            tracker.open_experiment(silent_server, "test", str(tmp_path))  # (its reach check waits 5 s)
        assert time.monotonic() - t0 < 30  # (the process loads MLflow first: alive, and busy)
        worker._process.join(timeout=10)
        assert not worker._process.is_alive()
        with pytest.raises(tracking.TrackingError, match="did not answer"):
            tracker.end_orphaned_runs(silent_server)


def test_without_proc_a_remote_store_has_the_timeout_alone(tmp_path, monkeypatch):
    """No /proc (macOS): no sign of life to read, a remote call gets mlflow.timeout_s, no more."""
    from auvctl.tracking import process

    _slowed(monkeypatch, 30.0, busy=True)
    monkeypatch.setattr(process, "cpu_time", lambda pid: None)
    with tracking.Tracker.forked() as tracker:
        tracker.process.timeout_s = 0.5
        t0 = time.monotonic()
        with pytest.raises(tracking.TrackingError, match="did not answer within 0.5 s"):
            tracker.open_experiment("http://127.0.0.1:9", "test", str(tmp_path))
        assert time.monotonic() - t0 < 10


@pytest.mark.parametrize("uri", ["sqlite:///{store_dir}/mlflow.db", "http://127.0.0.1:9"])
def test_a_dead_tracking_process_is_said_at_once_though_its_pipe_stays_open(store_dir, tmp_path, monkeypatch,
                                                                             uri):
    """The process died while a child it forked holds its end of the pipe (no EOF comes): the
    call waiting for it says so within a slice, not after mlflow.timeout_s nor never."""
    from auvctl.tracking import process

    holder = tmp_path / "holder.pid"

    def die(*args):
        child = os.fork()
        if child == 0:
            time.sleep(60)
            os._exit(0)
        holder.write_text(str(child))
        os._exit(3)

    monkeypatch.setattr(process, "prepare_store", die)
    try:
        with tracking.Tracker.forked() as tracker:
            tracker.process.timeout_s = 600.0
            t0 = time.monotonic()
            with pytest.raises(tracking.TrackingError, match=r"tracking process ended unexpectedly \(exit code 3\)"):
                tracker.open_experiment(uri.format(store_dir=store_dir), "test", str(tmp_path))
            assert time.monotonic() - t0 < 30
    finally:
        if holder.exists():
            os.kill(int(holder.read_text()), signal.SIGKILL)


def test_opt_out_makes_the_calls_in_process(store, monkeypatch):
    monkeypatch.setenv(tracking.PROCESS_ENV, "0")
    with tracking.Tracker.forked() as tracker:
        assert tracker.process is None


@pytest.mark.live
def test_killed_cli_process_leaves_no_run_running(store, tmp_path):
    """kill -9 of the process that holds a run: the tracking process sees the pipe close and
    ends the run as KILLED."""
    script = textwrap.dedent(f"""
        import time
        from auvctl import tracking
        with tracking.Tracker.forked() as tracker:
            experiment = tracker.open_experiment({store!r}, "test", {str(tmp_path / "artifacts")!r})
            with tracker.open_run(experiment, "doomed", {{}}) as run:
                print(run.run_id, flush=True)
                time.sleep(600)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, stdout=subprocess.PIPE, text=True)
    try:
        run_id = proc.stdout.readline().strip()
        assert run_id, "the script never opened its run"
        assert client(store).get_run(run_id).info.status == "RUNNING"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 30
    while client(store).get_run(run_id).info.status == "RUNNING" and time.monotonic() < deadline:
        time.sleep(0.2)
    logged = client(store).get_run(run_id)
    assert logged.info.status == "KILLED"
    assert logged.data.tags["reason"] == "the auvctl process was killed"


def test_a_staged_run_whose_writes_fail_is_not_finished(store, tmp_path, monkeypatch):
    experiment = tracking.prepare_store(store, "test", str(tmp_path / "artifacts"))
    run = tracking.Run(experiment, "unwritable", {}, staged=True)
    run.log_metrics({"x.std": 0.5})

    def refuse(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(run._client, "log_batch", refuse)
    with pytest.raises(OSError, match="disk full"):
        run.end(None)
    logged = client(store).get_run(run.run_id)
    assert logged.info.status == "FAILED" and "disk full" in logged.data.tags["reason"]


def test_a_fetcher_reads_the_store_it_was_given_and_creates_none(tmp_path, monkeypatch):
    from auvctl.errors import ArtifactError

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    fetch = tracking.artifact_fetcher(f"sqlite:///{tmp_path}/elsewhere/mlflow.db")
    with pytest.raises(ArtifactError, match="no store at .*elsewhere"):
        fetch("runs:/0123/policy")
    with pytest.raises(ArtifactError, match="no store at runs/mlflow.db"):  # None: the default store
        tracking.artifact_fetcher(None)("runs:/0123/policy")
    assert list(tmp_path.iterdir()) == []


def test_a_multiruns_children_left_running_end_killed_once_its_launcher_returns(tmp_path):
    """A child still RUNNING when every job has returned was left by a dead job process (a Ray
    worker killed mid-job, its job then run again): ended KILLED with the reason; the parent and
    the other children are left as they are."""
    import mlflow

    from auvctl.tracking.store import UNFINISHED_REASON, end_unfinished_children

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    tracking.create_store(uri)
    client = mlflow.MlflowClient(uri)
    experiment = client.create_experiment("e")
    parent = client.create_run(experiment).info.run_id
    left = client.create_run(experiment, tags={"mlflow.parentRunId": parent}).info.run_id
    done = client.create_run(experiment, tags={"mlflow.parentRunId": parent}).info.run_id
    client.set_terminated(done, "FINISHED")
    other = client.create_run(experiment).info.run_id  # running, but no child of this parent
    assert end_unfinished_children(uri, parent) == [left]
    assert client.get_run(left).info.status == "KILLED"
    assert client.get_run(left).data.tags["reason"] == UNFINISHED_REASON
    assert [client.get_run(r).info.status for r in (parent, done, other)] == ["RUNNING", "FINISHED", "RUNNING"]


def test_a_multiruns_job_runs_are_read_newest_first_with_their_job_numbers(tmp_path):
    import mlflow

    from auvctl.tracking.store import job_runs

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    tracking.create_store(uri)
    client = mlflow.MlflowClient(uri)
    experiment = client.create_experiment("e")
    parent = client.create_run(experiment).info.run_id
    first = client.create_run(experiment, start_time=1000, tags={"mlflow.parentRunId": parent, "job": "1"}).info.run_id
    client.set_terminated(first, "KILLED")
    retry = client.create_run(experiment, start_time=2000, tags={"mlflow.parentRunId": parent, "job": "1"}).info.run_id
    client.set_terminated(retry, "FINISHED")
    untagged = client.create_run(experiment, start_time=1500, tags={"mlflow.parentRunId": parent}).info.run_id
    client.create_run(experiment, tags={"mlflow.parentRunId": retry, "job": "1"})  # a grandchild: not a job's run
    assert job_runs(uri, parent) == [(retry, "1", "FINISHED"), (untagged, None, "RUNNING"), (first, "1", "KILLED")]


def test_a_logged_table_keeps_every_digit_of_tiny_and_huge_numbers():
    """pandas' to_json keeps 10 decimals (1.23e-9 would read back as 1e-9): the table's JSON keeps
    each float whole, NaN as null, and reads back with MLflow's own reader."""
    import json as json_

    from auvctl.tracking.run import _split_json

    frame = pd.DataFrame({"channel": ["x", "y"], "std": [1.2345678901234567e-9, 12345678.901234567],
                          "flag": [True, False], "n": [3, 4], "nan": [float("nan"), 1.5]})
    loaded = json_.loads(_split_json(frame))
    assert loaded["columns"] == ["channel", "std", "flag", "n", "nan"]
    assert loaded["data"] == [["x", 1.2345678901234567e-9, True, 3, None], ["y", 12345678.901234567, False, 4, 1.5]]


def test_a_signal_another_thread_takes_mid_message_is_raised_after_the_message():
    """A CI hang (train, SIGTERM to its group): the pipe's messages are sent with the signals
    blocked in the main thread, but a signal taken by another thread (torch's, numba's) still runs
    the CLI's handler in the main thread, mid-message: KeyboardInterrupt between a message's
    header and its body, the pipe desynchronised, both ends waiting for ever. The handler now
    defers it to the message's end. (The handler is called here as the main thread runs it then.)"""
    from auvctl.app.launch import _interrupt
    from auvctl.tracking.process import _signals_held
    from auvctl.tracking.run import Interrupt

    interrupt = Interrupt()
    through = False
    with pytest.raises(KeyboardInterrupt):
        with _signals_held(interrupt):
            with _signals_held(interrupt):  # (nested: raised at the outer end)
                _interrupt(interrupt, 15, None)
            _interrupt(interrupt, 15, None)  # (the same stop again)
            through = True
    assert through and interrupt.requested and not interrupt.deferred and interrupt.critical == 0
    with pytest.raises(KeyboardInterrupt):  # outside a message: at once, as before
        _interrupt(Interrupt(), 15, None)
