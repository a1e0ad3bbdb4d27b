"""Controller options shared by configs and kernels (kept free of numba so configs load fast)."""

from __future__ import annotations

from enum import IntEnum


class Switching(IntEnum):
    """Switching function sw(s): sign (sgn(0) = 0), sat(s / w) or tanh(s / w) (spec 6)."""

    sign = 0
    sat = 1
    tanh = 2


class Compensation(IntEnum):
    """What the control law is told of tau_d (spec 4): nothing, or the true value (the paper's Eq. 15)."""

    none = 0
    feedforward = 1
