"""Nothing fails because the machine is slow (issue 27.1): with busy loops holding the load at 8
times the cores, a 4-job joblib sweep and 4 commands started at once, each on a fresh folder (the
store created under load, by racing processes), all complete. A local store's calls are waited
for as long as its tracking process lives, however long the machine makes them take
(auvctl.tracking.process)."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.live

CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
HOGS = 8 * CORES
# Far below the default 60 s: under the elapsed-time rule this replaced, every command here failed
# on a 2-core machine (a local store's call outlived it); a local store must not be timed out at all.
TIMEOUT = "mlflow.timeout_s=2"


@pytest.fixture()
def load():
    """HOGS busy loops, ended (and reaped) however the test ends."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(HOGS)]
    try:
        time.sleep(2.0)
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
        for hog in hogs:
            hog.wait(timeout=30)


def _start(folder: Path, *args: str) -> subprocess.Popen:
    folder.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}  # the default store: runs/mlflow.db
    return subprocess.Popen([sys.executable, "-m", "auvctl", *args], cwd=folder, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _statuses(db: Path) -> list[str]:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30) as conn:
        return sorted(status for (status,) in conn.execute("SELECT status FROM runs"))


def test_a_loaded_machine_fails_nothing(load, tmp_path):
    t0 = time.monotonic()
    sweep = _start(tmp_path / "sweep", "sweep", "controller=iismc", "controller.lam=2,4,6,8", "sim.duration=2",
                   "eval.seeds=2", "executor.jobs=4", "mlflow.log_figures=false",
                   TIMEOUT, "--json")
    at_once = [_start(tmp_path / "at-once", "simulate", "sim.duration=1", "mlflow.log_figures=false", TIMEOUT)
               for _ in range(4)]
    try:
        said = [proc.communicate(timeout=900) for proc in at_once]
        out, err = sweep.communicate(timeout=900)
    finally:
        for proc in (sweep, *at_once):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    elapsed = time.monotonic() - t0
    assert all(hog.poll() is None for hog in load), "a busy loop ended early: the machine was not loaded throughout"
    load_average = os.getloadavg()[0]
    print(f"{HOGS} busy loops on {CORES} cores, load average {load_average:.1f} at the end, {elapsed:.0f} s")
    for proc, (_, stderr) in zip(at_once, said, strict=True):
        assert proc.returncode == 0, stderr[-3000:]
    assert _statuses(tmp_path / "at-once" / "runs" / "mlflow.db") == ["FINISHED"] * 4
    assert sweep.returncode == 0, err[-3000:]
    report = json.loads(out)
    assert [r["status"] for r in report["runs"]] == ["completed"] * 4, report["runs"]
    assert _statuses(tmp_path / "sweep" / "runs" / "mlflow.db") == ["FINISHED"] * 5  # the parent and its 4 jobs
