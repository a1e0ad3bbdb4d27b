"""Thruster configuration matrix T_p and allocation (model.md §2, paper Eq. 3)."""

from __future__ import annotations

import math

import numpy as np

from auvctl.jit import inline_njit

TILTED = (0, 1, 4, 5)  # T1, T2, T5, T6


def thruster_matrix(alpha: float, l1: float, l2: float, l4: float, full_geometry: bool = False) -> np.ndarray:
    """T_p built from the thruster geometry: column i is [d_i; r_i x d_i] (model.md §2, Eq. 3).

    The paper's matrix drops the yaw moment x_i F_y of the tilted thrusters (+-l2 sin(alpha));
    that is the default, for reproduction. ``full_geometry=True`` keeps it.

    Positions (x, y, 0): T1 (+l2, -l1), T2 (+l2, +l1), T3 (0, -l4), T4 (0, +l4),
    T5 (-l2, -l1), T6 (-l2, +l1). Directions: d1 = d6 = (0, +s, c), d2 = d5 = (0, -s, c),
    d3 = d4 = (1, 0, 0), with s, c = sin(alpha), cos(alpha).
    """
    s, c = math.sin(alpha), math.cos(alpha)
    positions = np.array(
        [[l2, -l1, 0.0], [l2, l1, 0.0], [0.0, -l4, 0.0], [0.0, l4, 0.0], [-l2, -l1, 0.0], [-l2, l1, 0.0]]
    )
    directions = np.array(
        [[0.0, s, c], [0.0, -s, c], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -s, c], [0.0, s, c]]
    )
    moments = np.cross(positions, directions)
    if not full_geometry:
        moments[list(TILTED), 2] = 0.0
    return np.vstack([directions.T, moments.T])


@inline_njit
def allocate_into(
    thrust_matrix: np.ndarray,
    thrust_matrix_inv: np.ndarray,
    thrust_limit: np.ndarray,
    tau_cmd: np.ndarray,
    u_p: np.ndarray,
    tau_p: np.ndarray,
) -> None:
    """u_p = sat(T_p^-1 tau_cmd), tau_p = T_p u_p (model.md §2). ``thrust_limit`` is inf when off."""
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += thrust_matrix_inv[i, j] * tau_cmd[j]
        lim = thrust_limit[i]
        u_p[i] = min(max(acc, -lim), lim)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += thrust_matrix[i, j] * u_p[j]
        tau_p[i] = acc
