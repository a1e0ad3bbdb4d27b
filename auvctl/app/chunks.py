"""Where a chunked Monte-Carlo evaluation's chunks run (``eval.chunks``, ``eval.executor``).

``local``: processes of this machine, started fresh ("spawn", not forked: numba's parallel
layer then works in each) for this evaluation and ended with it (none is left holding the
command's stdout); a chunk per process, at most one process per core. ``ray``: one
Ray task per chunk on the cluster ``RAY_ADDRESS`` names (``ray start --head`` on this machine,
or a cluster's head; without it Ray starts a local instance). Each returns the chunks' batch
results in order; :func:`auvctl.evaluation.evaluate_chunked` merges them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any


def _chunk_worker(threads: int) -> None:
    """A chunk process: Ctrl-C is the command's to handle (it stops the pool); numba's threads
    shared out, so the processes together use the cores once, not cores x processes times."""
    import signal

    import numba

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


def local_map(fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    calls = list(calls)
    cores = os.cpu_count() or 1
    workers = max(1, min(len(calls), cores))
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_chunk_worker,
                               initargs=(max(1, cores // workers),))
    try:
        results = list(pool.map(fn, *zip(*calls, strict=True)))
    except BaseException:  # (an interrupt or a chunk's error: the chunks not started are not run)
        pool.shutdown(wait=False, cancel_futures=True)
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        raise
    pool.shutdown(wait=True)
    return results


def ray_map(fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
    try:
        import ray
    except ImportError:
        raise RuntimeError("eval.executor=ray needs Ray: pip install 'auvctl[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=os.environ.get("RAY_ADDRESS") or None, log_to_driver=False, include_dashboard=False)
    try:
        task = ray.remote(num_cpus=1)(fn)
        return ray.get([task.remote(*args) for args in calls])
    finally:
        if started:  # (a local instance it started ends now, not a minute after auvctl's os._exit)
            ray.shutdown()


EXECUTORS: dict[str, Callable[[Callable[..., Any], Iterable[tuple]], list[Any]]] = {
    "local": local_map, "ray": ray_map}
