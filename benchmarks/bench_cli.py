"""Command-line latency: `auvctl --help` and `auvctl compare` on a warm store. Prints JSON.

Targets: --help <= 0.4 s; compare <= 5 s wall on a warm store (one that exists already).
Baselines in the same run: a bare `python -c pass` (the interpreter's own start-up), and the
same compare with its MLflow calls made in-process (AUVCTL_TRACKING_PROCESS=0) instead of in
the tracking process that loads MLflow while the CLI composes and simulates. The two
compares alternate, so the machine's drift hits both alike.

    python benchmarks/bench_cli.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def wall(cmd: list[str], cwd: str, env: dict[str, str] | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    auvctl = [sys.executable, "-m", "auvctl"]
    with tempfile.TemporaryDirectory() as cwd:
        python_s = min(wall([sys.executable, "-c", "pass"], cwd) for _ in range(args.repeats))
        help_s = min(wall([*auvctl, "--help"], cwd) for _ in range(args.repeats))
        t0 = time.perf_counter()
        subprocess.run([*auvctl, "compare", "--json"], cwd=cwd, check=True, capture_output=True)
        cold_s = time.perf_counter() - t0
        in_process = {**os.environ, "AUVCTL_TRACKING_PROCESS": "0"}
        forked, inline = [], []
        for _ in range(args.repeats):
            forked.append(wall([*auvctl, "compare", "--json"], cwd))
            inline.append(wall([*auvctl, "compare", "--json"], cwd, in_process))
        compare_s = statistics.median(forked)
    print(json.dumps({
        "python_startup_s": round(python_s, 3),
        "help_s": round(help_s, 3),
        "compare_fresh_store_s": round(cold_s, 2),
        "compare_warm_store_s": round(compare_s, 2),
        "compare_warm_store_runs_s": [round(t, 2) for t in forked],
        "baseline_compare_in_process_s": round(statistics.median(inline), 2),
        "baseline_compare_in_process_runs_s": [round(t, 2) for t in inline],
        "targets": {"help_s": 0.4, "compare_warm_store_s": 5.0},
        "meets_targets": help_s <= 0.4 and compare_s <= 5.0,
    }, indent=2))


if __name__ == "__main__":
    main()
