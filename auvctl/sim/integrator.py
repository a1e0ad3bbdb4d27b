"""Fixed-step classic Runge-Kutta 4 for the plant, input held over the step (model.md §9)."""

from __future__ import annotations

import numpy as np

from auvctl.jit import inline_njit
from auvctl.scenario.disturbance import DisturbanceParams, disturbance_into
from auvctl.sim.plant import PlantScratch, vehicle_derivative_into
from auvctl.vehicle.kinetics import VehicleModel

# Butcher tableau of the classic RK4: stage times c, stage weights a (diagonal), output weights b.
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_B = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


@inline_njit
def rk4_step_into(
    t0: float,
    t1: float,
    x: np.ndarray,
    tau_ext: np.ndarray,
    model: VehicleModel,
    disturbance: DisturbanceParams,
    scratch: PlantScratch,
    out: np.ndarray,
) -> None:
    """One classic RK4 step from (t0, x) to t1 into ``out`` (may alias ``x``); ``tau_ext`` is zero-order held.

    Stage s evaluates f at t0 + c_s h and x + c_s h k_{s-1}, h = t1 - t0, with tau_d at the
    stage time. Distinct stage times are evaluated once: the two midpoint stages share one
    evaluation, and the end of a step is the start of the next (``scratch.memo``; the caller
    passes sample times t_k = k Ts, so they match exactly). The four stages share one call
    site, so the derivative is compiled (inlined) once.
    """
    n = x.shape[0]
    h = t1 - t0
    k, stage, acc, force, memo = scratch.k, scratch.stage, scratch.acc, scratch.force, scratch.memo
    for i in range(n):
        stage[i] = x[i]
        acc[i] = 0.0
    for s in range(4):
        if s > 0:
            for i in range(n):
                stage[i] = x[i] + RK4_C[s] * h * k[i]
        t = t1 if s == 3 else t0 + RK4_C[s] * h
        if t != memo[0]:
            disturbance_into(t, disturbance, memo[1:7])
            memo[0] = t
        for i in range(6):
            force[i] = memo[1 + i] + tau_ext[i]
        vehicle_derivative_into(stage, force, model, scratch, k)
        for i in range(n):
            acc[i] += RK4_B[s] * k[i]
    for i in range(n):
        out[i] = x[i] + h * acc[i]
