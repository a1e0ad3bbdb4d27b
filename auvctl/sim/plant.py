"""The plant: vehicle plus environment, as the pure function x_dot = f(t, x, tau, params) (spec 1, 4).

The state is x = [eta, nu] (12). ``tau_ext`` is the force held over the step (thrust plus
process noise); the Eq. 28 disturbance is evaluated at the time the derivative is asked for,
so each RK4 stage sees its own tau_d(t).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from auvctl.scenario.disturbance import DisturbanceParams, disturbance_into
from auvctl.vehicle.kinematics import eta_dot_into
from auvctl.vehicle.kinetics import VehicleModel, accel_into


class PlantScratch(NamedTuple):
    """Work arrays for one vehicle, allocated once per episode, never inside a step."""

    jac: np.ndarray  # (6, 6)
    accel: np.ndarray  # (2, 6)
    force: np.ndarray  # (6,)
    k1: np.ndarray  # (12,)
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    stage: np.ndarray  # (12,)


@njit(cache=True)
def new_plant_scratch() -> PlantScratch:
    return PlantScratch(np.empty((6, 6)), np.empty((2, 6)), np.empty(6), np.empty(12),
                        np.empty(12), np.empty(12), np.empty(12), np.empty(12))


@njit(cache=True)
def state_derivative_into(
    t: float,
    x: np.ndarray,
    tau_ext: np.ndarray,
    model: VehicleModel,
    disturbance: DisturbanceParams,
    scratch: PlantScratch,
    out: np.ndarray,
) -> None:
    """x_dot = [J(eta) nu; M^-1 (tau_ext + tau_d(t) - C nu - D nu - g)] (paper Eqs. 1-2)."""
    eta = x[0:6]
    nu = x[6:12]
    eta_dot_into(eta, nu, scratch.jac, out[0:6])
    force = scratch.force
    disturbance_into(t, disturbance, force)
    for i in range(6):
        force[i] += tau_ext[i]
    accel_into(model, eta, nu, force, scratch.accel, out[6:12])
