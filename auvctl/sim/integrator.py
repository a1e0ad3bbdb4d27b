"""Fixed-step classic Runge-Kutta 4 for the plant, input held over the step (spec 7)."""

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
    t: float,
    x: np.ndarray,
    h: float,
    tau_ext: np.ndarray,
    model: VehicleModel,
    disturbance: DisturbanceParams,
    scratch: PlantScratch,
    out: np.ndarray,
) -> None:
    """One classic RK4 step from (t, x) to t + h into ``out`` (may alias ``x``); ``tau_ext`` is zero-order held.

    Stage s evaluates f at t + c_s h and x + c_s h k_{s-1}; tau_d is evaluated at each
    distinct stage time (the two midpoint stages share one evaluation). The four stages
    share one call site, so the derivative is compiled (inlined) once.
    """
    n = x.shape[0]
    k, stage, acc, force = scratch.k, scratch.stage, scratch.acc, scratch.force
    for i in range(n):
        stage[i] = x[i]
        acc[i] = 0.0
    for s in range(4):
        if s > 0:
            for i in range(n):
                stage[i] = x[i] + RK4_C[s] * h * k[i]
        if s == 0 or RK4_C[s] != RK4_C[s - 1]:
            disturbance_into(t + RK4_C[s] * h, disturbance, force)
            for i in range(6):
                force[i] += tau_ext[i]
        vehicle_derivative_into(stage, force, model, scratch, k)
        for i in range(n):
            acc[i] += RK4_B[s] * k[i]
    for i in range(n):
        out[i] = x[i] + h * acc[i]
