"""Monte-Carlo members per second: the engine's batched path against one process per member.

A member is one 20 s episode of the evaluation scenario (IISMC, Table 3's gains, Eq. 28
disturbance, sensor noise) with its own noise seed. Batched: ``auvctl.evaluation.evaluate``
over N seeds in this process (what `auvctl eval eval.seeds=N`, each `auvctl tune` trial and
each sweep job run). Baselines in the same run, each a fresh process per member:

- ``library``: ``python -c`` that composes the config and runs one seed (the least a
  process-per-member scheme can cost: interpreter, imports, cached kernels);
- ``cli``: ``auvctl eval eval.seeds=[k]``, a job of a multirun as it stands (with its
  MLflow run and figures), on a warm store.

Also the wall time of the whole `auvctl eval eval.seeds=N` command. Prints JSON.

    python benchmarks/bench_batch.py [--members 1000] [--processes 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

ONE_MEMBER = """
from auvctl.compose import compose_config
from auvctl.control import build_controller
from auvctl.evaluation import evaluate
from auvctl.sim import Scenario
cfg = compose_config("eval", ["controller=iismc", "eval.seeds=[{seed}]"])
scenario = Scenario.from_config(cfg)
evaluate(scenario, build_controller(cfg.controller, scenario), cfg.eval.seed_list(), "iismc")
"""


def batched(members: int) -> float:
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.evaluation import evaluate
    from auvctl.sim import Scenario

    cfg = compose_config("eval", ["controller=iismc"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    evaluate(scenario, controller, [0, 1], "iismc")  # kernels loaded, untimed
    t0 = time.perf_counter()
    ev = evaluate(scenario, controller, list(range(members)), "iismc")
    wall = time.perf_counter() - t0
    assert all(s == "completed" for s in ev.batch.status)
    return members / wall


def per_process(code: str | None, cli: list[str] | None, processes: int, cwd: str) -> float:
    """Members per second when each member is its own process (median of ``processes``)."""
    times = []
    for seed in range(processes):
        cmd = [sys.executable, "-c", code.format(seed=seed)] if code else [*cli, f"eval.seeds=[{seed}]"]
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=cwd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return 1.0 / statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--members", type=int, default=1000)
    parser.add_argument("--processes", type=int, default=3, help="processes timed per baseline")
    args = parser.parse_args()
    auvctl = [sys.executable, "-m", "auvctl", "eval", "controller=iismc", "--json"]
    with tempfile.TemporaryDirectory() as cwd:
        subprocess.run([*auvctl, "eval.seeds=1"], cwd=cwd, check=True, capture_output=True)  # the store exists
        rate = batched(args.members)
        library = per_process(ONE_MEMBER, None, args.processes, cwd)
        cli = per_process(None, auvctl, args.processes, cwd)
        t0 = time.perf_counter()
        subprocess.run([*auvctl, f"eval.seeds={args.members}"], cwd=cwd, check=True, capture_output=True)
        command_s = time.perf_counter() - t0
    print(json.dumps({
        "members": args.members,
        "batched_members_per_s": round(rate, 1),
        "baseline_process_per_member_library_members_per_s": round(library, 3),
        "baseline_process_per_member_cli_members_per_s": round(cli, 3),
        "speedup_vs_library_process": round(rate / library, 1),
        "speedup_vs_cli_process": round(rate / cli, 1),
        f"auvctl_eval_{args.members}_seeds_wall_s": round(command_s, 2),
    }, indent=2))


if __name__ == "__main__":
    main()
