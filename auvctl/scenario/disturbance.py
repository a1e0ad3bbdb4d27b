"""Environmental disturbance tau_d(t) (model.md §4, paper Eq. 28)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvctl.jit import inline_njit


class DisturbanceParams(NamedTuple):
    """tau_d,i(t) = b_i + A_i sin(w_i t) + B_i cos(v_i t), one entry per DOF."""

    bias: np.ndarray  # b [N or N m]
    sin_amplitude: np.ndarray  # A
    sin_frequency: np.ndarray  # w [rad/s]
    cos_amplitude: np.ndarray  # B
    cos_frequency: np.ndarray  # v [rad/s]


@inline_njit
def disturbance_into(t: float, params: DisturbanceParams, out: np.ndarray) -> None:
    """tau_d(t) of Eq. 28, added to the thrust: M nu_dot + ... = tau_p + tau_d (model.md §4)."""
    for i in range(6):
        out[i] = (
            params.bias[i]
            + params.sin_amplitude[i] * math.sin(params.sin_frequency[i] * t)
            + params.cos_amplitude[i] * math.cos(params.cos_frequency[i] * t)
        )


class SinusoidalDisturbance:
    """Eq. 28 with its coefficients; all zeros is 'no disturbance'."""

    def __init__(
        self,
        bias: np.ndarray,
        sin_amplitude: np.ndarray,
        sin_frequency: np.ndarray,
        cos_amplitude: np.ndarray,
        cos_frequency: np.ndarray,
    ) -> None:
        arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(6) for a in
                  (bias, sin_amplitude, sin_frequency, cos_amplitude, cos_frequency)]
        self.params = DisturbanceParams(*arrays)

    @classmethod
    def none(cls) -> SinusoidalDisturbance:
        zeros = np.zeros(6)
        return cls(zeros, zeros, zeros, zeros, zeros)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """tau_d at time(s) t: (6,) for a scalar, (T, 6) for T times."""
        p = self.params
        times = np.asarray(t, dtype=np.float64)[..., None]
        return (p.bias + p.sin_amplitude * np.sin(p.sin_frequency * times)
                + p.cos_amplitude * np.cos(p.cos_frequency * times))
