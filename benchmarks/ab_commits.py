"""A commit against this working tree, measured alternating in one run (the machine is noisy).

The base commit is checked out in a temporary git worktree and run from it (``PYTHONPATH`` puts
its ``auvctl`` ahead of the installed one; its ``conf/`` is linked in as ``auvctl/conf``, as the
installed package has it), with this checkout's virtual environment. Rounds alternate the order
(base, new; new, base; ...), so drift hits both alike; the medians and their ratio are printed as
JSON.

    python benchmarks/ab_commits.py --base 8b05d26 --bench sim [--rounds 5]
    python benchmarks/ab_commits.py --base 8b05d26 --bench cli [--rounds 9]

``sim`` runs each tree's own ``benchmarks/bench_sim.py`` (steps per second: higher is better);
``cli`` times ``auvctl --help`` and ``auvctl compare --json`` on a warm store, each tree in a
folder of its own (seconds: lower is better).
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
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SIM_KEYS = ("single_steps_per_s", "single_steps_per_s_no_traces", "batched_vehicle_steps_per_s",
            "batched_vehicle_steps_per_s_no_noise")


def _env(tree: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(tree))


def _timed(tree: Path, args: list[str], cwd: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "auvctl", *args], cwd=cwd, env=_env(tree), check=True, capture_output=True)
    return time.perf_counter() - t0


def measure_sim(tree: Path) -> dict[str, float]:
    out = subprocess.run([sys.executable, str(tree / "benchmarks" / "bench_sim.py")], cwd=tree, env=_env(tree),
                         check=True, capture_output=True, text=True).stdout
    result = json.loads(out[out.index("{"):])
    return {key: float(result[key]) for key in SIM_KEYS}


def measure_cli(tree: Path, folder: str) -> dict[str, float]:
    return {"help_s": _timed(tree, ["--help"], folder), "compare_s": _timed(tree, ["compare", "--json"], folder)}


def bootstrap_interval(values: list[float], draws: int = 10_000, seed: int = 0) -> list[float]:
    """A bootstrap 95 % interval of the median of ``values`` (percentiles of resampled medians)."""
    import random

    rng = random.Random(seed)
    medians = sorted(statistics.median(rng.choices(values, k=len(values))) for _ in range(draws))
    return [round(medians[int(0.025 * draws)], 3), round(medians[int(0.975 * draws) - 1], 3)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="the commit to compare this working tree against")
    parser.add_argument("--bench", choices=("sim", "cli"), required=True)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    base = Path(tempfile.mkdtemp(prefix="auvctl-ab-")) / "base"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(base), args.base], check=True)
    try:
        if not (base / "auvctl" / "conf").exists():  # commits before 2026-12-17 have no link
            (base / "auvctl" / "conf").symlink_to(base / "conf")
        trees = {"base": base, "new": REPO}
        folders = {name: tempfile.mkdtemp(prefix=f"auvctl-ab-{name}-") for name in trees}
        if args.bench == "cli":
            for name, tree in trees.items():  # a warm store and warm kernel caches, for both
                _timed(tree, ["compare", "--json"], folders[name])
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for r in range(args.rounds):
            for name in (("base", "new") if r % 2 == 0 else ("new", "base")):
                tree = trees[name]
                runs[name].append(measure_sim(tree) if args.bench == "sim" else measure_cli(tree, folders[name]))
                print(f"round {r + 1}/{args.rounds} {name}: {runs[name][-1]}", file=sys.stderr, flush=True)
        keys = list(runs["new"][0])
        medians = {name: {k: statistics.median(m[k] for m in runs[name]) for k in keys} for name in trees}
        paired = {k: [n[k] / b[k] for n, b in zip(runs["new"], runs["base"], strict=True)] for k in keys}
        print(json.dumps({
            "base": args.base, "bench": args.bench, "rounds": args.rounds,
            "runs": runs, "medians": medians,
            "new_over_base": {k: round(medians["new"][k] / medians["base"][k], 3) for k in keys},
            # each round's new/base (the two ran back to back: drift cancels), their median and a
            # bootstrap 95 % interval of that median: "within 5 %" holds where it lies in [0.95, 1.05]
            "paired_median": {k: round(statistics.median(v), 3) for k, v in paired.items()},
            "paired_median_95": {k: bootstrap_interval(v) for k, v in paired.items()},
        }, indent=1))
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], check=False)


if __name__ == "__main__":
    main()
