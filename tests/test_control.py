"""Closed-loop properties of SMC and IISMC (model.md §6, §9) and the episode runner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvctl import simulate
from auvctl.compose import controller_options
from auvctl.control import IISMC, Controller
from auvctl.control.sliding_mode import (
    BETA,
    LAM,
    LAM1,
    MU,
    integral_error_function,
    reaching_magnitude,
)
from auvctl.sim import build, run_batch, run_episode
from auvctl.vehicle.kinematics import J


@pytest.fixture(scope="module")
def iismc_gains() -> dict[str, float]:
    """The IISMC law's numbers of controller/iismc.yaml (Table 3), with Phi as ``layer``."""
    options = controller_options("iismc")
    return {**{k: options[k] for k in ("lam1", "mu", "xi", "lam", "beta", "a")}, "layer": options["boundary_layer"]}
QUIET = ("disturbance=none", "noise=none")


def error_rates(ep, trajectory):
    """e_dot = J(eta) nu - eta_d_dot along an episode (NED)."""
    ref = trajectory(ep.t)
    return np.einsum("bij,bj->bi", J(ep.eta), ep.nu) - ref.eta_d_dot


def iismc_scalar_ode(t, y, p):
    """One DOF of the IISMC loop with an exact model: lam1 e'' = RL - lam e' - mu G(e), z' = G(e)."""
    e, e_dot, z = y
    s = p["lam"] * e + p["lam1"] * e_dot + p["mu"] * z
    g = integral_error_function(e, p["beta"])
    rl = -p["xi"] * reaching_magnitude(abs(s), p["a"], p["layer"]) * np.sign(s) - p["lam"] * e
    return [e_dot, (rl - p["lam"] * e_dot - p["mu"] * g) / p["lam1"], g]


def test_iismc_linearization_is_hurwitz(iismc_gains):
    # Inside the layer and |e| < beta, G(e) ~ (pi/2) e and each DOF obeys
    # lam1 e''' + (lam + xi lam1) e'' + (lam + xi lam + mu pi/2) e' + xi mu (pi/2) e = 0.
    p = iismc_gains
    k = math.pi / 2
    roots = np.roots([p["lam1"], p["lam"] + p["xi"] * p["lam1"], p["lam"] + p["xi"] * p["lam"] + p["mu"] * k,
                      p["xi"] * p["mu"] * k])
    assert np.all(roots.real < 0)
    assert np.min(np.abs(roots.real)) == pytest.approx(0.00705, abs=1e-4)  # the slow integral mode


@pytest.mark.parametrize("dt", [0.01, 0.005])
def test_iismc_decouples_into_the_scalar_error_dynamics(dt, iismc_gains):
    """With the plant's own model and no disturbance, computed torque leaves six independent
    scalar loops; the 6-DOF episode matches each (solved by scipy) to O(dt) (thrust held per step)."""
    _, scenario, _ = build("controller=iismc", *QUIET)
    ep = simulate("controller=iismc", *QUIET, f"sim.dt={dt}")
    assert ep.status == "completed"
    e, e_dot = ep.errors[:, :6], error_rates(ep, scenario.trajectory)
    for i in range(6):
        sol = solve_ivp(iismc_scalar_ode, (0, 20), [e[0, i], e_dot[0, i], 0.0], t_eval=ep.t, args=(iismc_gains,),
                        rtol=1e-10, atol=1e-12, method="DOP853")
        deviation = np.max(np.abs(sol.y[0] - e[:, i]))
        assert deviation < 0.7 * dt, (i, deviation)
    # Converged: the fast modes (e^{-1.01 t}) are gone, what is left is the slow integral mode.
    assert np.all(np.abs(e[-1]) < 5e-4)
    assert np.max(np.abs(e[: len(e) // 10, 4])) == pytest.approx(0.158, abs=1e-3)  # starts level, reference pitched


def test_iismc_sliding_variable_follows_the_reaching_law():
    """s_dot = -xi m(|s|) sgn(s) - lam e along the closed loop, to integration (O(dt)) accuracy."""
    residuals = []
    for dt in (0.01, 0.005):
        _, scenario, ctrl = build("controller=iismc", *QUIET, f"sim.dt={dt}")
        ep = run_episode(scenario, ctrl)
        g = ctrl.gains
        e, e_dot = ep.errors[:, :6], error_rates(ep, scenario.trajectory)
        big_g = np.vectorize(integral_error_function)(e, g[BETA])
        z = np.vstack([np.zeros(6), np.cumsum(dt * big_g, axis=0)[:-1]])  # z_k, updated after each command
        s = g[LAM] * e + g[LAM1] * e_dot + g[MU] * z
        rl = -0.03 * np.vectorize(reaching_magnitude)(np.abs(s), 0.2, 1.0) * np.sign(s) - g[LAM] * e
        residuals.append(np.max(np.abs(np.diff(s, axis=0) / dt - rl[:-1])))
    assert residuals[0] < 0.2
    assert residuals[0] / residuals[1] == pytest.approx(2.0, rel=0.15)  # first order in dt


def test_smc_reaching_phase_and_first_order_lag():
    """SMC: s = lam e + lam1 e_dot shrinks at the constant rate xi (s_dot = -xi sgn(s)), to O(dt)
    with the thrust held per step; and e obeys lam1 e_dot + lam e = s, so
    |e(t)| <= |e(0)| exp(-lam t / lam1) + max|s| / lam."""
    xi, duration = 0.03, 20.0
    final_deviation = []
    for dt in (0.01, 0.005):
        _, scenario, ctrl = build("controller=smc", *QUIET, f"sim.dt={dt}")
        ep = run_episode(scenario, ctrl)
        assert ep.status == "completed"
        e, e_dot = ep.errors[:, :6], error_rates(ep, scenario.trajectory)
        s = 10.0 * e + 5.0 * e_dot
        moving = np.abs(s[0]) > 0.1  # x, z, theta, psi start off the surface; y, phi start on it
        np.testing.assert_array_equal(moving, [True, False, True, False, True, True])
        ideal = np.maximum(np.abs(s[0]) - xi * duration, 0.0)  # z: s = 0 at 16.7 s; x, theta, psi never
        final_deviation.append(np.abs(np.abs(s[-1]) - ideal)[moving])
        assert np.all(np.abs(s[:, ~moving]) < 2e-3)  # those stay on it
        bound = np.abs(e[0]) * np.exp(-2.0 * ep.t[:, None]) + np.maximum.accumulate(np.abs(s), axis=0) / 10.0
        assert np.all(np.abs(e) <= bound + 1e-9)
    assert np.all(final_deviation[0] < 0.12)
    ratio = final_deviation[0] / final_deviation[1]
    big = final_deviation[0] > 0.02
    np.testing.assert_allclose(ratio[big], 2.0, rtol=0.2)  # first order in dt


def test_g_of_e_is_continuous_and_saturates():
    beta = 0.03
    for edge in (beta, -beta):
        inside = integral_error_function(edge * (1 - 1e-9), beta)
        outside = integral_error_function(edge * (1 + 1e-9), beta)
        assert inside == pytest.approx(outside, abs=1e-9)
    e = np.linspace(-0.2, 0.2, 4001)
    g = np.array([integral_error_function(x, beta) for x in e])
    assert np.max(np.abs(np.diff(g))) < 1e-3
    assert np.max(np.abs(g)) == pytest.approx(beta)
    assert integral_error_function(0.0, beta) == 0.0


def test_reaching_law_is_continuous_at_the_boundary_layer():
    for layer in (1.0, 0.5, 2.0):
        a = 0.2
        assert reaching_magnitude(layer * (1 + 1e-12), a, layer) == pytest.approx(
            reaching_magnitude(layer * (1 - 1e-12), a, layer), rel=1e-9)


def test_unknown_disturbance_diverges_without_nans():
    ep = simulate("controller=iismc", "disturbance=paper", "controller.compensation=none")
    assert ep.status == "diverged"
    assert "pitch limit" in ep.reason
    assert 3.0 < ep.t[-1] < 8.0
    for arr in (ep.eta, ep.nu, ep.tau, ep.u_p, ep.errors):
        assert np.all(np.isfinite(arr))
    assert np.all(np.isfinite(ep.metrics().to_numpy()))


def test_blow_up_is_reported_as_diverged():
    ep = simulate("controller=smc", "controller.lam1=1e-9", "noise=none")
    assert ep.status == "diverged"
    assert ep.reason
    assert np.all(np.isfinite(ep.eta)) and np.all(np.isfinite(ep.tau))


def test_position_limit_stops_the_episode():
    ep = simulate("controller=iismc", "sim.position_limit=0.05", "sim.eta0=[0.1,0,0,0,0,0]")
    assert ep.status == "diverged" and "position error" in ep.reason
    assert len(ep.t) == 0


class Delegating(Controller):
    """A user's controller written against the plain interface (here: wrapping IISMC)."""

    def __init__(self, inner: IISMC) -> None:
        self.inner = inner

    def reset(self) -> None:
        self.inner.reset()

    def command(self, t, eta, nu, ref):
        return self.inner.command(t, eta, nu, ref)


def test_python_controller_path_equals_the_compiled_path():
    _, scenario, ctrl = build("controller=iismc", "sim.duration=3")
    compiled = run_episode(scenario, ctrl, seed=3)
    python = run_episode(scenario, Delegating(ctrl), seed=3)
    assert python.status == compiled.status == "completed"
    np.testing.assert_allclose(python.eta, compiled.eta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(python.metrics(), compiled.metrics(), rtol=1e-12, atol=1e-15)


def test_batch_equals_loop():
    _, scenario, ctrl = build("controller=iismc", "sim.duration=4")
    seeds = [0, 1, 2, 3]
    gains = np.repeat(ctrl.gains[None], 4, axis=0)
    gains[2, LAM] = 6.0
    x0 = np.zeros((4, 12))
    x0[3, 0] = 0.2
    batch = run_batch(scenario, ctrl, seeds=seeds, gains=gains, x0=x0, chunk=3)
    for b in range(4):
        member = IISMC.paper(scenario.plant.model, scenario.dt, lam=gains[b, LAM], disturbance=scenario.disturbance)
        scenario.sim.eta0 = list(x0[b, :6])
        single = run_episode(scenario, member, seed=seeds[b])
        np.testing.assert_array_equal(batch.member_metrics(b).to_numpy(), single.metrics().to_numpy())
        assert batch.status[b] == single.status
    assert not np.allclose(batch.member_metrics(0), batch.member_metrics(1))  # seeds differ


def test_noise_seed_reproducible():
    a = simulate("controller=smc", "sim.duration=2", "seed=5")
    b = simulate("controller=smc", "sim.duration=2", "seed=5")
    c = simulate("controller=smc", "sim.duration=2", "seed=6")
    np.testing.assert_array_equal(a.eta, b.eta)
    assert not np.array_equal(a.eta, c.eta)


def test_episode_layout():
    ep = simulate("controller=iismc", "disturbance=paper", "controller.compensation=feedforward", "noise.std=0",
                  "sim.duration=20", "sim.dt=0.01")
    assert ep.status == "completed" and ep.reason == ""
    assert len(ep.t) == 2001 and ep.t[-1] == pytest.approx(20.0)
    assert ep.eta.shape == ep.nu.shape == ep.eta_d.shape == ep.tau.shape == ep.u_p.shape == (2001, 6)
    assert ep.errors.shape == (2001, 12)
    metrics = ep.metrics()
    assert list(metrics.index) == list(ep.channels)
    assert list(metrics.columns) == ["std", "min", "max", "rmse", "iae", "max_abs"]
    # Table 4's initial velocity errors: surge -R w = -0.628, yaw rate +w = 0.314.
    assert metrics.loc["u", "min"] == pytest.approx(-0.6283, abs=1e-4)
    assert metrics.loc["r", "max"] == pytest.approx(0.3142, abs=1e-4)


def test_thruster_saturation_clips_every_command():
    free = simulate("controller=iismc", "noise=none", "sim.duration=3")
    limit = 18.0  # above the 17.6 N hover needs, below the peak of the unsaturated run
    assert np.max(np.abs(free.u_p)) > limit
    ep = simulate("controller=iismc", "noise=none", "sim.duration=3", f"vehicle.thrusters.max_thrust={limit}")
    assert ep.status == "completed"
    assert np.max(np.abs(ep.u_p)) <= limit + 1e-12
    _, scenario, _ = build("controller=iismc")
    np.testing.assert_allclose(ep.tau, ep.u_p @ scenario.plant.thrust_matrix.T, atol=1e-12)  # tau_p = T_p u_p


def test_unsaturated_thrust_reproduces_the_command(auv):
    ep = simulate("controller=iismc", "noise=none", "sim.duration=1")
    np.testing.assert_allclose(ep.u_p, ep.tau @ auv.thrust_matrix_inv.T, atol=1e-12)


def test_process_noise_is_seeded_and_never_fed_forward():
    quiet = simulate("controller=iismc", "noise=none", "sim.duration=2")
    noisy = simulate("controller=iismc", "noise=none", "noise.process_std=0.5", "sim.duration=2", "seed=1")
    again = simulate("controller=iismc", "noise=none", "noise.process_std=0.5", "sim.duration=2", "seed=1")
    np.testing.assert_array_equal(noisy.eta, again.eta)
    assert not np.allclose(noisy.eta, quiet.eta)
    # The command at t = 0 sees the same state and the same (noise-free) feedforward.
    np.testing.assert_array_equal(noisy.tau[0], quiet.tau[0])


def test_batch_metrics_table():
    _, scenario, ctrl = build("controller=smc", "sim.duration=1")
    batch = run_batch(scenario, ctrl, seeds=[4, 5, 6])
    table = batch.metrics()
    assert table.shape == (36, 6)
    for b in range(3):
        np.testing.assert_array_equal(table.loc[b].to_numpy(), batch.member_metrics(b).to_numpy())


def test_wrapped_errors_and_body_velocity_error():
    from auvctl.control.tracking_error import tracking_errors_into, wrap_into_pi
    from auvctl.vehicle.kinematics import N_TRIG, euler_trig_into

    assert wrap_into_pi(math.pi) == pytest.approx(-math.pi)
    assert wrap_into_pi(-math.pi) == pytest.approx(-math.pi)
    assert wrap_into_pi(3 * math.pi + 0.1) == pytest.approx(-math.pi + 0.1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        eta = rng.uniform(-1, 1, 6) * [3, 3, 3, 1, 1, 3.1]
        eta[5] = 3.1  # psi near +pi, reference near -pi: the error is small, not ~2 pi
        nu, eta_d_dot = rng.normal(size=6), rng.normal(size=6)
        eta_d = eta - rng.uniform(-0.1, 0.1, 6)
        eta_d[5] = -3.1
        trig, e, e_dot, e_nu = np.empty(N_TRIG), np.empty(6), np.empty(6), np.empty(6)
        euler_trig_into(eta, trig)
        tracking_errors_into(eta, nu, eta_d, eta_d_dot, trig, e, e_dot, e_nu)
        assert e[5] == pytest.approx(6.2 - 2 * math.pi)
        np.testing.assert_allclose(e_dot, J(eta) @ nu - eta_d_dot, atol=1e-12)
        np.testing.assert_allclose(e_nu, nu - np.linalg.solve(J(eta), eta_d_dot), atol=1e-12)  # J(eta), not J(eta_d)


def test_feedforward_uses_the_disturbance_the_controller_was_given():
    from auvctl.scenario.disturbance import SinusoidalDisturbance

    _, scenario, _ = build("controller=iismc", "sim.duration=2", "noise=none")
    told_nothing = IISMC.paper(scenario.plant.model, scenario.dt, disturbance=SinusoidalDisturbance.none())
    unaware = simulate("controller=iismc", "sim.duration=2", "noise=none", "controller.compensation=none")
    ep = run_episode(scenario, told_nothing)
    np.testing.assert_array_equal(ep.tau, unaware.tau)
    with pytest.raises(ValueError, match="feedforward needs the disturbance"):
        IISMC.paper(scenario.plant.model, scenario.dt)
