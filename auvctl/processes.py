"""Process liveness and parent watching, in one place: the one reader of ``/proc/<pid>/stat``
(Linux; without procfs, as on macOS, the kernel is asked instead, and a live pid is never taken
for gone) and the watchers that end a worker whose parent died or a server whose owner did.

Who uses what: the stale-run cleanup (``auvctl.tracking.owner``: a process's start time and PID
namespace tell a recycled or foreign pid apart), the tracking process's liveness check
(``cpu_time``: a starved store on a loaded machine still gets its slices), a multirun's local
workers (``watch_in_thread``: the job's run ends KILLED when auvctl dies), chunk processes and the
UI's server (``watch_in_process``: a compiled kernel holds the GIL for a whole chunk, and a server
in a session of its own outlives a kill -9 of the group).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable

POLL_S = 0.5  # how often a watcher looks: a dead parent's orphans stop within about this


def _procfs() -> bool:
    return os.path.exists("/proc/self/stat")


def stat_fields(pid: int) -> list[str] | None:
    """``/proc/<pid>/stat``'s fields after the command's name (``[state, ppid, ...]``: field 3 of
    proc(5) is index 0), or None when no such process exists. The name may hold spaces and
    parentheses, so the fields start after its last ')'. OSError where procfs cannot be read."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            text = stat.read()
    except FileNotFoundError:
        return None
    fields = text.rsplit(")", 1)[1].split() if ")" in text else []
    return fields or None


def alive(pid: int) -> bool:
    """Process ``pid`` exists and has not ended (a zombie, dead and not yet reaped, has)."""
    if pid <= 0:
        return False
    if not _procfs():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except OSError:  # (another user's: it exists)
            return True
        return True
    try:
        fields = stat_fields(pid)
    except OSError:
        return False
    return fields is not None and fields[0] not in ("Z", "X")


def parent_of(pid: int) -> int | None:
    """The parent of process ``pid``; None where it is gone or unknown."""
    try:
        fields = stat_fields(pid)
        return int(fields[1]) if fields is not None else None
    except (OSError, ValueError, IndexError):
        return None


def start_time(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (Linux), None where unknown (no
    procfs); '' where the process does not exist or is a zombie."""
    if not _procfs():
        return None
    try:
        fields = stat_fields(pid)
    except OSError:
        return None
    if fields is None or fields[0] in ("Z", "X"):
        return ""
    return fields[19]  # field 22 of proc(5)


def cpu_time(pid: int) -> int | None:
    """The CPU time the process has had so far, user and system, in clock ticks (Linux); None
    where unknown (no procfs, the process gone). A process that waits on a socket spends none; one
    starved on a loaded machine still gets its slices."""
    try:
        fields = stat_fields(pid)
        return int(fields[11]) + int(fields[12]) if fields is not None else None  # utime, stime: 14, 15
    except (OSError, IndexError, ValueError):
        return None


def pid_namespace() -> str:
    """This process's PID namespace as its inode number (Linux); '' where unknown."""
    try:
        return str(os.stat("/proc/self/ns/pid").st_ino)
    except OSError:
        return ""


def watch_in_thread(still_there: Callable[[], bool], when_gone: Callable[[], None], name: str) -> None:
    """A daemon thread that calls ``when_gone`` once ``still_there`` turns false (a worker's
    parent gone): for a process whose Python code runs between calls, so a thread gets the GIL."""

    def watch() -> None:
        while still_there():
            time.sleep(POLL_S)
        when_gone()

    threading.Thread(target=watch, name=name, daemon=True).start()


def watch_in_process(gone: Callable[[], bool], act: Callable[[], None], done: Callable[[], bool],
                     own_session: bool = False) -> None:
    """Fork a watcher that calls ``act`` once ``gone()`` is true, and leaves when ``done()`` is (what
    it watches for has ended on its own). A process, not a thread: the watched process may hold the
    GIL for minutes (the compiled kernel), or be killed with its group (``own_session``: the watcher
    is in a session of its own, so a kill -9 of the group leaves it to act)."""
    if os.fork() != 0:
        return
    try:
        if own_session:
            os.setsid()
        while not done():
            if gone():
                act()
                break
            time.sleep(POLL_S)
    finally:
        os._exit(0)
