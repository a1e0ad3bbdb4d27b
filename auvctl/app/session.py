"""What the application hands around instead of keeping it in module globals."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

RUNS_DIR = Path("runs")  # outputs, checkpoints, auvctl's own configs and the default store, in the working folder


@dataclass
class Lifetime:
    """What ``main()`` learns of the command its process ran, to choose how the process ends."""

    ran: bool = False  # a run command ran to its report: everything is written, closed, ended
    used_workers: bool = False  # joblib's workers ran its jobs: their exit handlers must run
