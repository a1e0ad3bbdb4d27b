"""RK4 order of convergence and the uncontrolled vehicle's terminal rise speed (model.md §1, §9)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvctl.compose import option_config
from auvctl.scenario.disturbance import SinusoidalDisturbance
from auvctl.sim.integrator import rk4_step_into
from auvctl.sim.plant import new_plant_scratch, state_derivative_into


@pytest.fixture(scope="module")
def paper_disturbance() -> SinusoidalDisturbance:
    d = option_config("disturbance", "paper")  # Eq. 28
    return SinusoidalDisturbance(d.bias, d.sin_amplitude, d.sin_frequency, d.cos_amplitude, d.cos_frequency)


def integrate_rk4(auv, disturbance, x0, tau, t_end, h):
    x = x0.copy()
    scratch = new_plant_scratch()
    for k in range(int(round(t_end / h))):
        rk4_step_into(k * h, (k + 1) * h, x, tau, auv.model, disturbance.params, scratch, x)
    return x


def reference_solution(auv, disturbance, x0, tau, t_end):
    scratch = new_plant_scratch()

    def f(t, x):
        out = np.empty(12)
        state_derivative_into(t, np.ascontiguousarray(x), tau, auv.model, disturbance.params, scratch, out)
        return out

    sol = solve_ivp(f, (0.0, t_end), x0, method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


def test_rk4_is_fourth_order(auv, paper_disturbance):
    # A smooth input: constant thrust plus the Eq. 28 sinusoids evaluated at the stage times.
    x0 = np.array([0, 0, 0, 0.2, -0.1, 0.3, 0.3, -0.1, 0.2, 0.5, -0.4, 0.6])
    tau = np.array([5.0, -2.0, -45.0, 0.2, -0.1, 0.1])
    t_end = 2.0
    exact = reference_solution(auv, paper_disturbance, x0, tau, t_end)
    steps = [0.04, 0.02, 0.01]
    errors = [np.max(np.abs(integrate_rk4(auv, paper_disturbance, x0, tau, t_end, h) - exact)) for h in steps]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7), (errors, orders)
    assert np.all(orders < 4.4), (errors, orders)


def test_uncontrolled_vehicle_rises_at_terminal_speed(auv):
    # B - W = Z_w w + Z_ww w^2 with w < 0 (NED, rising): the closed form from Table 2.
    zw, zww = 46.87, 55.6
    net = auv.buoyancy - auv.weight
    w_terminal = (zw - np.sqrt(zw**2 + 4 * zww * net)) / (2 * zww)
    assert w_terminal == pytest.approx(-0.6148, abs=1e-4)
    x = integrate_rk4(auv, SinusoidalDisturbance.none(), np.zeros(12), np.zeros(6), 10.0, 0.01)
    assert x[8] == pytest.approx(w_terminal, rel=1e-6)
    assert x[2] < -5.0  # it has risen (z decreases in NED)
    np.testing.assert_allclose(x[[0, 1, 3, 4, 5, 6, 7, 9, 10, 11]], 0.0, atol=1e-12)


def test_integrator_does_not_touch_its_inputs(auv, paper_disturbance):
    x0 = np.ones(12) * 0.1
    tau = np.ones(6)
    out = np.empty(12)
    before = x0.copy(), tau.copy()
    rk4_step_into(0.0, 0.01, x0, tau, auv.model, paper_disturbance.params, new_plant_scratch(), out)
    np.testing.assert_array_equal(x0, before[0])
    np.testing.assert_array_equal(tau, before[1])
    assert not np.allclose(out, x0)
