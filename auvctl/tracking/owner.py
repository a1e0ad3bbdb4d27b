"""Which process owns a RUNNING run, and ending the runs whose owner is gone.

A run ends itself (``with Run(...)``), and the tracking process ends the runs of a parent
that died. What neither can do is end a run whose process was killed together with its
tracking process (kill -9 of the group, the OOM killer, a joblib worker SIGKILLed by an
aborted sweep). So every run carries an owner tag, ``host:pid:start`` of the process holding
its :class:`~auvctl.tracking.Run`, and the next command on the store ends, as KILLED, the
RUNNING runs whose owner on this host no longer exists. The process start time guards
against a recycled pid, the PID namespace (its inode, the tag's fourth field) against a pid of
another container on the same host (``docker --net=host`` shares the hostname, not the pids).
Runs owned on another host or namespace are left alone: their pid says nothing here (a
heartbeat would be needed to judge them).

Ending another process's run cannot overwrite a run that ended: the owner is the one process
that writes the run's status (the tracking process holding its :class:`~auvctl.tracking.Run`),
so once it is found gone the run's status cannot change any more but by a command like this
one; the run is read again after that, and ended only if it is still RUNNING under the same
owner. (Read before the owner was judged gone, a run it finished in between was relabelled.)
"""

from __future__ import annotations

import functools
import os
import socket
from typing import Any

from auvctl.processes import pid_namespace, start_time

OWNER_TAG = "auvctl.owner"
ORPHAN_REASON = "its process was gone (killed, or the store could not be written) before it ended the run"


@functools.cache
def owner() -> str:
    """This process as an owner: host, pid, start time and PID namespace."""
    return f"{socket.gethostname()}:{os.getpid()}:{start_time(os.getpid()) or ''}:{pid_namespace()}"


os.register_at_fork(after_in_child=owner.cache_clear)  # a forked child is another owner


def is_gone(tag: str) -> bool:
    """The owner ``tag`` names a process of this host and PID namespace that no longer exists.
    (A tag of three fields, from before the namespace was recorded, is judged by its pid.)"""
    fields = tag.split(":")
    try:
        host, pid_text, started, *namespace = fields
        pid = int(pid_text)
    except ValueError:
        return False  # not ours to judge
    if host != socket.gethostname() or pid <= 0 or len(namespace) > 1:
        return False
    if namespace and namespace[0] != pid_namespace():  # another container's pid (or ours unknown)
        return False
    now = start_time(pid)
    if now is None:  # no /proc: ask the kernel whether the pid exists
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except OSError:
            return False
        return False
    return now == "" or (started != "" and now != started)


def end_orphaned_runs(client: Any, experiment_ids: list[str], where: str = "") -> list[str]:
    """End as KILLED the RUNNING runs of ``experiment_ids`` (``where``: a further MLflow
    filter) whose owner is gone; their ids."""
    from mlflow.entities import RunTag

    if not experiment_ids:
        return []
    query = "attributes.status = 'RUNNING'" + (f" and {where}" if where else "")
    ended = []
    for run in client.search_runs(experiment_ids, filter_string=query, max_results=1000):
        tag = run.data.tags.get(OWNER_TAG)
        if tag is None or not is_gone(tag):
            continue
        run_id = run.info.run_id
        now = client.get_run(run_id)  # read again now that its owner is gone: it may have ended first
        if now.info.status != "RUNNING" or now.data.tags.get(OWNER_TAG) != tag:
            continue
        client.log_batch(run_id, tags=[RunTag("status", "killed"), RunTag("reason", ORPHAN_REASON)])
        client.set_terminated(run_id, status="KILLED")
        ended.append(run_id)
    return ended
