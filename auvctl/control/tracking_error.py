"""Tracking errors (model.md §5, paper Eq. 5): e, e_dot in NED and the body-frame velocity error e_nu."""

from __future__ import annotations

import math

import numpy as np

from auvctl.jit import inline_njit
from auvctl.vehicle.kinematics import eta_dot_into, j_inverse_apply_into

CHANNELS: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
"""The 12 reported channels of Table 4: e (pose) then e_nu (body velocity)."""
CHANNEL_UNITS: tuple[str, ...] = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")


@inline_njit
def wrap_into_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi): (a + pi) mod 2 pi - pi (model.md §5)."""
    # numba's float % follows Python: the result takes the sign of the divisor.
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@inline_njit
def tracking_errors_into(
    eta: np.ndarray,
    nu: np.ndarray,
    eta_d: np.ndarray,
    eta_d_dot: np.ndarray,
    trig: np.ndarray,
    e: np.ndarray,
    e_dot: np.ndarray,
    e_nu: np.ndarray,
) -> None:
    """e = eta - eta_d (angles wrapped), e_dot = J(eta) nu - eta_d_dot, e_nu = nu - J(eta)^-1 eta_d_dot.

    ``trig`` is the Euler-angle trig vector of ``eta`` (``kinematics.euler_trig_into``).
    """
    for i in range(6):
        e[i] = eta[i] - eta_d[i]
    for i in range(3, 6):
        e[i] = wrap_into_pi(e[i])
    eta_dot_into(trig, nu, e_dot)
    for i in range(6):
        e_dot[i] -= eta_d_dot[i]
    j_inverse_apply_into(trig, eta_d_dot, e_nu)
    for i in range(6):
        e_nu[i] = nu[i] - e_nu[i]
