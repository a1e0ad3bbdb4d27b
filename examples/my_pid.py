"""A controller of your own: PID on the pose error plus feedforward of the reference motion.

It is an :class:`auvctl.control.Controller` named from YAML by ``_target_: my_pid.PIDController``
(conf/controller/my_pid.yaml); auvctl passes it ``model`` (the vehicle it may assume, an
:class:`auvctl.vehicle.AUV`), ``dt`` and ``disturbance`` (what its signature names) and the
YAML's other keys. See docs/extending.md.

The law (Fossen's PD with feedforward, plus an integral against the constant part of tau_d)::

    e = eta_d - eta (angles wrapped),  e_dot = eta_d_dot - J(eta) nu
    nu_d = J^-1 eta_d_dot,  nu_d_dot = J^-1 (eta_d_ddot - J_dot(eta, nu_d) nu_d)
    tau = J^T (Kp e + Ki int e + Kd e_dot)                            feedback, earth frame -> body
        + M nu_d_dot + C(nu_d) nu_d + D(nu_d) nu_d + g(eta)           what the reference motion needs
        [+ tau_d(t), with feed_disturbance]
"""

from __future__ import annotations

import numpy as np

from auvctl.control import Controller
from auvctl.scenario.trajectory import Reference
from auvctl.vehicle import AUV
from auvctl.vehicle.kinematics import J, J_dot, wrap_angle


def _per_dof(name: str, value: float | list[float]) -> np.ndarray:
    gains = np.broadcast_to(np.asarray(value, dtype=np.float64), (6,)).copy()
    if not np.all(np.isfinite(gains)) or np.any(gains < 0):
        raise ValueError(f"{name} must be >= 0 (a number or 6), got {value}")
    return gains


class PIDController(Controller):
    """PID on eta_d - eta with the model's feedforward; gains a number or one per DOF."""

    def __init__(self, model: AUV, dt: float, kp: float | list[float], kd: float | list[float],
                 ki: float | list[float] = 0.0, integral_limit: float = 0.5, feedforward: bool = True,
                 feed_disturbance: bool = False, disturbance=None) -> None:
        self.vehicle, self.dt = model, float(dt)
        self.kp, self.kd, self.ki = _per_dof("kp", kp), _per_dof("kd", kd), _per_dof("ki", ki)
        if not integral_limit > 0:
            raise ValueError(f"integral_limit must be > 0, got {integral_limit}")
        self.integral_limit = float(integral_limit)  # |int e| per DOF [m s, rad s]: no wind-up while saturated
        self.feedforward = bool(feedforward)
        self.disturbance = disturbance if feed_disturbance else None  # tau_d(t), known to the law
        self.mass_matrix = model.mass_matrix()
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(6)
        self.tau_d_hat = np.zeros(6)

    def command(self, t: float, eta: np.ndarray, nu: np.ndarray, ref: Reference) -> np.ndarray:
        j = J(eta)
        e = ref.eta_d - eta
        e[3:] = wrap_angle(e[3:])
        e_dot = ref.eta_d_dot - j @ nu
        self.integral = np.clip(self.integral + e * self.dt, -self.integral_limit, self.integral_limit)
        tau = j.T @ (self.kp * e + self.ki * self.integral + self.kd * e_dot)
        if self.feedforward:
            nu_d = np.linalg.solve(j, ref.eta_d_dot)
            nu_d_dot = np.linalg.solve(j, ref.eta_d_ddot - J_dot(eta, nu_d) @ nu_d)
            auv = self.vehicle
            tau += (self.mass_matrix @ nu_d_dot + auv.coriolis(nu_d) @ nu_d + auv.damping(nu_d) @ nu_d
                    + auv.restoring(eta))
        if self.disturbance is not None:
            self.tau_d_hat = self.disturbance(t)  # (optional) what the law compensated: recorded, drawn
            tau -= self.tau_d_hat  # tau_d adds to the thrust (model.md §1.7): take it off, as Eq. 15 does
        return tau
