"""Scaling out on this 2-core machine: a 16-job sweep serial, through joblib and through Ray, and a
chunked Monte-Carlo evaluation in local processes and on Ray, against one process. Prints JSON.

1. `auvctl sweep controller=iismc controller.lam=1,...,16 sim.duration=20 eval.seeds=2 --json`, the
   whole command in a fresh working folder each: (a) the default launcher with `--no-batch` (16 Hydra
   jobs one after another: the serial baseline), (b) `--jobs 2` (joblib's workers), (c) `executor=ray`
   on a local Ray head (2 CPUs, 127.0.0.1) this script starts; and, for reference, the default batched
   sweep (one batched evaluation). Every variant tracks to the same live `mlflow server` (sqlite backend)
   this script starts, so each pays the same store. One Ray sweep runs first, untimed: Ray's first
   sweep pays its workers' start-up. Reported: wall seconds and the ratio to serial (no target).
2. In this process: `evaluate` (IISMC, 100,000 seeds of 2 s, the single-process batched path, numba's
   parallel loop on both cores) against `evaluate_chunked` with 8 chunks, through `local_map` (fresh
   spawned processes, paid every call) and `ray_map` (tasks on the same head; one small untimed call
   first). Also checked: the merged statistics equal the single-process ones (batch.error_stats).

Target (benchmarks/scale_target.json): chunked members/s >= 0.8x the single-process batched path, for
both executors. The Ray head and the mlflow server are stopped by their process groups at the end.

    python benchmarks/bench_scale.py [--duration 20] [--seeds 2] [--mc-seeds 100000] [--mc-duration 2.0]
                                     [--chunks 8]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = json.loads((Path(__file__).parent / "scale_target.json").read_text())
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from live import ray_env, start_mlflow, start_ray, stop_group  # noqa: E402 - the services' one recipe

JOBS = 16


def sweep(root: Path, name: str, env: dict[str, str], args: list[str]) -> float:
    cwd = root / "sweeps" / name
    cwd.mkdir(parents=True)
    cmd = [sys.executable, "-m", "auvctl", "sweep", *args, "--json"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    print(f"sweep {name}: {wall:.1f} s", file=sys.stderr)
    report = json.loads(done.stdout) if done.stdout.strip().startswith("{") else {}
    runs = report.get("runs", [])
    if done.returncode != 0 or len(runs) != JOBS or any(r["status"] != "completed" for r in runs):
        raise RuntimeError(f"sweep {name} failed ({done.returncode}): {done.stdout[-1500:]}\n{done.stderr[-3000:]}")
    return wall


def sweeps(root: Path, tracking: str, address: str, env: dict[str, str], duration: float, seeds: int) -> dict:
    common = ["controller=iismc", "controller.lam=" + ",".join(str(k) for k in range(1, JOBS + 1)),
              f"sim.duration={duration}", f"eval.seeds={seeds}", f"mlflow.tracking_uri={tracking}"]
    ray = ["executor=ray", f"executor.ray.address={address}"]
    warmup_s = sweep(root, "ray_warmup", env, [*common, *ray])
    walls = {"serial_no_batch": sweep(root, "serial", env, [*common, "--no-batch"]),
             "joblib_2": sweep(root, "joblib", env, [*common, "--jobs", "2"]),
             "ray": sweep(root, "ray", env, [*common, *ray]),
             "batched_default": sweep(root, "batched", env, common)}
    serial = walls["serial_no_batch"]
    return {"jobs": JOBS, "duration_s": duration, "seeds": seeds, "ray_warmup_sweep_s": round(warmup_s, 2),
            "wall_s": {k: round(v, 2) for k, v in walls.items()},
            "over_serial": {k: round(v / serial, 3) for k, v in walls.items() if k != "serial_no_batch"},
            "speedup_vs_serial": {k: round(serial / v, 2) for k, v in walls.items() if k != "serial_no_batch"}}


def monte_carlo(n: int, duration: float, chunks: int) -> dict:
    import numpy as np

    from auvctl.app.executors import local_map, ray_map, ray_session
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.evaluation import evaluate, evaluate_chunked
    from auvctl.sim import Scenario

    cfg = compose_config("eval", ["controller=iismc", f"sim.duration={duration}", f"eval.seeds={n}"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    seeds = cfg.eval.seed_list()
    evaluate(scenario, controller, seeds[:10], "iismc")  # kernels compiled / loaded from the cache, untimed
    ray = ray_session()  # (joined for the measurements: RAY_ADDRESS's head)
    ray.__enter__()
    evaluate_chunked(scenario, controller, seeds[:10], "iismc", 2, ray_map)  # Ray's workers up, untimed

    def timed(run):
        t0 = time.perf_counter()
        ev = run()
        return time.perf_counter() - t0, ev

    single_s, single = timed(lambda: evaluate(scenario, controller, seeds, "iismc"))
    local_s, local = timed(lambda: evaluate_chunked(scenario, controller, seeds, "iismc", chunks, local_map))
    ray_s, on_ray = timed(lambda: evaluate_chunked(scenario, controller, seeds, "iismc", chunks, ray_map))
    ray.__exit__(None, None, None)

    def same(ev) -> bool:
        return bool(np.array_equal(ev.batch.error_stats, single.batch.error_stats))

    def differing(ev) -> dict:  # (the diagnosis where `same` fails: how many members, by how much)
        diff = np.abs(ev.batch.error_stats - single.batch.error_stats).reshape(n, -1)
        scale = np.abs(single.batch.error_stats).reshape(n, -1).max(axis=1)
        rel = diff.max(axis=1) / np.where(scale > 0, scale, 1.0)
        return {"count": int((diff.max(axis=1) > 0).sum()), "max_relative": float(rel.max())}

    rate = {"single": n / single_s, "local": n / local_s, "ray": n / ray_s}
    return {"seeds": n, "duration_s": duration, "chunks": chunks,
            "wall_s": {"single": round(single_s, 2), "chunked_local": round(local_s, 2),
                       "chunked_ray": round(ray_s, 2)},
            "members_per_s": {"single": round(rate["single"]), "chunked_local": round(rate["local"]),
                              "chunked_ray": round(rate["ray"])},
            "chunked_over_single": {"local": round(rate["local"] / rate["single"], 3),
                                    "ray": round(rate["ray"] / rate["single"], 3)},
            "merged_equals_single": {"local": same(local), "ray": same(on_ray)},
            "members_differing": {"local": differing(local), "ray": differing(on_ray)}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=20.0, help="sweep: sim.duration of each job")
    parser.add_argument("--seeds", type=int, default=2, help="sweep: eval.seeds of each job")
    parser.add_argument("--mc-seeds", type=int, default=100_000)
    parser.add_argument("--mc-duration", type=float, default=2.0)
    parser.add_argument("--chunks", type=int, default=8)
    args = parser.parse_args()
    started: list[subprocess.Popen] = []
    ray_driver = False
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "ray").mkdir()
        (root / "mlflow").mkdir()
        try:
            tracking = start_mlflow(root / "mlflow", started)
            address = start_ray(root / "ray", started)
            env = {**os.environ, **ray_env(root / "ray")}
            sweep_out = sweeps(root, tracking, address, env, args.duration, args.seeds)
            os.environ.update({**ray_env(root / "ray"), "RAY_ADDRESS": address})  # before the first ray call
            ray_driver = True
            mc = monte_carlo(args.mc_seeds, args.mc_duration, args.chunks)
        finally:
            if ray_driver:
                import ray

                ray.shutdown()
            for proc in reversed(started):
                stop_group(proc)
    need = TARGET["chunked_over_single"]
    print(json.dumps({
        "cores": os.cpu_count(), "sweep": sweep_out, "monte_carlo": mc,
        "targets": {"chunked_local_over_single": need, "chunked_ray_over_single": need},
        "meets_targets": all(v >= need for v in mc["chunked_over_single"].values()),
    }, indent=2))


if __name__ == "__main__":
    main()
