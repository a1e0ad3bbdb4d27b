"""A Monte-Carlo evaluation split into chunks run in other processes: the same statistics, seed
for seed, as one batched call."""

from __future__ import annotations

import contextlib
import functools
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from auvctl.app.executors import local_map
from auvctl.compose import compose_config
from auvctl.control import build_controller
from auvctl.evaluation import evaluate, evaluate_chunked, split_seeds
from auvctl.sim import Scenario


def test_the_seeds_split_into_balanced_consecutive_chunks():
    seeds = list(range(10))
    parts = split_seeds(seeds, 3)
    assert parts == [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert split_seeds([5, 9], 4) == [[5], [9]]  # never an empty chunk
    assert split_seeds(seeds, 1) == [seeds]


@pytest.mark.live
@pytest.mark.parametrize("law", ["smc", "iismc", "diismc"])
def test_chunks_in_other_processes_equal_one_batched_call(law):
    cfg = compose_config("eval", [f"controller={law}", "sim.duration=1", "eval.seeds=7"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    seeds = cfg.eval.seed_list()
    whole = evaluate(scenario, controller, seeds, law)
    chunked = evaluate_chunked(scenario, controller, seeds, law, 3, local_map)
    assert chunked.seeds == whole.seeds and chunked.batch.status == whole.batch.status
    np.testing.assert_array_equal(chunked.batch.n_samples, whole.batch.n_samples)
    if law == "diismc":  # the policy's matmul (OpenBLAS) rounds a row by the batch's size: 1e-15 apart
        equal = functools.partial(np.testing.assert_allclose, rtol=1e-12, atol=1e-12)
    else:
        equal = np.testing.assert_array_equal
    equal(chunked.batch.error_stats, whole.batch.error_stats)
    equal(chunked.batch.control_stats, whole.batch.control_stats)
    equal(chunked.summary()["mean_std_12"], whole.summary()["mean_std_12"])
    equal(chunked.episode.eta, whole.episode.eta)  # seed 0, for the figures


def test_eval_with_chunks_reports_what_eval_without_reports(cli):
    args = ("eval", "--controller", "iismc", "--seeds", "5", "sim.duration=1", "mlflow.log_figures=false", "--json")
    plain = json.loads(cli(*args).stdout)["runs"][0]["controllers"]["iismc"]
    chunked = json.loads(cli(*args, "eval.chunks=2").stdout)["runs"][0]["controllers"]["iismc"]
    # (equal here; on a clone whose kernels were first compiled during the tests, not by `make
    # install`, the chunk processes once gave values 1e-16 apart: another compiled variant)
    assert chunked["seeds"] == plain["seeds"]
    for channel, stats in plain["channels"].items():
        for stat, value in stats.items():
            assert chunked["channels"][channel][stat] == pytest.approx(value, rel=1e-12, abs=1e-15), (channel, stat)
    for key in ("pose_rms", "mean_std_12", "effort", "chattering"):
        assert chunked["summary"][key] == pytest.approx(plain["summary"][key], rel=1e-12)


@pytest.mark.live
def test_chunks_as_submitit_jobs_equal_one_batched_call(tmp_path):
    """executor=local_submitit: the chunks as submitit jobs (the SLURM path, on this machine:
    pickled calls, a job process each, result pickles read back), merged seed for seed."""
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    from auvctl.app.executors import chunk_map

    cfg = compose_config("eval", ["controller=iismc", "sim.duration=1", "eval.seeds=5"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    whole = evaluate(scenario, controller, cfg.eval.seed_list(), "iismc")
    executor = compose_config("eval", ["executor=local_submitit", "executor.submitit.timeout_min=5"]).executor
    with chunk_map(executor, tmp_path, 2) as map_chunks:
        chunked = evaluate_chunked(scenario, controller, cfg.eval.seed_list(), "iismc", 2, map_chunks)
    np.testing.assert_array_equal(chunked.batch.error_stats, whole.batch.error_stats)
    np.testing.assert_array_equal(chunked.batch.control_stats, whole.batch.control_stats)
    assert len(list((tmp_path / "submitit").glob("*/*_log.out"))) == 2  # two jobs ran (their pickles then removed)
    assert not list((tmp_path / "submitit").glob("*/*.pkl"))


@pytest.mark.live
def test_eval_on_submitit_jobs_from_the_cli(cli, workdir):
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    args = ("eval", "--controller", "smc", "--seeds", "4", "sim.duration=1", "mlflow.log_figures=false", "--json")
    plain = json.loads(cli(*args).stdout)["runs"][0]["controllers"]["smc"]
    result = cli(*args, "eval.chunks=2", "executor=local_submitit", "executor.submitit.timeout_min=5")
    chunked = json.loads(result.stdout)["runs"][0]["controllers"]["smc"]
    assert chunked["summary"]["mean_std_12"] == plain["summary"]["mean_std_12"]
    assert len(list((workdir / "runs" / "submitit").glob("*/*_log.out"))) == 2


@pytest.mark.parametrize(("override", "message"), [
    (("eval.chunks=0",), "eval.chunks=0: must be a count >= 1"),
    (("eval.chunks=2", "executor=local_submitit", "executor.submitit.timeout_min=ten"),
     "executor.submitit.timeout_min='ten': must be a whole number of minutes >= 1"),
    (("eval.chunks=2", "executor=local_submitit", "+executor.submitit.mem_gb=lots"),
     "executor.submitit.mem_gb='lots': must be a number > 0"),
    (("eval.chunks=2", "executor=local_submitit", "+executor.submitit.name=mine"),
     "executor.submitit.name='mine': is auvctl's"),
    (("executor.name=dask",), "executor.name='dask': must be one of local, ray, slurm, local_submitit"),
    (("executor=dask",), "executor=dask: no such option"),
    (("eval.chunks=2", "executor=slurm"), "executor.name='slurm': needs a SLURM cluster: srun is not on PATH"),
    (("eval.chunks=2", "executor=local_submitit", "+executor.submitit.queue=x"),
     "submitit refuses it: Parameter 'queue' need to be prefixed by an executor name"),
    (("eval.executor=ray",), "eval.executor=ray: where work runs is the executor group now: executor=ray"),
])
def test_bad_chunking_is_refused_in_one_line(cli, workdir, monkeypatch, override, message):
    if "submitit" in " ".join(override) or "slurm" in " ".join(override):
        pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    monkeypatch.setenv("PATH", str(Path(sys.executable).parent))  # (no srun here, wherever this runs)
    before = sorted((workdir / "runs").rglob("*"))
    result = cli("eval", "--seeds", "3", *override)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1 and message in lines[0], result.output
    assert sorted((workdir / "runs").rglob("*")) == before  # no run, no output folder, no job


@pytest.mark.live
@pytest.mark.parametrize("signum", [9, 15])
def test_killing_auvctl_ends_its_submitit_chunk_jobs(tmp_path, signum):
    """kill -9 (nobody left to read a result) or SIGTERM (the interrupt cancels them) of auvctl
    mid-evaluation: the local submitit jobs end with it, though the kernel holds their GIL."""
    import os
    import signal
    import subprocess
    import sys
    import time

    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "eval", "eval.seeds=40000", "sim.duration=20",
                               "eval.chunks=2", "executor=local_submitit"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline, jobs = time.monotonic() + 120, []
        while len(jobs) < 2:  # both jobs started (not a job and its watcher, a fork with its command line)
            assert auvctl.poll() is None and time.monotonic() < deadline, "the chunk jobs never started"
            time.sleep(0.5)
            found = subprocess.run(["pgrep", "-f", f"submitit.core._submit {tmp_path}"], capture_output=True,
                                   text=True).stdout.split()
            jobs = [pid for pid in found if _parent(pid) not in found]
        time.sleep(1)  # into the kernel
        os.kill(auvctl.pid, signum)
        auvctl.wait(timeout=60)
        deadline = time.monotonic() + 10  # (a job deaf to its cancel would run ~20 s more)
        while subprocess.run(["pgrep", "-f", f"submitit.core._submit {tmp_path}"], capture_output=True).returncode == 0:
            assert time.monotonic() < deadline, "submitit's chunk jobs outlived auvctl"
            time.sleep(0.5)
    finally:
        try:
            os.killpg(auvctl.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _statuses(db) -> list[str]:
    import sqlite3

    with sqlite3.connect(db) as con:
        return [status for (status,) in con.execute("SELECT status FROM runs")]


def _status_of(db, run_id: str) -> str:
    import sqlite3

    with sqlite3.connect(db) as con:
        return con.execute("SELECT status FROM runs WHERE run_uuid = ?", (run_id,)).fetchone()[0]


def _params(db) -> int:
    import sqlite3

    with sqlite3.connect(db) as con:
        return con.execute("SELECT count(*) FROM params").fetchone()[0]


def _spawned_children(pid: int) -> list[int]:
    """The multiprocessing workers ``pid`` spawned (their command line: spawn_main)."""
    from pathlib import Path

    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return [c for c in found if b"spawn_main" in _cmdline(c)]


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read()
    except OSError:
        return b""


@pytest.mark.live
@pytest.mark.parametrize("signum", [9, 15])
def test_killing_auvctl_ends_its_local_chunk_processes(tmp_path, signum):
    """kill -9 or SIGTERM of auvctl mid-evaluation on executor=local: the chunk processes
    (each minutes into the kernel) end within seconds, and so does auvctl on SIGTERM."""
    import os
    import signal
    import subprocess
    import sys
    import time

    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "eval", "eval.seeds=40000", "sim.duration=20",
                               "eval.chunks=2", "mlflow.log_figures=false"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline, workers = time.monotonic() + 180, []
        while len(workers) < 2:
            assert auvctl.poll() is None and time.monotonic() < deadline, "the chunk processes never started"
            time.sleep(0.5)
            workers = _spawned_children(auvctl.pid)
        time.sleep(8)  # their imports done, into the kernel
        assert all(_cmdline(w) for w in workers)
        os.kill(auvctl.pid, signum)
        t0 = time.monotonic()
        auvctl.wait(timeout=60)
        if signum == 15:
            assert time.monotonic() - t0 < 30, "auvctl waited for its chunks"
        deadline = time.monotonic() + 15
        while any(_cmdline(w) for w in workers):
            assert time.monotonic() < deadline, "chunk processes outlived auvctl"
            time.sleep(0.5)
        # Issue 29.2: the eval's run exists from before its chunks (it was created only after them:
        # a kill left no trace), with its config; SIGTERM ends it KILLED, and so does its tracking
        # process after a kill -9 (the pipe closed)
        db = tmp_path / "runs" / "mlflow.db"
        deadline = time.monotonic() + 60
        while _statuses(db) != ["KILLED"]:
            assert time.monotonic() < deadline, _statuses(db)
            time.sleep(0.5)
        assert _params(db) > 50  # (its config: written before the chunks started)
    finally:
        try:
            os.killpg(auvctl.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.live
def test_a_fronts_generations_split_over_workers_equal_one_batched_call(tmp_path):
    """front with eval.chunks=2: each generation's gain sets in two shares on the local workers
    (one pool for the whole search): the same statistics, trial for trial."""
    from auvctl.app.executors import chunk_map
    from auvctl.app.jobs.front import evaluate_gain_batch

    cfg = compose_config("front", ["controller=iismc", "sim.duration=1", "eval.seeds=2", "eval.chunks=2"])
    scenario = Scenario.from_config(cfg)
    params = [{"lam1": 1.0 + k, "lam": 2.0 + k} for k in range(5)]
    whole = evaluate_gain_batch(cfg, scenario, params, [0, 1])
    with chunk_map(cfg.executor, tmp_path, 2) as map_chunks:
        split = evaluate_gain_batch(cfg, scenario, params, [0, 1], map_chunks)
        again = evaluate_gain_batch(cfg, scenario, params[:3], [0, 1], map_chunks)  # the same pool, reused
    assert len(split) == 5 and len(again) == 3
    for a, b in zip(whole, split, strict=True):
        np.testing.assert_array_equal(a.batch.error_stats, b.batch.error_stats)
        np.testing.assert_array_equal(a.batch.control_stats, b.batch.control_stats)
    np.testing.assert_array_equal(again[2].batch.error_stats, whole[2].batch.error_stats)


def test_front_with_chunks_from_the_cli_equals_front_without(cli, workdir):
    args = ("front", "controller=iismc", "sim.duration=1", "eval.seeds=2", "front.population=4", "n_trials=8",
            "mlflow.log_figures=false", "--json")
    plain = json.loads(cli(*args, "front.study=plain").stdout)["runs"][0]["front"]
    chunked = json.loads(cli(*args, "front.study=chunked", "eval.chunks=2").stdout)["runs"][0]["front"]
    assert len(plain["trials"]) == 8 and len(chunked["trials"]) == 8  # (the same sampler seed: the same trials)
    for a, b in zip(chunked["trials"], plain["trials"], strict=True):  # (to 1e-12: see the test above)
        assert a.keys() == b.keys() and all(a[k] == pytest.approx(b[k], rel=1e-12) if isinstance(b[k], float)
                                            else a[k] == b[k] for k in b), (a, b)
    assert chunked["front"] == plain["front"]


def _parent(pid: str) -> str:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[1]
    except (OSError, IndexError):
        return ""


def test_a_front_on_submitit_chunks_is_checked_before_any_run(cli, workdir, monkeypatch):
    pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    monkeypatch.setenv("PATH", str(Path(sys.executable).parent))
    before = sorted((workdir / "runs").rglob("*"))
    result = cli("front", "n_trials=4", "eval.chunks=2", "executor=slurm")
    assert result.exit_code == 2 and "executor.name='slurm': needs a SLURM cluster" in result.output, result.output
    assert sorted((workdir / "runs").rglob("*")) == before


def _as_ray_hands_it(value):
    """``value`` as a Ray task receives it: pickled out of band, its arrays views of read-only
    buffers (Ray's object store)."""
    import pickle

    buffers: list = []
    data = pickle.dumps(value, protocol=5, buffer_callback=buffers.append)
    return pickle.loads(data, buffers=[memoryview(b.raw()).toreadonly() for b in buffers])


def _kernel_signatures() -> dict[str, int]:
    import numba

    return {f"{module}.{name}": len(f.signatures) for module, mod in list(sys.modules.items())
            if module.startswith("auvctl.") for name, f in vars(mod).items()
            if isinstance(f, numba.core.registry.CPUDispatcher)}


def test_a_ray_chunk_runs_the_kernels_compiled_for_writable_arrays():
    """Issue 29.3: Ray hands a task read-only arrays, and numba compiled new variants of the
    kernels for them (7 min 15 s for a first Ray eval; last bits apart from the serial run).
    A chunk's arguments are made writable first: no new variant, the same numbers bit for bit."""
    from auvctl.app.executors import _ray_chunk
    from auvctl.evaluation import batch_of

    cfg = compose_config("eval", ["controller=iismc", "sim.duration=0.5", "eval.seeds=2"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    plain = batch_of(scenario, controller, [0, 1])
    before = _kernel_signatures()
    handed = _as_ray_hands_it((scenario, controller, [0, 1]))
    assert not handed[0].plant.model.mass_matrix.flags.writeable  # (what Ray does)
    chunk = _ray_chunk(batch_of, *handed)
    assert _kernel_signatures() == before
    np.testing.assert_array_equal(chunk.error_stats, plain.error_stats)
    np.testing.assert_array_equal(chunk.control_stats, plain.control_stats)


def _batch(seeds: list[int]):
    from auvctl.sim.episode import BatchResult

    n = len(seeds)
    return BatchResult(status=["completed"] * n, reason=[""] * n, n_samples=np.full(n, 11), dt=0.1,
                       error_stats=np.arange(n * 12 * 3, dtype=float).reshape(n, 12, 3) + seeds[0],
                       control_stats=np.ones((n, 4)) * seeds[0])


def _chunk(scenario, controller, seeds):
    return _batch(seeds)


def test_kept_chunks_run_only_the_chunks_not_kept_and_keep_them_whole(tmp_path):
    """Issue 29.2: each chunk's statistics kept as it finishes (npz: nothing that unpickles); a
    second map over the folder runs only what is missing or unusable: a file of other seeds, a
    torn one, a pickle."""
    from auvctl.app.executors import KeptChunks, load_batch

    ran: list[list[int]] = []

    def counting_map(fn, calls):
        calls = list(calls)
        ran.extend(list(c[-1]) for c in calls)
        return [fn(*c) for c in calls]

    calls = [(None, None, [0, 1]), (None, None, [2, 3]), (None, None, [4])]
    first = KeptChunks(counting_map, tmp_path, "config-1")
    whole = first(_chunk, calls)
    assert ran == [[0, 1], [2, 3], [4]] and first.kept == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chunk-0.npz", "chunk-1.npz", "chunk-2.npz"]
    (tmp_path / "chunk-1.npz").write_bytes((tmp_path / "chunk-1.npz").read_bytes()[:100])  # torn
    import pickle

    (tmp_path / "chunk-2.npz").write_bytes(pickle.dumps(_batch([4])))  # not an npz
    ran.clear()
    again = KeptChunks(counting_map, tmp_path, "config-1")
    resumed = again(_chunk, calls)
    assert ran == [[2, 3], [4]] and again.kept == [0]
    for a, b in zip(whole, resumed, strict=True):
        np.testing.assert_array_equal(a.error_stats, b.error_stats)
        assert a.status == b.status and a.dt == b.dt
    assert load_batch(tmp_path / "chunk-0.npz", [0, 9], "config-1") is None  # kept for other seeds: run again
    assert load_batch(tmp_path / "chunk-0.npz", [0, 1], "config-2") is None  # by another config
    assert load_batch(tmp_path / "chunk-0.npz", [0, 1], "config-1").status == ["completed", "completed"]
    ran.clear()
    assert KeptChunks(counting_map, tmp_path, "config-2")(_chunk, calls) and len(ran) == 3  # none is its


@pytest.mark.parametrize("spoil", ["shape", "strings", "status", "negative", "dt"])
def test_a_malformed_kept_chunk_is_run_again(tmp_path, spoil):
    """A kept chunk of the right seeds and key but malformed arrays (hand-edited, another
    version's) is not merged: it is run again."""
    from auvctl.app.executors import load_batch

    batch = _batch([0, 1])
    fields = dict(seeds=np.array([0, 1]), status=np.array(batch.status), reason=np.array(batch.reason),
                  n_samples=batch.n_samples, dt=batch.dt, error_stats=batch.error_stats,
                  control_stats=batch.control_stats, key=np.asarray("k"))
    fields.update({"shape": {"error_stats": np.ones((2, 3, 3))}, "strings": {"error_stats": np.full((2, 12, 3), "x")},
                   "status": {"status": np.array(["fine", "completed"])}, "negative": {"n_samples": np.array([-5, 3])},
                   "dt": {"dt": np.nan}}[spoil])
    path = tmp_path / "chunk-0.npz"
    with path.open("wb") as out:
        np.savez(out, **fields)
    assert load_batch(path, [0, 1], "k") is None


NONE, HOSTILE, TORN = "0" * 32, "a" * 32, "b" * 32


@pytest.mark.parametrize(("args", "message"), [
    (("eval", "--resume", NONE), f"--resume='{NONE}': has nothing to resume here"),
    (("eval", "--resume", NONE, "sim.duration=3"), "sim.duration=3: --resume goes on with the eval's own config"),
    (("eval", f"++resume={NONE}", "controller.lam=99"), "controller.lam=99: --resume goes on with the eval's own"),
    (("eval", "--resume", NONE, "mlflow.experiment=x"), "mlflow.experiment=x: --resume goes on"),
    (("eval", "--resume", NONE, "--seeds", "3"), "--seeds: --resume goes on with the eval's own config"),
    (("eval", "--resume", ""), "--resume='': must be an MLflow run id (32 hex digits)"),
    (("eval", "--resume", f"../chunks/{NONE}"), "must be an MLflow run id (32 hex digits)"),
    (("eval", "--resume", HOSTILE), f"--resume='{HOSTILE}': its kept config names a _target_ at controller._target_"),
    (("eval", "--resume", TORN), f"--resume='{TORN}': its kept config in"),
    (("sweep", f"resume={NONE}", "controller.lam=1,2"), f"resume={NONE}: resume is eval's"),
    (("sweep", f"+resume={NONE}"), f"+resume={NONE}: resume is eval's"),
])
def test_a_resume_with_nothing_to_resume_is_one_line(cli, workdir, args, message):
    kept = workdir / "runs" / "chunks"
    (kept / HOSTILE).mkdir(parents=True, exist_ok=True)
    (kept / HOSTILE / "config.yaml").write_text("controller:\n  _target_: os.system\n  name: iismc\n"
                                                "eval:\n  chunks: 2\n")
    (kept / HOSTILE / "run.json").write_text('{"overrides": []}')
    (kept / TORN).mkdir(exist_ok=True)
    (kept / TORN / "config.yaml").write_text("controller: [\n")
    (kept / TORN / "run.json").write_text('{"overrides": []}')
    before = sorted((workdir / "runs").rglob("*"))
    result = cli(*args)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1 and message in lines[0], result.output
    assert sorted((workdir / "runs").rglob("*")) == before  # no run, no store


@pytest.mark.live
def test_a_killed_chunked_eval_resumes_to_the_uninterrupted_statistics(tmp_path):
    """Issue 29.2: kill -9 of auvctl after 2 of 4 chunks finished (local processes, 2 at a
    time): its run ends KILLED (the next command's stale-owner cleanup), and `eval --resume`
    runs only the chunks not kept, to the statistics of the same eval run whole."""
    import os
    import signal
    import subprocess
    import time

    args = ["eval.seeds=2000", "sim.duration=10", "mlflow.log_figures=false"]  # (~10 s a chunk here)
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    auvctl = subprocess.Popen([sys.executable, "-m", "auvctl", "eval", "eval.chunks=4", *args], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env)
    try:
        deadline = time.monotonic() + 240
        while not list((tmp_path / "runs" / "chunks").glob("*/run.json")):
            assert auvctl.poll() is None and time.monotonic() < deadline, "the eval kept nothing"
            time.sleep(0.2)
        (running,) = (tmp_path / "runs" / "chunks").iterdir()
        twice = subprocess.run([sys.executable, "-m", "auvctl", "eval", "--resume", running.name], cwd=tmp_path,
                               capture_output=True, text=True, timeout=600, env=env)  # (while it runs)
        assert twice.returncode == 2 and "is running: another auvctl holds its chunks" in twice.stderr, twice.stderr
        while len(list(running.glob("chunk-*.npz"))) < 2:
            assert auvctl.poll() is None and time.monotonic() < deadline, "no two chunks finished"
            time.sleep(0.2)
        os.killpg(auvctl.pid, signal.SIGKILL)  # (its tracking process too: nobody left to end the run)
        auvctl.wait(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(auvctl.pid, signal.SIGKILL)
    (folder,) = (tmp_path / "runs" / "chunks").iterdir()
    kept = len(list(folder.glob("chunk-*.npz")))
    assert kept >= 2
    db = tmp_path / "runs" / "mlflow.db"
    assert _statuses(db) == ["RUNNING"]
    subprocess.run([sys.executable, "-m", "auvctl", "simulate", "sim.duration=0.5", "mlflow.log_figures=false"],
                   cwd=tmp_path, capture_output=True, timeout=600, env=env, check=True)
    assert _status_of(db, folder.name) == "KILLED"  # (the next command's stale-owner cleanup)

    def run(*words):
        done = subprocess.run([sys.executable, "-m", "auvctl", "eval", *words, "--json"], cwd=tmp_path,
                              capture_output=True, text=True, timeout=600, env=env)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout)["runs"][0]

    resumed = run("--resume", folder.name)
    assert resumed["run_id"] == folder.name and resumed["controllers"]["iismc"]["chunks_kept"] == kept
    assert not folder.exists()  # (finished: nothing left to resume)
    whole = run(*args)["controllers"]["iismc"]
    got = resumed["controllers"]["iismc"]
    assert got["seeds"] == whole["seeds"] == list(range(2000))
    for key in ("pose_rms", "mean_std_12", "effort", "chattering"):
        assert got["summary"][key] == pytest.approx(whole["summary"][key], rel=1e-12), key
    for channel, stats in whole["channels"].items():
        for stat, value in stats.items():
            assert got["channels"][channel][stat] == pytest.approx(value, rel=1e-12, abs=1e-15), (channel, stat)
    assert _statuses(db) == ["FINISHED"] * 3


def test_chunk_jobs_ask_for_their_measured_memory_unless_told_otherwise():
    """mem_gb 1 by default (a chunk's peak, measured, is 0.25-0.55 GB); a value of executor.submitit
    replaces it, and a null drops it (no --mem: for a node that declares no memory), which
    submitit itself would refuse (it converts None to a size)."""
    from auvctl.app.executors import job_settings

    assert job_settings({}) == {"timeout_min": 60, "cpus_per_task": 1, "mem_gb": 1}
    assert job_settings({"mem_gb": 4, "slurm_partition": "cpu"})["mem_gb"] == 4
    assert "mem_gb" not in job_settings({"mem_gb": None})
