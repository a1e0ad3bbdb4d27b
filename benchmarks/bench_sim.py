"""Simulation throughput: single closed-loop IISMC episode and a batch of B members.

Prints one JSON object. Targets (2-core machine): single >= 100,000 steps/s after warm-up,
batched >= 1,000,000 vehicle-steps/s at B = 1024. The baseline in the same run is a careful
per-step numpy implementation of the same closed loop (plant + IISMC + RK4), so that the
speed-up is measured against a named reference on the same, noisy, machine.

    python benchmarks/bench_sim.py [--batch 1024] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def numpy_baseline_steps_per_s(n_steps: int = 400) -> float:
    """Per-step numpy closed loop (the style of a careful pure-Python simulator), no compilation."""
    from auvctl.sim import build

    _, scenario, ctrl = build("controller=iismc", "noise=none")
    model = scenario.plant.model
    m, minv = model.mass_matrix, model.mass_matrix_inv
    dl, dq = model.linear_damping, model.quadratic_damping
    wb = model.weight - model.buoyancy
    dist = scenario.disturbance
    gains = ctrl.gains
    lam, lam1, mu, xi, beta, a = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    helix = scenario.trajectory

    def jac(eta):
        ph, th, ps = eta[3:]
        c, s = np.cos, np.sin
        r = np.array([[c(ps) * c(th), -s(ps) * c(ph) + c(ps) * s(th) * s(ph), s(ps) * s(ph) + c(ps) * c(ph) * s(th)],
                      [s(ps) * c(th), c(ps) * c(ph) + s(ph) * s(th) * s(ps), -c(ps) * s(ph) + s(th) * s(ps) * c(ph)],
                      [-s(th), c(th) * s(ph), c(th) * c(ph)]])
        t = np.array([[1, s(ph) * np.tan(th), c(ph) * np.tan(th)], [0, c(ph), -s(ph)],
                      [0, s(ph) / c(th), c(ph) / c(th)]])
        j = np.zeros((6, 6))
        j[:3, :3], j[3:, 3:] = r, t
        return j

    def cross(a, b):  # np.cross costs ~37 us on 3-vectors (field notes)
        return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])

    def bias(eta, nu):
        p = m @ nu
        cn = np.concatenate([cross(nu[3:], p[:3]), cross(nu[:3], p[:3]) + cross(nu[3:], p[3:])])
        ph, th = eta[3], eta[4]
        g = np.array([wb * np.sin(th), -wb * np.cos(th) * np.sin(ph), -wb * np.cos(th) * np.cos(ph), 0, 0, 0])
        return cn + (dl + dq * np.abs(nu)) * nu + g

    def f(t, x, tau):
        eta, nu = x[:6], x[6:]
        return np.concatenate([jac(eta) @ nu, minv @ (tau + dist(t) - bias(eta, nu))])

    x = np.zeros(12)
    z = np.zeros(6)
    dt = scenario.dt
    t0 = time.perf_counter()
    for k in range(n_steps):
        t = k * dt
        ref = helix(t)
        j = jac(x[:6])
        e = x[:6] - ref.eta_d
        e[3:] = (e[3:] + np.pi) % (2 * np.pi) - np.pi
        e_dot = j @ x[6:] - ref.eta_d_dot
        g = np.where(np.abs(e) < beta, beta * np.sin(np.pi * e / (2 * beta)), beta * np.sign(e))
        s = lam * e + lam1 * e_dot + mu * z
        mag = np.where(np.abs(s) > 1.0, np.abs(s) ** a, np.abs(s))
        e_ddot = (-xi * mag * np.sign(s) - lam * e - lam * e_dot - mu * g) / lam1
        jd = (jac(x[:6] + 1e-7 * (j @ x[6:])) - j) / 1e-7  # J_dot by a directional difference
        nu_dot = np.linalg.solve(j, ref.eta_d_ddot + e_ddot - jd @ x[6:])
        tau = m @ nu_dot + bias(x[:6], x[6:]) - dist(t)
        k1 = f(t, x, tau)
        k2 = f(t + dt / 2, x + dt / 2 * k1, tau)
        k3 = f(t + dt / 2, x + dt / 2 * k2, tau)
        k4 = f(t + dt, x + dt * k3, tau)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z = z + dt * g
    return n_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from auvctl.sim import build, run_batch, run_episode

    t0 = time.perf_counter()
    cfg, scenario, controller = build("controller=iismc", "disturbance=paper", "noise=paper")
    run_episode(scenario, controller, seed=0)  # warm-up: loads the compiled kernels from cache
    warmup_s = time.perf_counter() - t0
    n_steps = scenario.n_steps

    single_s = _best(lambda: run_episode(scenario, controller, seed=0), args.repeats)
    single_stats_s = _best(lambda: run_batch(scenario, controller, seeds=[0]), args.repeats)
    seeds = np.arange(args.batch)
    run_batch(scenario, controller, seeds=seeds[:4])
    batch_s = _best(lambda: run_batch(scenario, controller, seeds=seeds), args.repeats)
    _, scenario_q, controller_q = build("controller=iismc", "disturbance=paper", "noise=none")
    batch_quiet_s = _best(lambda: run_batch(scenario_q, controller_q, seeds=seeds), args.repeats)
    baseline = numpy_baseline_steps_per_s()

    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
        "scenario": "IISMC, Table 3 gains, Eq. 28 disturbance fed forward, dt 0.01 s, 20 s (2000 steps)",
        "warmup_s": round(warmup_s, 3),
        "single_steps_per_s": round(n_steps / single_s),
        "single_steps_per_s_no_traces": round(n_steps / single_stats_s),
        "batch_size": args.batch,
        "batched_vehicle_steps_per_s": round(args.batch * n_steps / batch_s),
        "batched_vehicle_steps_per_s_no_noise": round(args.batch * n_steps / batch_quiet_s),
        "numpy_baseline_steps_per_s": round(baseline),
        "speedup_single_vs_numpy": round(n_steps / single_s / baseline, 1),
        "targets": {"single_steps_per_s": 100_000, "batched_vehicle_steps_per_s": 1_000_000},
    }
    result["meets_targets"] = (result["single_steps_per_s"] >= 100_000
                               and result["batched_vehicle_steps_per_s"] >= 1_000_000)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
