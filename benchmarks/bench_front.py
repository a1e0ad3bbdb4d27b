"""The constant-gain front: `auvctl front` with 200 trials on 10 eval seeds, against a trial at a time.

Target (benchmarks/front_target.json): the whole command, 200 trials of IISMC's constant gains
(NSGA-II, generations of 25, the default wide box) on the evaluation scenario over 10 seeds (20 s
episodes: 2,000 of them), the references (SMC, IISMC, DIISMC) placed on the front, its MLflow run
with table and figure, in <= 60 s on this 2-core machine, on a warm store.

Also, in this process, the same 200 x 10 search split into its parts (the batched engine calls,
and Optuna with the store), on the default sqlite store and on a journal file; and the baseline:
the same 200 gain sets evaluated a trial at a time, as `auvctl tune` does (`evaluate`: one engine
call per trial, plus its recorded first seed), and Optuna asking a generation straight from the
sqlite store (measured on a 50-trial generation only: it is that slow). Prints JSON.

    python benchmarks/bench_front.py [--trials 200] [--seeds 10]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = json.loads((Path(__file__).parent / "front_target.json").read_text())


def whole_command(cwd: str, trials: int, seeds: int) -> tuple[float, dict]:
    cmd = [sys.executable, "-m", "auvctl", "front", "--trials", str(trials), f"eval.seeds={seeds}",
           "--study", "bench", "--json"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, json.loads(out.stdout)["runs"][0]["front"]


def in_process(cwd: str, trials: int, seeds: int, storage: str) -> dict[str, float]:
    """The search alone: its engine calls timed apart from the rest (Optuna, the store)."""
    import optuna

    import auvctl.app.jobs.front as front
    from auvctl.compose import compose_config
    from auvctl.sim import Scenario

    cfg = compose_config("front", [f"front.storage={storage}", "front.study=inproc", f"eval.seeds={seeds}"])
    scenario = Scenario.from_config(cfg)
    front.evaluate_gain_batch(cfg, scenario, [{"lam1": 2.0}], [0])  # kernels loaded, untimed
    engine = 0.0
    original = front.evaluate_gain_batch

    def timed(*args, **kwargs):
        nonlocal engine
        t = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            engine += time.perf_counter() - t

    front.evaluate_gain_batch = timed
    try:
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        stored = optuna.create_study(study_name="inproc", storage=front._storage(storage), load_if_exists=True,
                                     directions=["minimize", "minimize"])
        t0 = time.perf_counter()
        front.search(cfg, scenario, stored, trials, cfg.eval.seed_list())
        wall = time.perf_counter() - t0
    finally:
        front.evaluate_gain_batch = original
    return {"search_s": round(wall, 2), "engine_s": round(engine, 2), "optuna_and_store_s": round(wall - engine, 2)}


def trial_at_a_time(trials: list[dict], seeds: int) -> float:
    """The same gain sets, one `evaluate` (engine call plus recorded first seed) per trial."""
    import dataclasses

    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.evaluation import evaluate
    from auvctl.sim import Scenario

    cfg = compose_config("front", [f"eval.seeds={seeds}"])
    scenario = Scenario.from_config(cfg)
    names = list(cfg.front.search)
    t0 = time.perf_counter()
    for t in trials:
        ctrl = dataclasses.replace(cfg.controller, **{k: t[k] for k in names})
        evaluate(scenario, build_controller(ctrl, scenario), cfg.eval.seed_list(), "iismc")
    return time.perf_counter() - t0


def ask_from_store(cwd: str, population: int = 50) -> float:
    """One NSGA-II generation asked straight from the sqlite store, no evaluation (the baseline of
    the in-memory copy :func:`auvctl.app.jobs.front.search` asks from)."""
    import optuna
    from optuna.distributions import FloatDistribution

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name="ask", storage=f"sqlite:///{cwd}/ask.db", directions=["minimize"] * 2,
                                sampler=optuna.samplers.NSGAIISampler(population_size=population, seed=0))
    space = {k: FloatDistribution(0.01, 10.0, log=True) for k in ("lam1", "mu", "xi", "lam", "beta", "a")}
    t0 = time.perf_counter()
    for _ in range(population):
        study.ask(space)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    auvctl = [sys.executable, "-m", "auvctl"]
    with tempfile.TemporaryDirectory() as cwd:
        subprocess.run([*auvctl, "eval", "eval.seeds=1", "sim.duration=1", "--json"], cwd=cwd, check=True,
                       capture_output=True)  # the MLflow store exists
        command_s, result = whole_command(cwd, args.trials, args.seeds)
        sqlite = in_process(cwd, args.trials, args.seeds, f"sqlite:///{cwd}/inproc.db")
        journal = in_process(cwd, args.trials, args.seeds, f"journal:///{cwd}/inproc.log")
        baseline = trial_at_a_time(result["trials"], args.seeds)
        ask_s = ask_from_store(cwd)
    members = args.trials * args.seeds
    print(json.dumps({
        "trials": args.trials, "seeds": args.seeds, "episodes": members,
        "front_command_s": round(command_s, 2),
        "target_s": TARGET["target_s"], "meets_target": command_s <= TARGET["target_s"],
        "front_size": len(result["front"]), "pruned": result["pruned"],
        "search_sqlite": sqlite, "search_journal": journal,
        "engine_members_per_s": round(members / sqlite["engine_s"], 1),
        "baseline_trial_at_a_time_evaluate_s": round(baseline, 2),
        "speedup_engine_vs_trial_at_a_time": round(baseline / sqlite["engine_s"], 2),
        "baseline_nsga2_ask_50_from_sqlite_s": round(ask_s, 2),
        "references": {k: {o: v.get(o) for o in result["objectives"]} for k, v in result["references"].items()},
    }, indent=2))


if __name__ == "__main__":
    main()
