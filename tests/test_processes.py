"""auvctl.processes: the one reader of /proc/<pid>/stat and the watchers built on it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import auvctl
from auvctl import processes


def test_a_live_a_zombie_and_a_reaped_process():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 30
    while processes.stat_fields(child.pid)[0] != "Z" and time.monotonic() < deadline:
        time.sleep(0.05)  # dead, not yet reaped: a zombie
    assert processes.alive(os.getpid()) and not processes.alive(child.pid)
    assert processes.start_time(child.pid) == "" and processes.parent_of(child.pid) == os.getpid()
    child.wait()
    assert processes.stat_fields(child.pid) is None and not processes.alive(child.pid)
    assert processes.parent_of(child.pid) is None and processes.cpu_time(child.pid) is None
    assert not processes.alive(0) and not processes.alive(-1)


def test_a_command_name_with_spaces_and_parentheses_is_read_past():
    """The name is field 2 of proc(5), in parentheses, and may hold ') ' itself."""
    child = subprocess.Popen([sys.executable, "-c", "import time; open('/proc/self/comm', 'w').write('a) (b c) d'); "
                              "time.sleep(30)"])
    try:
        deadline = time.monotonic() + 30
        while Path(f"/proc/{child.pid}/comm").read_text().strip() != "a) (b c) d" and time.monotonic() < deadline:
            time.sleep(0.05)
        fields = processes.stat_fields(child.pid)
        assert fields[0] in "RS" and int(fields[1]) == os.getpid()
        assert processes.start_time(child.pid) == fields[19] and processes.cpu_time(child.pid) >= 0
    finally:
        child.kill()
        child.wait()


def test_without_procfs_the_kernel_is_asked(monkeypatch):
    """(macOS): a live pid is never taken for gone; start times are unknown, not ''."""
    monkeypatch.setattr(processes, "_procfs", lambda: False)
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    assert processes.alive(os.getpid()) and processes.alive(1) and not processes.alive(child.pid)
    assert processes.start_time(os.getpid()) is None


def test_a_forked_watcher_acts_once_what_it_watches_is_gone(tmp_path):
    """watch_in_process: the watcher kills the watched process once the other one is gone."""
    target = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        processes.watch_in_process(gone=lambda: not processes.alive(other.pid),
                                   act=lambda: os.kill(target.pid, signal.SIGKILL),
                                   done=lambda: not processes.alive(target.pid))
        time.sleep(1.5)
        assert target.poll() is None  # the other still there: nothing done
        other.kill()
        other.wait()
        assert target.wait(timeout=10) == -signal.SIGKILL
    finally:
        for proc in (target, other):
            proc.kill()
            proc.wait()


def test_a_thread_watcher_calls_back_once_its_condition_fails():
    seen = []
    state = {"there": True}
    processes.watch_in_thread(lambda: state["there"], lambda: seen.append(time.monotonic()), "test-watch")
    time.sleep(0.7)
    assert seen == []
    state["there"] = False
    deadline = time.monotonic() + 5
    while not seen and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(seen) == 1


@pytest.mark.parametrize("needle", ["/proc/{", "/proc/self/stat", "getppid() ==", "os.fork()"])
def test_process_liveness_and_watching_live_in_one_module(needle):
    """Issue 27.4: three /proc parsers and three parent-death watchers were one each per module."""
    package = Path(auvctl.__file__).parent
    where = sorted(str(p.relative_to(package)) for p in package.rglob("*.py")
                   if needle in p.read_text() and p.name != "processes.py")
    assert where == [], where


@pytest.mark.parametrize("needle", ["Parallel(", "AutoExecutor(", "ProcessPoolExecutor(", "map_array(",
                                    "ray.remote(num_cpus", 'get_context("spawn")'])
def test_where_work_runs_lives_in_one_module(needle):
    """Issue 27.4: a sweep's jobs (Hydra's launchers), an eval's chunks and tune's workers each
    had process code of their own; now auvctl.app.executors alone starts work elsewhere (the
    tracking process and figure renderers, which serve a run, are auvctl.forked's)."""
    package = Path(auvctl.__file__).parent
    where = sorted(str(p.relative_to(package)) for p in package.rglob("*.py")
                   if needle in p.read_text() and p.name != "executors.py")
    assert where == [], where
