"""Where a command's parallel work runs: the ``executor`` group (conf/executor/), for a
multirun's jobs (auvctl.app.launch), a chunked evaluation's chunks, a front's generation shares
(``eval.chunks``) and tune's Ray workers; the one module of auvctl that starts processes
elsewhere, beside :mod:`auvctl.processes` (liveness, watchers).

``local``: processes of this machine, started fresh ("spawn", not forked: numba's parallel
layer then works in each) for this evaluation and ended with it (none is left holding the
command's stdout); a chunk per process, at most one process per core. ``ray``: one
Ray task per call on the cluster ``executor.ray.address`` or ``RAY_ADDRESS`` names (``ray start
--head`` on this machine, or a cluster's head; without either Ray starts a local instance).
``slurm``: one job of a SLURM job array per call, submitted by submitit from this machine (a
login node) with ``executor.submitit``'s parameters (partition, time, ...); ``local_submitit``:
the same jobs as processes of this machine (submitit's local executor: the SLURM path without a
cluster). Their pickles, logs and results lie in ``runs/submitit/<stamp>/``, a folder the nodes
must share. Each map returns the calls' results in order; :func:`auvctl.evaluation.evaluate_chunked`
merges a chunked evaluation's.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, nullcontext, suppress
from pathlib import Path
from typing import Any


def _chunk_worker(threads: int) -> None:
    """A chunk process: Ctrl-C is the command's to handle (it stops the pool), and it ends when
    the process whose pool it is dies (kill -9: nobody would read its result); numba's threads
    shared out, so the processes together use the cores once, not cores x processes times."""
    import signal

    import numba

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _watch_submitter(os.getppid())
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


class LocalChunks:
    """A pool of fresh processes of this machine, kept for a ``with`` block (a search's
    generations reuse them: each spawn costs the imports, ~2 s); called like :func:`local_map`."""

    def __init__(self, processes: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        cores = os.cpu_count() or 1
        processes = max(1, min(processes, cores))
        self._pool = ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_chunk_worker, initargs=(max(1, cores // processes),))

    def __call__(self, fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
        try:
            return list(self._pool.map(fn, *zip(*calls, strict=True)))
        except BaseException:  # (an interrupt or a chunk's error: the chunks not started are not run)
            self.stop()
            raise

    def stop(self) -> None:
        """End the chunks now: those queued are cancelled, those running terminated (the pool's
        processes read before its shutdown, which forgets them: the executor has no public way
        to end a task that has started, and a chunk runs minutes)."""
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5)

    def __enter__(self) -> LocalChunks:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self._pool.shutdown(wait=True)
        else:
            self.stop()


def local_map(fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
    """The calls in fresh processes of this machine, at most one per core; their results in order."""
    calls = list(calls)
    with LocalChunks(len(calls)) as chunks:
        return chunks(fn, calls)


@contextmanager
def ray_session(init: dict[str, Any] | None = None) -> Iterator[Any]:
    """Ray for the block, started with ``ray.init(**init)`` (``executor.ray``): joined to the
    cluster its ``address`` names, or ``RAY_ADDRESS``'s, else a local instance, shut down at the
    end of the block; auvctl keeps its own SIGTERM handler (ray.init replaces it with a
    sys.exit, which would end the runs FAILED, not KILLED)."""
    import signal

    try:
        import ray
    except ImportError:
        raise RuntimeError("Ray is not installed: pip install 'auvctl[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ours = signal.getsignal(signal.SIGTERM)
        settings = {"log_to_driver": False, "include_dashboard": False, **(init or {})}
        settings["address"] = settings.get("address") or os.environ.get("RAY_ADDRESS") or None
        try:
            ray.init(**settings)
        finally:
            signal.signal(signal.SIGTERM, ours)
    try:
        yield ray
    finally:
        if started:  # (a local instance it started ends now, not a minute after auvctl's os._exit)
            ray.shutdown()


def writable(value: Any, dumps: Callable[..., bytes] | None = None) -> Any:
    """``value`` copied, its numpy arrays writable. A Ray task's arguments come out of the object
    store as read-only arrays, for which numba compiles a new variant of every kernel (77 s on
    this machine, cold, and results last-bit apart from the serial run); on copies the kernels
    run the variants ``make install`` compiled (tests/test_chunks.py). Pickle protocol 4, whose
    arrays are rebuilt, not viewed (5 would keep them read-only); ``dumps`` (cloudpickle's) for
    a closure."""
    import pickle

    return pickle.loads((dumps or pickle.dumps)(value, protocol=4))  # noqa: S301 - our own bytes, just made


def _ray_chunk(fn: Callable[..., Any], *args: Any) -> Any:
    """A Ray task: ``fn`` on writable copies of its arguments (see :func:`writable`)."""
    return fn(*writable(args))


def ray_map(fn: Callable[..., Any], calls: Iterable[tuple], settle: bool = False,
            poll: Callable[[], None] | None = None) -> list[Any]:
    """The calls as Ray tasks of one CPU each, on the Ray this process has joined (see
    :func:`ray_session`); their results in order. ``settle``: a call that fails (after Ray's
    retries, a lost worker's included) has its exception in its place and the others run on
    (a multirun's jobs); else the first failure cancels the rest (a chunked evaluation's).
    ``poll``: called every second while they run."""
    import ray

    task = ray.remote(num_cpus=1)(_ray_chunk)
    refs = [task.remote(fn, *args) for args in calls]
    try:
        pending = refs if poll is not None else []
        while pending:
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=1.0)
            poll()
        if not settle:
            return ray.get(refs)
        results = []
        for ref in refs:
            try:
                results.append(ray.get(ref))
            except Exception as exc:  # noqa: BLE001 - that call's failure, reported in its place
                results.append(exc)
        return results
    except BaseException:  # (an interrupt or a chunk's error: the other calls are not waited for)
        for ref in refs:
            with suppress(Exception):
                ray.cancel(ref, force=True)
        raise


def ray_tasks(fn: Callable[..., Any], calls: Iterable[tuple], *, env: dict[str, str], poll: Callable[[], None],
              cancel_wait_s: float) -> list[Any]:
    """Long-lived Ray tasks of one CPU each, one per call (tune's workers: no retries, a worker
    holds its trial), with ``env`` set for them, ``poll`` called every second while they run;
    each call's result or exception, in order. An interrupt cancels them and waits up to
    ``cancel_wait_s`` for them to end (their trials and runs are then cleaned up)."""
    import ray

    task = ray.remote(num_cpus=1, max_retries=0)(fn).options(runtime_env={"env_vars": env})
    refs = [task.remote(*args) for args in calls]
    outcomes: list[Any] = [None] * len(refs)
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in done:
                try:
                    outcomes[refs.index(ref)] = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - that task's failure, in its place
                    outcomes[refs.index(ref)] = exc
            poll()
        return outcomes
    except BaseException:
        for ref in pending:
            with suppress(Exception):
                ray.cancel(ref, force=True)
        with suppress(Exception):
            ray.wait(pending, num_returns=len(pending), timeout=cancel_wait_s)
        raise


def fork_context() -> Any:
    """multiprocessing's fork context: workers that share this process's state (tune's study
    settings, counters made with this context before the fork)."""
    import multiprocessing

    return multiprocessing.get_context("fork")


def run_forked(target: Callable[..., None], calls: list[tuple], names: list[str]) -> list[int | None]:
    """``target(*call)`` in a process forked from this one per call, waited for; their exit codes.
    An interrupt here (Ctrl-C, SIGTERM) asks each to stop (SIGINT: its handler ends its work
    cleanly), then kills those still running 30 s later."""
    import signal

    procs = [fork_context().Process(target=target, args=call, name=name)
             for call, name in zip(calls, names, strict=True)]
    for proc in procs:
        proc.start()
    try:
        for proc in procs:
            proc.join()
    finally:
        for proc in procs:
            if proc.is_alive():
                with suppress(ProcessLookupError):
                    os.kill(proc.pid, signal.SIGINT)
        for proc in procs:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.kill()
                proc.join()
    return [proc.exitcode for proc in procs]


def joblib_map(fn: Callable[..., None], calls: list[tuple], processes: int) -> None:
    """``fn(*call)`` for each call in ``processes`` of joblib's (loky's) reusable worker processes:
    a multirun's jobs on executor=local with jobs > 1 (auvctl.app.launch ends the workers after).
    No memory-mapping of large arguments (``max_nbytes=None``, as hydra-joblib-launcher set it):
    they would arrive as read-only arrays, for which numba compiles new kernels (see writable)."""
    from joblib import Parallel, delayed

    Parallel(n_jobs=processes, backend="loky", max_nbytes=None)(delayed(fn)(*call) for call in calls)


# A submitit job's request unless executor.submitit sets it. Time: 100,000 seeds of 20 s in 8 chunks take
# ~8 min on one core each. Memory: a chunk's peak resident set is bounded by the engine's blocks,
# not its seed count (measured 2026-12-24, 20 s episodes: iismc and smc 255-330 MB at 100-5,000
# seeds, diismc 504-541 MB at 1,000-4,000 seeds with torch loaded): 1 GB holds any, with room.
SUBMITIT_DEFAULTS = {"timeout_min": 60, "cpus_per_task": 1, "mem_gb": 1}


def job_settings(parameters: dict[str, Any]) -> dict[str, Any]:
    """The jobs' submitit parameters: the defaults, ``parameters`` (executor.submitit) over them,
    and a null dropping one (``executor.submitit.mem_gb=null``: no --mem, for a node that declares
    no memory)."""
    return {k: v for k, v in {**SUBMITIT_DEFAULTS, **parameters}.items() if v is not None}


def _in_submitit_job(threads: int, submitter: int | None, fn: Callable[..., Any], *args: Any) -> Any:
    """A chunk in a submitit job: numba's threads are the job's CPUs (a local job shares this
    machine's); a local job ends when the process that submitted it is gone (``submitter``)."""
    import numba

    if submitter is not None:
        _watch_submitter(submitter)
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    return fn(*args)


def _watch_submitter(submitter: int) -> None:
    """Fork a watcher that SIGKILLs this job once ``submitter`` (auvctl, or the job worker that
    submitted the chunks) is gone, killed -9 or ended on an interrupt: nobody would read the
    result. A process, not a thread: the compiled kernel holds the GIL for a whole chunk, and
    submitit's cancel (SIGINT) waits for it too. The watcher leaves with the job."""
    import signal

    from auvctl.processes import alive, watch_in_process

    job = os.getpid()
    watch_in_process(gone=lambda: not alive(submitter), act=lambda: os.kill(job, signal.SIGKILL),
                     done=lambda: os.getppid() != job)


def submitit_map(fn: Callable[..., Any], calls: Iterable[tuple], *, cluster: str, parameters: dict[str, Any],
                 folder: Path, settle: bool = False, name: str = "auvctl-chunk",
                 poll: Callable[[], None] | None = None, watched: bool = True) -> list[Any]:
    """The calls as one submitit job array on ``cluster`` (slurm, local); their results in order.
    An interrupt cancels the jobs still queued or running; so does a failed call, unless
    ``settle`` (a multirun's jobs: a job that ended without a result, killed or past its time,
    has that exception in its place, and the others are waited for); ``poll`` is called every
    second while they run. A SLURM job that sacct has not known for FORGOTTEN_S has ended
    (submitit would wait for it for ever). A local job is killed once this process is gone
    (nobody reads its result; its tracking process ends its run KILLED), unless not ``watched``:
    a multirun's job, which watches auvctl itself and ends its run KILLED (auvctl.app.launch)."""
    import submitit

    calls = list(calls)
    settings = job_settings(parameters)
    if cluster == "local":  # the jobs share this machine's cores, and end with this process
        threads = max(1, (os.cpu_count() or 1) // max(1, len(calls)))
        submitter = os.getpid() if watched else None
    else:  # (on SLURM an interrupt cancels them below; after a kill -9, scancel them)
        threads, submitter = int(settings.get("cpus_per_task", 1)), None
    executor = submitit.AutoExecutor(folder=folder, cluster=cluster)
    executor.update_parameters(name=name, **settings)
    n = len(calls)
    with _stderr_to(folder / "controllers.log") if cluster == "local" else nullcontext():
        jobs = executor.map_array(_in_submitit_job, [threads] * n, [submitter] * n, [fn] * n,
                                  *zip(*calls, strict=True))
    try:
        forgotten = _wait_for(jobs, poll or (lambda: None), slurm=cluster == "slurm")
        results = [forgotten[k] if k in forgotten else _result(job, settle) for k, job in enumerate(jobs)]
        if forgotten and not settle:
            raise next(iter(forgotten.values()))
    except BaseException:  # (the folder stays: the jobs' logs say what happened)
        for job in jobs:
            try:
                job.cancel(check=False)
            except Exception:  # noqa: BLE001, S110 - finished or gone already
                pass
        raise
    for pickle in [*folder.glob("*_submitted.pkl"), *folder.glob("*_result.pkl")]:
        pickle.unlink(missing_ok=True)  # the calls and their answers (a front's generations add up); logs stay
    return results


FORGOTTEN_S = 120.0  # a SLURM job unknown to sacct this long has ended (lost, or purged from the accounting)


def _wait_for(jobs: list[Any], poll: Callable[[], None], slurm: bool) -> dict[int, BaseException]:
    """Wait until every job is done, calling ``poll`` every second; the SLURM jobs that stayed
    UNKNOWN to sacct for FORGOTTEN_S, each with the error that stands for its result."""
    unknown_since: dict[int, float] = {}
    forgotten: dict[int, BaseException] = {}
    while pending := [k for k, job in enumerate(jobs) if k not in forgotten and not job.done()]:
        now = time.monotonic()
        for k in pending if slurm else ():
            if jobs[k].state != "UNKNOWN":
                unknown_since.pop(k, None)
            elif now - unknown_since.setdefault(k, now) >= FORGOTTEN_S:
                forgotten[k] = RuntimeError(f"SLURM job {jobs[k].job_id}: unknown to sacct for {FORGOTTEN_S:.0f} s "
                                            "(lost with its node, or purged from the accounting): taken as ended")
        poll()
        time.sleep(1.0)
    poll()
    return forgotten


def _result(job: Any, settle: bool) -> Any:
    if not settle:
        return job.result()
    try:
        return job.result()
    except Exception as exc:  # noqa: BLE001 - that job's failure, reported in its place
        return exc


@contextmanager
def _stderr_to(log: Path) -> Iterator[None]:
    """This process's stderr (fd 2) into ``log`` for the block: what a local submitit job's
    controller process inherits. Its cancel (SIGINT) and Ctrl-C print its KeyboardInterrupt's
    traceback there, not on the user's terminal (submitit starts it with no stderr of its own)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stderr.flush()
    saved, target = os.dup(2), os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(target, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(target)


def check_executor(executor: Any) -> tuple[str, Any, str] | None:
    """Why ``executor`` (its config: executor.name, .submitit, .ray) cannot run work here, as
    (key, value, rule), or None: Ray or submitit missing, no SLURM (srun) for slurm, a parameter
    submitit or ray.init refuses. Imports submitit for its check (~0.1 s), not Ray."""
    import importlib.util
    import shutil
    import tempfile

    name, parameters = executor.name, dict(executor.submitit)
    if name == "ray":
        if importlib.util.find_spec("ray") is None:
            return "executor.name", name, "needs Ray installed: pip install \"auvctl[ray]\""
        unknown = sorted(k for k in executor.ray if k not in RAY_INIT_KEYS and not str(k).startswith("_"))
        if unknown:
            return (f"executor.ray.{unknown[0]}", executor.ray[unknown[0]],
                    "is no keyword of ray.init (address, namespace, runtime_env, num_cpus, ...)")
        return None
    if name not in SUBMITIT_CLUSTERS:
        return None
    if importlib.util.find_spec("submitit") is None:
        return "executor.name", name, "needs submitit installed: pip install \"auvctl[slurm]\""
    if name == "slurm" and shutil.which("srun") is None:
        return ("executor.name", name, "needs a SLURM cluster: srun is not on PATH (run auvctl on a login "
                "node; executor=local_submitit runs the same jobs here)")
    import submitit

    if "name" in parameters:
        return "executor.submitit.name", parameters["name"], "is auvctl's (its jobs are named auvctl-<command>)"
    timeout = parameters.get("timeout_min", 1)
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, int) or timeout < 1):
        return "executor.submitit.timeout_min", timeout, "must be a whole number of minutes >= 1 (or null: submitit's)"
    for key in ("tasks_per_node", "slurm_ntasks_per_node"):
        if parameters.get(key) not in (None, 1):
            return (f"executor.submitit.{key}", parameters[key],
                    "must be 1: a job is one process (more would run each job that many times over)")
    for key in ("cpus_per_task", "mem_gb", "slurm_cpus_per_gpu", "slurm_mem_per_cpu",
                "slurm_mem_per_gpu"):
        value = parameters.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0
                                  or (key == "cpus_per_task" and not isinstance(value, int))):
            rule = "a whole number >= 1" if key == "cpus_per_task" else "a number > 0"
            return f"executor.submitit.{key}", value, f"must be {rule} (or null: none asked for)"
    with tempfile.TemporaryDirectory() as folder:
        try:
            submitit.AutoExecutor(folder=folder, cluster="local").update_parameters(
                **job_settings(parameters))
        except (NameError, ValueError, TypeError, AssertionError) as exc:  # (a wrong type: submitit asserts)
            why = (str(exc).splitlines() or [""])[0] or f"a value of the wrong type ({type(exc).__name__})"
            return "executor.submitit", parameters, f"submitit refuses it: {why}"
    return None


# ray.init's keywords (Ray 2.61's signature; its "_"-prefixed ones pass too), checked before Ray's import (~1 s)
RAY_INIT_KEYS = frozenset({
    "address", "cgroup_path", "configure_logging", "dashboard_host", "dashboard_port", "enable_resource_isolation",
    "ignore_reinit_error", "include_dashboard", "job_config", "labels", "local_mode", "log_to_driver",
    "logging_config", "logging_format", "logging_level", "namespace", "num_cpus", "num_gpus", "object_store_memory",
    "proxy_server_url", "resources", "runtime_env", "system_reserved_cpu", "system_reserved_memory"})

MapChunks = Callable[[Callable[..., Any], Iterable[tuple]], list[Any]]
SUBMITIT_CLUSTERS = {"slurm": "slurm", "local_submitit": "local"}  # executor.name -> submitit's cluster


def submitit_folder(runs_dir: Path) -> Path:
    """A folder of its own for one map's submitit jobs, ``runs/submitit/<stamp>/``."""
    import uuid

    return runs_dir.absolute() / "submitit" / (time.strftime("%Y-%m-%d_%H-%M-%S") + f"_{uuid.uuid4().hex[:8]}")


def ray_init(executor: Any) -> dict[str, Any]:
    """``executor.ray`` as ray.init's keywords (plain values: OmegaConf's resolved)."""
    from omegaconf import DictConfig, OmegaConf

    ray = executor.ray
    return dict(OmegaConf.to_container(ray, resolve=True) if isinstance(ray, DictConfig) else ray)


@contextmanager
def chunk_map(executor: Any, runs_dir: Path, chunks: int) -> Iterator[MapChunks]:
    """``executor``'s map (its config) for a block of ``chunks``-way calls: the chunks' calls in,
    their results out, in order. Local processes and a Ray connection are kept for the block."""
    import functools

    if executor.name == "local":
        with LocalChunks(chunks) as pool:
            yield pool
    elif executor.name == "ray":
        with ray_session(ray_init(executor)):
            yield ray_map
    else:
        yield functools.partial(submitit_map, cluster=SUBMITIT_CLUSTERS[executor.name],
                                parameters=dict(executor.submitit), folder=submitit_folder(runs_dir))


def save_batch(path: Path, batch: Any, seeds: list[int], key: str = "") -> None:
    """A chunk's statistics as ``path`` (npz: arrays and strings, nothing that unpickles), whole
    or not at all (a temporary file renamed); ``key`` names what computed them (KeptChunks)."""
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with partial.open("wb") as out:
            np.savez(out, seeds=np.asarray(seeds, dtype=np.int64), status=np.asarray(batch.status, dtype=str),
                     reason=np.asarray(batch.reason, dtype=str), n_samples=batch.n_samples, dt=batch.dt,
                     error_stats=batch.error_stats, control_stats=batch.control_stats, key=np.asarray(key))
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


STATUSES = frozenset({"completed", "diverged"})  # a member's (auvctl.sim.episode)


def load_batch(path: Path, seeds: list[int], key: str = "") -> Any:
    """The chunk :func:`save_batch` kept at ``path`` for exactly ``seeds`` and ``key``, or None
    (no file; a torn, foreign or malformed one; other seeds or another config): that chunk is run
    again."""
    import zipfile

    import numpy as np

    from auvctl.sim.episode import BatchResult

    n = len(seeds)
    try:
        with np.load(path, allow_pickle=False) as kept:
            if kept["seeds"].tolist() != list(seeds) or str(kept["key"]) != key:
                return None
            arrays = {name: kept[name] for name in ("n_samples", "error_stats", "control_stats", "dt")}
            status, reason = kept["status"].tolist(), kept["reason"].tolist()
    except (OSError, ValueError, KeyError, TypeError, EOFError, MemoryError, zipfile.BadZipFile):
        return None  # (a pickle: ValueError; a header claiming terabytes: MemoryError)
    samples, errors, controls, dt = (arrays[k] for k in ("n_samples", "error_stats", "control_stats", "dt"))
    well_formed = (
        samples.shape == (n,) and samples.dtype.kind in "iu" and bool(np.all(samples >= 0))
        and errors.ndim == 3 and errors.shape[:2] == (n, 12) and errors.dtype.kind == "f"
        and controls.ndim == 2 and controls.shape[0] == n and controls.dtype.kind == "f"
        and dt.shape == () and dt.dtype.kind == "f" and np.isfinite(dt) and dt > 0
        and isinstance(status, list) and len(status) == n and set(status) <= STATUSES
        and isinstance(reason, list) and len(reason) == n)
    if not well_formed:
        return None
    return BatchResult(status=status, reason=reason, n_samples=samples, dt=float(dt), error_stats=errors,
                       control_stats=controls)


def _kept_chunk(path: str, key: str, fn: Callable[..., Any], *args: Any) -> Any:
    """A chunk that keeps its own result (on the node that ran it: SLURM jobs go on after a kill
    -9 of auvctl, and their results are there for ``--resume``); a folder the node cannot write
    loses only that (the result still comes back)."""
    batch = fn(*args)
    with suppress(OSError):
        save_batch(Path(path), batch, list(args[-1]), key)
    return batch


class KeptChunks:
    """A map of chunk calls ``(scenario, controller, seeds)`` that keeps each chunk's statistics
    in ``folder`` (``chunk-<i>.npz``) and runs only the chunks not kept there already for the
    same ``key`` (a digest of what computes them: the config and auvctl's version): a chunked
    evaluation that a kill interrupted goes on with what it had (``auvctl eval --resume``)."""

    def __init__(self, map_chunks: MapChunks, folder: Path, key: str) -> None:
        self.map_chunks, self.folder, self.key = map_chunks, folder, key
        self.kept: list[int] = []  # the chunks found kept, not run

    def __call__(self, fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
        calls = list(calls)
        paths = [self.folder / f"chunk-{i}.npz" for i in range(len(calls))]
        results = [load_batch(path, list(call[-1]), self.key) for path, call in zip(paths, calls, strict=True)]
        missing = [i for i, result in enumerate(results) if result is None]
        self.kept = [i for i in range(len(calls)) if i not in missing]
        if missing:
            ran = self.map_chunks(_kept_chunk, [(str(paths[i].absolute()), self.key, fn, *calls[i]) for i in missing])
            for i, batch in zip(missing, ran, strict=True):
                results[i] = batch
                if load_batch(paths[i], list(calls[i][-1]), self.key) is None:  # (a node that could not write it)
                    with suppress(OSError):
                        save_batch(paths[i], batch, list(calls[i][-1]), self.key)
        return results


@contextmanager
def held(folder: Path) -> Iterator[bool]:
    """An exclusive lock on ``folder``'s ``lock`` file for the block, taken without waiting: True if
    this process holds it, False if another does (a chunked eval running, or resumed already).
    The kernel lets it go when its holder dies (kill -9 included)."""
    import fcntl

    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / "lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:  # (a folder that cannot be written: nothing to guard, nothing kept)
        yield True
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(fd)
