"""The plant: vehicle plus environment, as the pure function x_dot = f(t, x, tau, params) (model.md §1, §4).

The state is x = [eta, nu] (12). ``tau_ext`` is the force held over the step (thrust plus
process noise); the Eq. 28 disturbance is evaluated at the time the derivative is asked for,
so each RK4 stage sees its own tau_d(t).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from auvctl.jit import inline_njit
from auvctl.scenario.disturbance import DisturbanceParams, disturbance_into
from auvctl.vehicle.kinematics import N_TRIG, eta_dot_into, euler_trig_into
from auvctl.vehicle.kinetics import VehicleModel, accel_into


class PlantScratch(NamedTuple):
    """Work arrays for one vehicle, allocated once per episode, never inside a step."""

    trig: np.ndarray  # (7,) Euler-angle trig of the current state
    accel: np.ndarray  # (2, 6)
    force: np.ndarray  # (6,) total external force of the current RK4 stage
    k: np.ndarray  # (12,) derivative of the current RK4 stage
    stage: np.ndarray  # (12,) state of the current stage
    acc: np.ndarray  # (12,) weighted sum of the stage derivatives
    memo: np.ndarray  # (7,) [t, tau_d(t)]: the last disturbance evaluated, reused at the same time


@inline_njit
def new_plant_scratch() -> PlantScratch:
    memo = np.empty(7)
    memo[0] = np.nan  # equal to no time
    return PlantScratch(np.empty(N_TRIG), np.empty((2, 6)), np.empty(6), np.empty(12), np.empty(12), np.empty(12),
                        memo)


@inline_njit
def vehicle_derivative_into(
    x: np.ndarray, force: np.ndarray, model: VehicleModel, scratch: PlantScratch, out: np.ndarray
) -> None:
    """x_dot = [J(eta) nu; M^-1 (force - C(nu) nu - D(nu) nu - g(eta))] (paper Eqs. 1-2)."""
    nu = x[6:12]
    euler_trig_into(x[0:6], scratch.trig)
    eta_dot_into(scratch.trig, nu, out[0:6])
    accel_into(model, scratch.trig, nu, force, scratch.accel, out[6:12])


@inline_njit
def state_derivative_into(
    t: float,
    x: np.ndarray,
    tau_ext: np.ndarray,
    model: VehicleModel,
    disturbance: DisturbanceParams,
    scratch: PlantScratch,
    out: np.ndarray,
) -> None:
    """x_dot = f(t, x, tau_ext): the vehicle under tau_ext + tau_d(t) (paper Eqs. 1-2, 28)."""
    force = scratch.force
    disturbance_into(t, disturbance, force)
    for i in range(6):
        force[i] += tau_ext[i]
    vehicle_derivative_into(x, force, model, scratch, out)
