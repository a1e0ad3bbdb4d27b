"""A server process forked from this one, on the other end of a pipe: what the tracking process
(MLflow) and the figure server (matplotlib) both are. Forked rather than spawned, so that it
starts at once with what this process has imported, and loads its heavy module while this one
works.

The end-of-pipe rule both rely on: the server closes its copy of this process's end, so the
pipe's EOF tells it that this process has ended or died (and a child this process forks later
must not keep that end open either: see ``auvctl.tracking.process`` for the tracking pipe).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any


def fork_server(serve: Callable[[Connection], None], name: str, daemon: bool = True) -> tuple[Connection, Any]:
    """Fork a process running ``serve(conn)``; this process's end of the pipe and the process.
    ``name`` shows in ps and top (Linux). A daemon is stopped when this process exits normally;
    a server that forks children of its own (the figure renderers) may not be one."""
    ctx = multiprocessing.get_context("fork")
    ours, theirs = ctx.Pipe()
    process = ctx.Process(target=_run, args=(serve, name, theirs, ours), name=name, daemon=daemon)
    process.start()
    theirs.close()
    return ours, process


def _run(serve: Callable[[Connection], None], name: str, conn: Connection, parents_end: Connection) -> None:
    parents_end.close()  # else this process keeps the pipe open and never sees its parent die
    try:
        with open("/proc/self/comm", "w") as comm:
            comm.write(name[:15])
    except OSError:  # no procfs (macOS): the name is only multiprocessing's
        pass
    serve(conn)


def can_fork() -> bool:
    return "fork" in multiprocessing.get_all_start_methods()
