"""Helix reference trajectory with analytic derivatives (model.md §3, paper Eq. 27)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from auvctl.jit import inline_njit


class HelixParams(NamedTuple):
    """x_d = R sin(w t), y_d = R cos(w t) - R, z_d = v_z t (NED, z down)."""

    radius: float  # R [m]
    omega: float  # w = 2 pi / period [rad/s]
    sink_rate: float  # v_z [m/s]


class Reference(NamedTuple):
    """eta_d, eta_d_dot, eta_d_ddot, each (6,) or (T, 6)."""

    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    eta_d_ddot: np.ndarray


@inline_njit
def helix_pitch(params: HelixParams) -> float:
    """theta_d = atan2(z_d', sqrt(x_d'^2 + y_d'^2)), constant on a helix (model.md §3, sign as printed)."""
    return math.atan2(params.sink_rate, params.radius * abs(params.omega))


@inline_njit
def helix_reference_into(
    t: float, params: HelixParams, eta_d: np.ndarray, eta_d_dot: np.ndarray, eta_d_ddot: np.ndarray
) -> None:
    """eta_d(t) and its first two derivatives, analytic (model.md §3, Eq. 27).

    psi_d = atan2(y_d', x_d') = -w t (wrapped by atan2, never unwrapped against a previous sample);
    psi_d_dot = (x' y'' - y' x'') / (x'^2 + y'^2) = -w; theta_d, phi_d constant; so their
    derivatives and psi_d_ddot vanish.
    """
    r, w, vz = params.radius, params.omega, params.sink_rate
    swt, cwt = math.sin(w * t), math.cos(w * t)
    xd1, yd1 = r * w * cwt, -r * w * swt
    eta_d[0] = r * swt
    eta_d[1] = r * cwt - r
    eta_d[2] = vz * t
    eta_d[3] = 0.0
    eta_d[4] = helix_pitch(params)
    eta_d[5] = math.atan2(yd1, xd1)
    eta_d_dot[0] = xd1
    eta_d_dot[1] = yd1
    eta_d_dot[2] = vz
    eta_d_dot[3] = 0.0
    eta_d_dot[4] = 0.0
    eta_d_dot[5] = -w
    eta_d_ddot[0] = -r * w * w * swt
    eta_d_ddot[1] = -r * w * w * cwt
    eta_d_ddot[2] = 0.0
    eta_d_ddot[3] = 0.0
    eta_d_ddot[4] = 0.0
    eta_d_ddot[5] = 0.0


@njit(cache=True)
def _helix_batch(
    times: np.ndarray, params: HelixParams, eta_d: np.ndarray, eta_d_dot: np.ndarray, eta_d_ddot: np.ndarray
) -> None:
    for i in range(times.shape[0]):
        helix_reference_into(times[i], params, eta_d[i], eta_d_dot[i], eta_d_ddot[i])


class Helix:
    """The paper's helix: radius R, period T2, sink rate v_z (model.md §3)."""

    def __init__(self, radius: float, period: float, sink_rate: float) -> None:
        self.params = HelixParams(float(radius), 2.0 * math.pi / float(period), float(sink_rate))

    @property
    def pitch(self) -> float:
        """The constant reference pitch theta_d [rad]."""
        return helix_pitch(self.params)

    def __call__(self, t: float | np.ndarray) -> Reference:
        """Reference at time(s) t: arrays of shape (6,) for a scalar t, (T, 6) for T times."""
        times = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = [np.empty((times.shape[0], 6)) for _ in range(3)]
        _helix_batch(times, self.params, *out)
        if np.ndim(t) == 0:
            return Reference(*(a[0] for a in out))
        return Reference(*out)
