"""Kinetics: M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau (model.md §1.7, paper Eq. 2).

``VehicleModel`` carries the numbers a compiled kernel needs (M and its inverse, damping,
weight, buoyancy, centres). The ``*_into`` functions are numba kernels for one vehicle that
write into their last argument and allocate nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from auvctl.jit import inline_njit
from auvctl.vehicle.kinematics import CPH, CTH, SPH, STH


class VehicleModel(NamedTuple):
    """Model numbers in SI units, as the compiled kernels read them."""

    mass_matrix: np.ndarray  # (6, 6) M = M_RB + M_A
    mass_matrix_inv: np.ndarray  # (6, 6)
    linear_damping: np.ndarray  # (6,) X_u ... N_r, positive magnitudes
    quadratic_damping: np.ndarray  # (6,) X_uu ... N_rr, positive magnitudes
    weight: float  # W = m g [N]
    buoyancy: float  # B = rho g Delta [N]
    r_g: np.ndarray  # (3,) centre of gravity, body frame [m]
    r_b: np.ndarray  # (3,) centre of buoyancy, body frame [m]


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_mass_matrix(mass: float, r_g: np.ndarray, inertia_cg: np.ndarray) -> np.ndarray:
    """M_RB = [[m I3, -m S(r_g)], [m S(r_g), I_o]], I_o = I_g - m S(r_g)^2 (model.md §1.3, Fossen Eq. 3.44)."""
    s = skew(np.asarray(r_g, dtype=np.float64))
    m_rb = np.zeros((6, 6))
    m_rb[:3, :3] = mass * np.eye(3)
    m_rb[:3, 3:] = -mass * s
    m_rb[3:, :3] = mass * s
    m_rb[3:, 3:] = inertia_cg - mass * s @ s
    return m_rb


def added_mass_matrix(added_mass: np.ndarray) -> np.ndarray:
    """M_A = diag(X_u_dot, ..., N_r_dot) from the positive magnitudes of Table 2 (model.md §1.3)."""
    return np.diag(np.asarray(added_mass, dtype=np.float64))


@inline_njit
def momentum_into(mass_matrix: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """p = M nu, the generalized momentum (model.md §1.3)."""
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += mass_matrix[i, j] * nu[j]
        out[i] = acc


@inline_njit
def coriolis_into(mass_matrix: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """C(nu) in Kirchhoff form from the total M (model.md §1.4, Fossen Eq. 3.46).

    With p = M nu split into p1 (force) and p2 (moment):
    C = [[0, -S(p1)], [-S(p1), -S(p2)]], so that nu^T C(nu) nu = 0 for every nu.
    """
    p = np.zeros(6)
    for i in range(6):
        for j in range(6):
            p[i] += mass_matrix[i, j] * nu[j]
    out[:, :] = 0.0
    _neg_skew_into(p[0], p[1], p[2], out[0:3, 3:6])
    _neg_skew_into(p[0], p[1], p[2], out[3:6, 0:3])
    _neg_skew_into(p[3], p[4], p[5], out[3:6, 3:6])


@inline_njit
def _neg_skew_into(a0: float, a1: float, a2: float, out: np.ndarray) -> None:
    out[0, 0] = 0.0
    out[0, 1] = a2
    out[0, 2] = -a1
    out[1, 0] = -a2
    out[1, 1] = 0.0
    out[1, 2] = a0
    out[2, 0] = a1
    out[2, 1] = -a0
    out[2, 2] = 0.0


@inline_njit
def coriolis_force_into(mass_matrix: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """C(nu) nu = [w x p1; v x p1 + w x p2] with p = M nu, v = nu[0:3], w = nu[3:6] (model.md §1.4)."""
    p0 = p1 = p2 = p3 = p4 = p5 = 0.0
    for j in range(6):
        n = nu[j]
        p0 += mass_matrix[0, j] * n
        p1 += mass_matrix[1, j] * n
        p2 += mass_matrix[2, j] * n
        p3 += mass_matrix[3, j] * n
        p4 += mass_matrix[4, j] * n
        p5 += mass_matrix[5, j] * n
    v0, v1, v2, w0, w1, w2 = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0] = w1 * p2 - w2 * p1
    out[1] = w2 * p0 - w0 * p2
    out[2] = w0 * p1 - w1 * p0
    out[3] = v1 * p2 - v2 * p1 + w1 * p5 - w2 * p4
    out[4] = v2 * p0 - v0 * p2 + w2 * p3 - w0 * p5
    out[5] = v0 * p1 - v1 * p0 + w0 * p4 - w1 * p3


@inline_njit
def damping_force_into(linear: np.ndarray, quadratic: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """D(nu) nu with D = diag(linear) + diag(quadratic |nu|) (model.md §1.5, Remark 1)."""
    for i in range(6):
        out[i] = (linear[i] + quadratic[i] * abs(nu[i])) * nu[i]


@inline_njit
def restoring_into(
    weight: float, buoyancy: float, r_g: np.ndarray, r_b: np.ndarray, trig: np.ndarray, out: np.ndarray
) -> None:
    """g(eta), Fossen's restoring vector for W = m g and B = rho g Delta (model.md §1.6, Fossen Eq. 4.6).

    ``trig`` is the Euler-angle trig vector of eta (``kinematics.euler_trig_into``).
    """
    cph, sph, cth, sth = trig[CPH], trig[SPH], trig[CTH], trig[STH]
    wb = weight - buoyancy
    xm = r_g[0] * weight - r_b[0] * buoyancy
    ym = r_g[1] * weight - r_b[1] * buoyancy
    zm = r_g[2] * weight - r_b[2] * buoyancy
    out[0] = wb * sth
    out[1] = -wb * cth * sph
    out[2] = -wb * cth * cph
    out[3] = -ym * cth * cph + zm * cth * sph
    out[4] = zm * sth + xm * cth * cph
    out[5] = -xm * cth * sph - ym * sth


@inline_njit
def generalized_bias_into(
    model: VehicleModel, trig: np.ndarray, nu: np.ndarray, work: np.ndarray, out: np.ndarray
) -> None:
    """C(nu) nu + D(nu) nu + g(eta): every term of Eq. 2 but the inertia (``work``: (6,) scratch)."""
    coriolis_force_into(model.mass_matrix, nu, out)
    damping_force_into(model.linear_damping, model.quadratic_damping, nu, work)
    for i in range(6):
        out[i] += work[i]
    restoring_into(model.weight, model.buoyancy, model.r_g, model.r_b, trig, work)
    for i in range(6):
        out[i] += work[i]


@inline_njit
def accel_into(
    model: VehicleModel, trig: np.ndarray, nu: np.ndarray, tau: np.ndarray, work: np.ndarray, out: np.ndarray
) -> None:
    """nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu - g(eta)) (paper Eq. 2). ``work``: (2, 6) scratch."""
    bias = work[0]
    generalized_bias_into(model, trig, nu, work[1], bias)
    for i in range(6):
        bias[i] = tau[i] - bias[i]
    minv = model.mass_matrix_inv
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += minv[i, j] * bias[j]
        out[i] = acc
