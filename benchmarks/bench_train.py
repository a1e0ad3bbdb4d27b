"""Training speed: env steps/s with one gradient update per step, auvctl's DDPG against
Stable-Baselines3's DDPG on the same environment, in the same run. Prints JSON.

Both: `auvctl/IISMCTuning-v0` in the paper's training setting (experiment=paper_training:
10 s episodes at dt = 0.01, a policy step every control step), 1 torch thread, batch 128,
actor 128-64, critic 128-64 (SB3's critic takes the action at its input,
ours at the second layer: the closest SB3 allows), Gaussian exploration sigma 0.2, a
uniform-random warm-up of the same length, one update per env step. Target: >= 2x SB3.
Also reports the wall time of the paper-scale run (200 episodes x 1,000 steps): the one
recorded with the paper_eq26 policy (``auvctl train`` end to end), and this run's rate times
200,000 steps. And the default preset's (env=schedule) full scale, the way a user runs it:
``auvctl train --seeds 3`` (200 episodes of 100 policy steps per seed, two processes on the two
cores) end to end in a fresh folder; target <= 300 s (benchmarks/train_target.json).

    pip install -e ".[bench]"     # stable-baselines3: a benchmark-only extra
    python benchmarks/bench_train.py [--steps 3000] [--warmup 500] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PAPER = "experiment=paper_training"
TARGETS = json.loads((Path(__file__).with_name("train_target.json")).read_text())


def ours(steps: int, warmup: int) -> float:
    from auvctl.compose import compose_config
    from auvctl.rl.train import Trainer

    cfg = compose_config("train", [PAPER, f"trainer.warmup_steps={warmup}"])
    trainer = Trainer.from_config(cfg)
    while trainer.state.global_step < warmup:  # the same warm-up as SB3's learning_starts, untimed
        trainer.run_episode()
    start, t0 = trainer.state.global_step, time.perf_counter()
    while trainer.state.global_step - start < steps:
        trainer.run_episode()
    return (trainer.state.global_step - start) / (time.perf_counter() - t0)


def stable_baselines3(steps: int, warmup: int) -> float:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import auvctl.rl  # noqa: F401 - registers the environment

    torch.set_num_threads(1)
    env = gym.make("auvctl/IISMCTuning-v0", overrides=(PAPER,))
    model = DDPG("MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=warmup,
                 batch_size=128, tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1,
                 action_noise=NormalActionNoise(np.zeros(6), 0.2 * np.ones(6)),
                 policy_kwargs={"net_arch": {"pi": [128, 64], "qf": [128, 64]}}, device="cpu", seed=0, verbose=0)

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == warmup:
                self.t0 = time.perf_counter()
            return True

    clock = Clock()
    model.learn(total_timesteps=warmup + steps, callback=clock)
    return steps / (time.perf_counter() - clock.t0)


def shipped_run() -> dict:
    from auvctl.control.diismc import shipped_policy_path

    summary = shipped_policy_path("paper_eq26").with_name("summary.json")
    if not summary.is_file():
        return {}
    data = json.loads(summary.read_text())
    return {"shipped_run_wall_time_s": round(data["wall_time_s"], 1),
            "shipped_run_steps_per_s": round(data["steps_per_s"], 1), "shipped_run_env_steps": data["env_steps"]}


def schedule_seeds(seeds: int = 3) -> dict:
    """`auvctl train --seeds N` at the default preset's full scale, end to end, in a fresh folder."""
    with tempfile.TemporaryDirectory() as folder:
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "auvctl", "train", "--seeds", str(seeds), "--json",
                               "mlflow.log_figures=false"], cwd=folder, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if done.returncode != 0:
        return {"schedule_seeds_error": done.stderr.strip().splitlines()[-1:]}
    training = json.loads(done.stdout)["sweep"]["training"]
    return {"schedule_seeds": seeds, "schedule_seeds_wall_s": round(wall, 1),
            "schedule_seeds_eval_pose_rms": [row["eval.pose_rms"] for row in training["seeds"]]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps (after the warm-up)")
    parser.add_argument("--warmup", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3, help="alternating pairs (ours, SB3); medians reported")
    parser.add_argument("--no-schedule", action="store_true", help="skip the 3-seed run of the default preset")
    args = parser.parse_args()
    import statistics

    import torch

    torch.set_num_threads(1)
    ours_runs, sb3_runs = [], []
    for _ in range(args.repeats):  # alternating, so the machine's drift hits both alike
        ours_runs.append(ours(args.steps, args.warmup))
        sb3_runs.append(stable_baselines3(args.steps, args.warmup))
    ours_rate, sb3_rate = statistics.median(ours_runs), statistics.median(sb3_runs)
    schedule = {} if args.no_schedule else schedule_seeds()
    print(json.dumps({
        "timed_steps": args.steps,
        "auvctl_ddpg_steps_per_s": round(ours_rate, 1),
        "auvctl_ddpg_runs": [round(r, 1) for r in ours_runs],
        "baseline_sb3_ddpg_steps_per_s": round(sb3_rate, 1),
        "baseline_sb3_ddpg_runs": [round(r, 1) for r in sb3_runs],
        "speedup": round(ours_rate / sb3_rate, 2),
        "speedup_per_pair": [round(a / b, 2) for a, b in zip(ours_runs, sb3_runs, strict=True)],
        "paper_scale_estimate_s": round(200_000 / ours_rate, 1),
        **shipped_run(),
        **schedule,
        "targets": TARGETS,
        "meets_targets": ours_rate / sb3_rate >= TARGETS["speedup"] and (args.no_schedule or schedule.get(
            "schedule_seeds_wall_s", float("inf")) <= TARGETS["schedule_seeds_wall_s"]),
    }, indent=2))


if __name__ == "__main__":
    main()
