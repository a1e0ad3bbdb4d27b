"""The CLI's training loop against the same Trainer driven from Python, alternating, in one run.
Prints JSON.

Both train `experiment=paper_training` from scratch for the same episodes (warm-up 500 steps,
evaluation and checkpoints only at the end), each in a fresh process in a fresh folder:

- python: ``Trainer.from_config(cfg)`` and ``run_episode()`` until done, timed around the loop;
- cli: ``auvctl train --json`` with the same overrides; its reported ``steps_per_s`` (the loop
  with its per-episode MLflow metrics, the progress bar, the final evaluation and checkpoint).

Target (benchmarks/train_target.json, ``cli_over_python``): the CLI's rate at least 0.95 of
Python's, the median of the per-pair ratios.

    python benchmarks/bench_train_loop.py [--episodes 40] [--pairs 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = json.loads((Path(__file__).with_name("train_target.json")).read_text())


def overrides(episodes: int) -> list[str]:
    return ["experiment=paper_training", f"trainer.episodes={episodes}", "trainer.warmup_steps=500",
            "trainer.eval_every=100000", "trainer.checkpoint_every=100000", "trainer.eval_seeds=1",
            "mlflow.log_figures=false"]


def python_loop(episodes: int) -> float:
    """Run in its own process (``--one``): the Trainer's env steps/s over its loop."""
    from auvctl.compose import compose_config
    from auvctl.rl.train import Trainer

    trainer = Trainer.from_config(compose_config("train", overrides(episodes)))
    t0 = time.perf_counter()
    while trainer.state.episode < episodes:
        trainer.run_episode()
    return trainer.state.global_step / (time.perf_counter() - t0)


def fresh_process(kind: str, episodes: int) -> float:
    with tempfile.TemporaryDirectory() as folder:
        if kind == "python":
            command = [sys.executable, __file__, "--one", str(episodes)]
        else:
            command = [sys.executable, "-m", "auvctl", "train", "--json", *overrides(episodes)]
        done = subprocess.run(command, cwd=folder, capture_output=True, text=True, check=True)
    if kind == "python":
        return float(done.stdout.strip().splitlines()[-1])
    return float(json.loads(done.stdout)["runs"][0]["train"]["steps_per_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=40, help="episodes of 1,000 env steps per run")
    parser.add_argument("--pairs", type=int, default=3, help="alternating (python, cli) pairs")
    parser.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        print(python_loop(args.one))
        return
    python, cli = [], []
    for _ in range(args.pairs):  # alternating, so the machine's drift hits both alike
        python.append(fresh_process("python", args.episodes))
        cli.append(fresh_process("cli", args.episodes))
    ratios = [c / p for p, c in zip(python, cli, strict=True)]
    ratio = statistics.median(ratios)
    print(json.dumps({
        "episodes": args.episodes,
        "python_steps_per_s": [round(r, 1) for r in python],
        "cli_steps_per_s": [round(r, 1) for r in cli],
        "cli_over_python_per_pair": [round(r, 3) for r in ratios],
        "cli_over_python": round(ratio, 3),
        "target": TARGETS["cli_over_python"],
        "meets_target": ratio >= TARGETS["cli_over_python"],
    }, indent=2))


if __name__ == "__main__":
    main()
