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


def local_map(fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    calls = list(calls)
    workers = max(1, min(len(calls), os.cpu_count() or 1))
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(fn, *zip(*calls, strict=True)))


def ray_map(fn: Callable[..., Any], calls: Iterable[tuple]) -> list[Any]:
    try:
        import ray
    except ImportError:
        raise RuntimeError("eval.executor=ray needs Ray: pip install 'auvctl[ray]'") from None
    if not ray.is_initialized():
        ray.init(address=os.environ.get("RAY_ADDRESS") or None, log_to_driver=False, include_dashboard=False)
    task = ray.remote(num_cpus=1)(fn)
    return ray.get([task.remote(*args) for args in calls])


EXECUTORS: dict[str, Callable[[Callable[..., Any], Iterable[tuple]], list[Any]]] = {
    "local": local_map, "ray": ray_map}
