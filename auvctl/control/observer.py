"""A disturbance observer for ``compensation=observer``: tau_d estimated from the measured
motion, the controller's model and the applied thrust (auvctl's addition; the paper's law is
handed the true tau_d, model.md §6.5).

Generalized-momentum observer (De Luca and Mattone 2003; the nonlinear disturbance observer
of Chen et al. 2000 for a fully actuated vehicle). With p = M nu, Eq. 2 reads
p_dot = tau_p + tau_d - n(eta, nu), n = C(nu) nu + D(nu) nu + g(eta), so

    r(t) = L (M nu(t) - I(t)),   I(0) = M nu(0),   I_dot = tau_p + r - n(eta, nu)      (O1, O2)

gives r_dot = L (tau_d - r): the estimate r = tau_d_hat is tau_d through a first-order lag
of time constant T = 1 / L per DOF, without differentiating nu.

Sampled at Ts with the thrust held over each step, O2 is integrated with tau_p and r held and
n by the trapezoid rule (its second half is added at the next sample, once n is known there),
and L = (1 - exp(-Ts / T)) / Ts, so that the sampled lag's pole is exp(-Ts / T), the
continuous one's, for any T > 0. Whatever the controller's model gets wrong (mass, added
mass, damping) enters n and is estimated with tau_d as one lumped force; sensor noise on nu
reaches the estimate multiplied by L M, which is what bounds L from above.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvctl.jit import inline_njit
from auvctl.vehicle.kinematics import N_TRIG, euler_trig_into
from auvctl.vehicle.kinetics import VehicleModel, generalized_bias_into, momentum_into


class ObserverScratch(NamedTuple):
    """What one observer step computes, kept until its update after the step."""

    trig: np.ndarray  # (7,) Euler-angle trig of the measured attitude
    work: np.ndarray  # (6,)
    bias: np.ndarray  # (6,) n(eta, nu) at the measured state, the controller's model
    estimate: np.ndarray  # (6,) tau_d_hat = r


@inline_njit
def new_observer_scratch() -> ObserverScratch:
    return ObserverScratch(np.empty(N_TRIG), np.empty(6), np.empty(6), np.zeros(6))


@inline_njit
def observer_gain(time_constant: float, dt: float) -> float:
    """L = (1 - exp(-Ts / T)) / Ts: the sampled lag's pole exp(-Ts / T) (1 / T as Ts -> 0)."""
    return -math.expm1(-dt / time_constant) / dt


@inline_njit
def observer_sample_into(
    model: VehicleModel, meas: np.ndarray, time_constant: np.ndarray, dt: float, first: bool,
    integral: np.ndarray, scratch: ObserverScratch,
) -> None:
    """At a sample, from the measured state [eta, nu] (12): n(eta, nu); I <- I - Ts/2 n (the
    trapezoid's second half of the step that ended here), or I = M nu at the first sample, so
    that r(0) = 0; then ``scratch.estimate`` = tau_d_hat = r = L (M nu - I) (Eq. O1)."""
    nu = meas[6:12]
    euler_trig_into(meas[0:6], scratch.trig)
    generalized_bias_into(model, scratch.trig, nu, scratch.work, scratch.bias)
    if first:
        momentum_into(model.mass_matrix, nu, integral)
    else:
        for i in range(6):
            integral[i] -= 0.5 * dt * scratch.bias[i]
    momentum_into(model.mass_matrix, nu, scratch.estimate)
    for i in range(6):
        scratch.estimate[i] = observer_gain(time_constant[i], dt) * (scratch.estimate[i] - integral[i])


@inline_njit
def observer_update_into(tau_p: np.ndarray, dt: float, scratch: ObserverScratch, integral: np.ndarray) -> None:
    """I <- I + Ts (tau_p + r) - Ts/2 n(eta, nu) over the step the thrust ``tau_p`` is held, the
    thrust applied after allocation and saturation (Eq. O2; the trapezoid's other half of n
    comes at the next sample, in :func:`observer_sample_into`)."""
    for i in range(6):
        integral[i] += dt * (tau_p[i] + scratch.estimate[i]) - 0.5 * dt * scratch.bias[i]
