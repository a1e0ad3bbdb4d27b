"""Issue 16: what a hostile user, a crash or a race must not break. (Item 1, checkpoints that
would run code, is in tests/test_train.py and tests/test_train_cli.py.)"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

UNKNOWN = "0123456789abcdef0123456789abcdef"


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}


def _start(folder: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "auvctl", *args], cwd=folder, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _store_state(db: Path) -> tuple[str, list[str], str]:
    with sqlite3.connect(db) as con:
        integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
        tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        revision = con.execute("SELECT version_num FROM alembic_version").fetchone()[0]
    return integrity, tables, revision


def test_an_unknown_run_id_creates_no_store(tmp_path):
    for args in (("eval", "--controller", "diismc", f"policy=runs:/{UNKNOWN}/policy", "--seeds", "1"),
                 ("train", "--resume", UNKNOWN)):
        done = _start(tmp_path, *args)
        out, err = done.communicate(timeout=300)
        assert done.returncode == 2, err
        assert len([line for line in err.splitlines() if line.strip()]) == 1 and UNKNOWN in err, err
        assert not (tmp_path / "runs" / "mlflow.db").exists()


def test_concurrent_starts_on_a_fresh_folder_leave_a_sound_store(tmp_path):
    """compare, simulate, an unknown runs:/ policy and an unknown --resume, started together on a
    fresh folder, again and again: the store is whole and at the revision a lone start gives."""
    alone = tmp_path / "alone"
    alone.mkdir()
    first = _start(alone, "simulate", "sim.duration=0.2", "mlflow.log_figures=false")
    assert first.wait(timeout=300) == 0, first.stderr.read()
    _, _, head = _store_state(alone / "runs" / "mlflow.db")
    short = ("sim.duration=0.3", "mlflow.log_figures=false", "mlflow.log_timeseries=false")
    for attempt in range(3):
        folder = tmp_path / f"race{attempt}"
        folder.mkdir()
        procs = {
            "compare": _start(folder, "compare", "--seeds", "1", *short),
            "simulate": _start(folder, "simulate", *short),
            "eval": _start(folder, "eval", "--controller", "diismc", f"policy=runs:/{UNKNOWN}/policy", "--seeds",
                           "1", *short),
            "train": _start(folder, "train", "--resume", UNKNOWN),
        }
        codes = {name: p.wait(timeout=600) for name, p in procs.items()}
        errors = {name: p.stderr.read() for name, p in procs.items()}
        assert codes == {"compare": 0, "simulate": 0, "eval": 2, "train": 2}, errors
        integrity, tables, revision = _store_state(folder / "runs" / "mlflow.db")
        assert integrity == "ok" and revision == head, (attempt, integrity, revision, head)
        assert not [t for t in tables if t.startswith("_alembic_tmp")], tables
        again = _start(folder, "simulate", *short)  # the store still works
        assert again.wait(timeout=300) == 0, again.stderr.read()



@pytest.mark.parametrize("args, key", [
    (("simulate", "controller.model.mass=11"), "controller.model"),
    (("simulate", "seed=99999999999999999999999"), "seed"),
    (("eval", "eval.seeds=1000000000"), "eval.seeds"),
    (("eval", "eval.seeds=[0,-1]"), "eval.seeds"),
    (("simulate", "sim.dt=1e-9"), "sim.dt"),
    (("simulate", "sim.duration=1e9"), "sim.duration"),
    (("train", "trainer.buffer_size=1000000000000"), "trainer.buffer_size"),
    (("tune", "tune.storage=junk://x", "--trials", "1"), "tune.storage"),
    (("ui", "--port", "-1"), "--port"),
    (("ui", "--port", "99999"), "--port"),
])
def test_bad_input_is_one_line_naming_the_key(cli, workdir, args, key):
    """Refused before anything is allocated or any run or store is created (issue 16, item 5)."""
    result = cli(*args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in result.output, result.output
    assert not (workdir / "runs" / "mlflow.db").exists()


def test_a_junk_optuna_store_is_named(cli, workdir):
    (workdir / "runs").mkdir(exist_ok=True)
    (workdir / "runs" / "optuna.db").write_bytes(b"not a database" * 100)
    try:
        result = cli("tune", "--trials", "1")
    finally:
        (workdir / "runs" / "optuna.db").unlink()
    assert result.exit_code == 2 and "tune.storage" in result.output and "optuna.db" in result.output, result.output
