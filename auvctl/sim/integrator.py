"""Fixed-step classic Runge-Kutta 4 for the plant, input held over the step (spec 7)."""

from __future__ import annotations

import numpy as np
from numba import njit

from auvctl.scenario.disturbance import DisturbanceParams
from auvctl.sim.plant import PlantScratch, state_derivative_into
from auvctl.vehicle.kinetics import VehicleModel


@njit(cache=True)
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
    """One RK4 step from (t, x) to t + h into ``out`` (may alias ``x``); ``tau_ext`` is zero-order held."""
    n = x.shape[0]
    k1, k2, k3, k4, stage = scratch.k1, scratch.k2, scratch.k3, scratch.k4, scratch.stage
    state_derivative_into(t, x, tau_ext, model, disturbance, scratch, k1)
    for i in range(n):
        stage[i] = x[i] + 0.5 * h * k1[i]
    state_derivative_into(t + 0.5 * h, stage, tau_ext, model, disturbance, scratch, k2)
    for i in range(n):
        stage[i] = x[i] + 0.5 * h * k2[i]
    state_derivative_into(t + 0.5 * h, stage, tau_ext, model, disturbance, scratch, k3)
    for i in range(n):
        stage[i] = x[i] + h * k3[i]
    state_derivative_into(t + h, stage, tau_ext, model, disturbance, scratch, k4)
    for i in range(n):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
