"""Kinematics of the 6-DOF vehicle: eta_dot = J(eta) nu (model.md §1.2, paper Eq. 1).

``eta = [x, y, z, phi, theta, psi]`` (NED position, zyx Euler angles) and
``nu = [u, v, w, p, q, r]`` (body-fixed velocities).

The ``*_into`` functions are compiled (numba) single-vehicle kernels that write into a
caller-supplied output and allocate nothing: the simulation loop calls them. They read the
Euler angles through a trig vector (``euler_trig_into``) computed once per state, since
sines and cosines are most of the cost of a step. ``J`` and
``J_dot`` are the public, batched wrappers: (6,) or (B, 6) in, (6, 6) or (B, 6, 6) out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from auvctl.arrays import as_batch, unbatch
from auvctl.jit import inline_njit

# Layout of the Euler-angle trig vector every kernel below reads (computed once per state).
CPH, SPH, CTH, STH, CPS, SPS, TTH = range(7)
N_TRIG = 7


@inline_njit
def euler_trig_into(eta: np.ndarray, out: np.ndarray) -> None:
    """[cos phi, sin phi, cos theta, sin theta, cos psi, sin psi, tan theta] of eta."""
    out[CPH], out[SPH] = math.cos(eta[3]), math.sin(eta[3])
    out[CTH], out[STH] = math.cos(eta[4]), math.sin(eta[4])
    out[CPS], out[SPS] = math.cos(eta[5]), math.sin(eta[5])
    out[TTH] = out[STH] / out[CTH]


@inline_njit
def rotation_into(trig: np.ndarray, out: np.ndarray) -> None:
    """R_zyx(phi, theta, psi), body to NED (model.md §1.2, Fossen Eq. 2.18)."""
    cph, sph, cth, sth, cps, sps = trig[CPH], trig[SPH], trig[CTH], trig[STH], trig[CPS], trig[SPS]
    out[0, 0] = cps * cth
    out[0, 1] = -sps * cph + cps * sth * sph
    out[0, 2] = sps * sph + cps * cph * sth
    out[1, 0] = sps * cth
    out[1, 1] = cps * cph + sph * sth * sps
    out[1, 2] = -cps * sph + sth * sps * cph
    out[2, 0] = -sth
    out[2, 1] = cth * sph
    out[2, 2] = cth * cph


@inline_njit
def euler_rate_into(trig: np.ndarray, out: np.ndarray) -> None:
    """T_zyx(phi, theta): body rates to Euler-angle rates (model.md §1.2). Singular at theta = +-pi/2."""
    cph, sph, cth, tth = trig[CPH], trig[SPH], trig[CTH], trig[TTH]
    out[0, 0] = 1.0
    out[0, 1] = sph * tth
    out[0, 2] = cph * tth
    out[1, 0] = 0.0
    out[1, 1] = cph
    out[1, 2] = -sph
    out[2, 0] = 0.0
    out[2, 1] = sph / cth
    out[2, 2] = cph / cth


@inline_njit
def j_into(trig: np.ndarray, out: np.ndarray) -> None:
    """J(eta) = blockdiag(R_zyx, T_zyx) (model.md §1.2, paper Eq. 1)."""
    out[:, :] = 0.0
    rotation_into(trig, out[0:3, 0:3])
    euler_rate_into(trig, out[3:6, 3:6])


@inline_njit
def eta_dot_into(trig: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """eta_dot = J(eta) nu = [R v; T w] (paper Eq. 1), written out: no matrix is built."""
    cph, sph, cth, sth, cps, sps, tth = (trig[CPH], trig[SPH], trig[CTH], trig[STH], trig[CPS], trig[SPS],
                                         trig[TTH])
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0] = cps * cth * u + (-sps * cph + cps * sth * sph) * v + (sps * sph + cps * cph * sth) * w
    out[1] = sps * cth * u + (cps * cph + sph * sth * sps) * v + (-cps * sph + sth * sps * cph) * w
    out[2] = -sth * u + cth * sph * v + cth * cph * w
    out[3] = p + sph * tth * q + cph * tth * r
    out[4] = cph * q - sph * r
    out[5] = (sph * q + cph * r) / cth


@inline_njit
def j_inverse_apply_into(trig: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """out = J(eta)^-1 vec, using R^-1 = R^T and the closed-form T_zyx^-1 (model.md §1.2)."""
    cph, sph, cth, sth, cps, sps = trig[CPH], trig[SPH], trig[CTH], trig[STH], trig[CPS], trig[SPS]
    # R^T vec[0:3]: rows of R^T are the columns of R.
    v0, v1, v2 = vec[0], vec[1], vec[2]
    out[0] = cps * cth * v0 + sps * cth * v1 - sth * v2
    out[1] = (-sps * cph + cps * sth * sph) * v0 + (cps * cph + sph * sth * sps) * v1 + cth * sph * v2
    out[2] = (sps * sph + cps * cph * sth) * v0 + (-cps * sph + sth * sps * cph) * v1 + cth * cph * v2
    # T^-1 = [[1, 0, -s_th], [0, c_ph, c_th s_ph], [0, -s_ph, c_th c_ph]].
    a0, a1, a2 = vec[3], vec[4], vec[5]
    out[3] = a0 - sth * a2
    out[4] = cph * a1 + cth * sph * a2
    out[5] = -sph * a1 + cth * cph * a2


@inline_njit
def j_dot_into(trig: np.ndarray, nu: np.ndarray, out: np.ndarray) -> None:
    """J_dot(eta, nu) = blockdiag(R S(nu2), dT/dphi phi_dot + dT/dtheta theta_dot) (model.md §1.2).

    phi_dot and theta_dot come from T_zyx nu2, not from p and q.
    """
    cph, sph, cth, sth, tth = trig[CPH], trig[SPH], trig[CTH], trig[STH], trig[TTH]
    p, q, r = nu[3], nu[4], nu[5]
    out[:, :] = 0.0
    # Upper block R S(w), (R S)_ij = sum_k R_ik S_kj with S(w) = [[0, -r, q], [r, 0, -p], [-q, p, 0]].
    rotation_into(trig, out[0:3, 0:3])
    r00, r01, r02 = out[0, 0], out[0, 1], out[0, 2]
    r10, r11, r12 = out[1, 0], out[1, 1], out[1, 2]
    r20, r21, r22 = out[2, 0], out[2, 1], out[2, 2]
    out[0, 0] = r01 * r - r02 * q
    out[0, 1] = -r00 * r + r02 * p
    out[0, 2] = r00 * q - r01 * p
    out[1, 0] = r11 * r - r12 * q
    out[1, 1] = -r10 * r + r12 * p
    out[1, 2] = r10 * q - r11 * p
    out[2, 0] = r21 * r - r22 * q
    out[2, 1] = -r20 * r + r22 * p
    out[2, 2] = r20 * q - r21 * p
    phi_dot = p + sph * tth * q + cph * tth * r
    theta_dot = cph * q - sph * r
    sec2 = 1.0 / (cth * cth)
    # dT/dphi and dT/dtheta, column 0 of both is zero.
    out[3, 4] = cph * tth * phi_dot + sph * sec2 * theta_dot
    out[3, 5] = -sph * tth * phi_dot + cph * sec2 * theta_dot
    out[4, 4] = -sph * phi_dot
    out[4, 5] = -cph * phi_dot
    out[5, 4] = cph / cth * phi_dot + sph * sth * sec2 * theta_dot
    out[5, 5] = -sph / cth * phi_dot + cph * sth * sec2 * theta_dot


@njit(cache=True)
def _j_batch(etas: np.ndarray, out: np.ndarray) -> None:
    trig = np.empty(N_TRIG)
    for b in range(etas.shape[0]):
        euler_trig_into(etas[b], trig)
        j_into(trig, out[b])


@njit(cache=True)
def _j_dot_batch(etas: np.ndarray, nus: np.ndarray, out: np.ndarray) -> None:
    trig = np.empty(N_TRIG)
    for b in range(etas.shape[0]):
        euler_trig_into(etas[b], trig)
        j_dot_into(trig, nus[b], out[b])


def J(eta: np.ndarray) -> np.ndarray:
    """J(eta) for eta of shape (6,) or (B, 6); returns (6, 6) or (B, 6, 6)."""
    etas, single = as_batch("eta", eta)
    out = np.empty((etas.shape[0], 6, 6))
    _j_batch(etas, out)
    return unbatch(out, single)


def J_dot(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Time derivative of J along the motion, for (6,) or (B, 6) inputs."""
    etas, single = as_batch("eta", eta)
    nus, single_nu = as_batch("nu", nu)
    if etas.shape != nus.shape:
        raise ValueError(f"eta and nu must have the same shape, got {etas.shape} and {nus.shape}")
    out = np.empty((etas.shape[0], 6, 6))
    _j_dot_batch(etas, nus, out)
    return unbatch(out, single and single_nu)


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap to [-pi, pi): ``(a + pi) mod 2 pi - pi`` (model.md §5)."""
    return np.mod(np.asarray(a) + np.pi, 2.0 * np.pi) - np.pi
