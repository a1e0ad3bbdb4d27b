"""The disturbance observer (compensation=observer): its lag, tracking, noise, and the closed
loop it makes possible when tau_d is unknown (issue 6's acceptance)."""

from __future__ import annotations

import numpy as np
import pytest

from auvctl.errors import ConfigError
from auvctl.sim import build, run_batch, run_episode
from tests.test_control import Delegating

CONSTANT = ("disturbance.sin_amplitude=[0,0,0,0,0,0]", "disturbance.cos_amplitude=[0,0,0,0,0,0]",
            "disturbance.bias=[0.4,-0.3,0.5,0.2,-0.3,0.4]")
T = np.array([0.5, 0.5, 0.5, 0.05, 0.05, 0.05])  # the default time constants


def first_order_lag(signal: np.ndarray, t: np.ndarray, time_constant: np.ndarray) -> np.ndarray:
    """r_dot = (tau_d - r) / T from r(0) = 0, integrated finely (the observer's ideal response)."""
    out = np.zeros_like(signal)
    for k in range(1, len(t)):
        h = t[k] - t[k - 1]
        decay = np.exp(-h / time_constant)  # exact for a signal held over the step
        out[k] = decay * out[k - 1] + (1 - decay) * signal[k - 1]
    return out


def test_constant_disturbance_converges_with_the_configured_time_constant():
    """r(t) = b (1 - exp(-t / T)) per DOF: 63 % at t = T, settled after 5 T."""
    _, scenario, ctrl = build("controller=iismc", "compensation=observer", "noise=none", "sim.duration=4", *CONSTANT)
    ep = run_episode(scenario, ctrl)
    assert ep.status == "completed"
    b = scenario.disturbance(0.0)
    expected = b * (1 - np.exp(-ep.t[:, None] / T))
    np.testing.assert_allclose(ep.tau_d_hat, expected, rtol=0, atol=0.02 * np.abs(b).max())
    for i in range(6):
        k = int(round(T[i] / scenario.dt))
        assert ep.tau_d_hat[k, i] / b[i] == pytest.approx(1 - np.exp(-1), abs=0.02)
        assert ep.tau_d_hat[int(round(5 * T[i] / scenario.dt)):, i] == pytest.approx(b[i], rel=0.01)


def test_time_constant_is_the_configured_one():
    """Halving T halves the time to 63 % (a scalar T applies to every DOF)."""
    times = []
    for tc in (0.1, 0.2):
        _, scenario, ctrl = build("controller=smc", "compensation=observer", "noise=none", "sim.duration=1",
                                  f"controller.observer_time_constant={tc}", *CONSTANT)
        ep = run_episode(scenario, ctrl)
        b = scenario.disturbance(0.0)
        times.append(ep.t[np.argmax(ep.tau_d_hat[:, 0] / b[0] >= 1 - np.exp(-1))])
    assert times[0] == pytest.approx(0.1, abs=0.015) and times[1] == pytest.approx(0.2, abs=0.015)


def test_it_tracks_the_eq28_sinusoids():
    """Under Eq. 28 the estimate is the true tau_d through the observer's first-order lag."""
    _, scenario, ctrl = build("controller=iismc", "compensation=observer", "noise=none")
    ep = run_episode(scenario, ctrl)
    assert ep.status == "completed"
    true = scenario.disturbance(ep.t)
    lagged = first_order_lag(true, ep.t, T)
    late = ep.t >= 2.0
    residual = np.sqrt(np.mean((ep.tau_d_hat[late] - lagged[late]) ** 2, axis=0))
    swing = true[late].max(axis=0) - true[late].min(axis=0)
    assert np.all(residual < 0.02 * swing + 1e-3), residual
    # and it is close to tau_d itself: the lag of 0.05-0.5 s is short against 25-100 s periods
    assert np.all(np.sqrt(np.mean((ep.tau_d_hat[late] - true[late]) ** 2, axis=0)) < 0.06)


def test_sensor_noise_does_not_make_it_diverge():
    """Ten times the paper's sensor noise: the estimate stays finite and near tau_d, within the
    noise it carries (std ~ M sigma / T per DOF), and every episode completes."""
    _, scenario, ctrl = build("controller=iismc", "compensation=observer", "noise.std=0.01", "sim.duration=20")
    batch = run_batch(scenario, ctrl, seeds=list(range(4)), record=True)
    assert batch.status == ["completed"] * 4
    inertia = np.diag(scenario.plant.model.mass_matrix)
    for ep in batch.episodes:
        assert np.all(np.isfinite(ep.tau_d_hat))
        late = ep.t >= 3.0
        error = ep.tau_d_hat[late] - scenario.disturbance(ep.t[late])
        assert np.all(np.std(error, axis=0) < 2.0 * inertia * 0.01 / T + 0.05)
        assert np.all(np.abs(np.mean(error, axis=0)) < 0.1)


def test_unknown_disturbance_with_the_observer_meets_the_acceptance():
    """Table 3's IISMC, Eq. 28 unknown to the law: with the observer the 20 s episode completes,
    roll and pitch errors stay under 0.1 rad after 5 s, the mean of the 12 stds is within 1.5x
    of feeding the true tau_d forward; without compensation it diverges."""
    results = {}
    for comp in ("feedforward", "observer", "none"):
        _, scenario, ctrl = build("controller=iismc", f"compensation={comp}")
        results[comp] = run_batch(scenario, ctrl, seeds=list(range(10)), record=True)
    observed, fed = results["observer"], results["feedforward"]
    assert observed.status == ["completed"] * 10
    for ep in observed.episodes:
        late = ep.t >= 5.0
        assert np.abs(ep.errors[late, 3]).max() < 0.1 and np.abs(ep.errors[late, 4]).max() < 0.1
    ratio = observed.metrics()["std"].mean() / fed.metrics()["std"].mean()
    assert ratio < 1.5
    assert results["none"].status == ["diverged"] * 10


class Observing(Delegating):
    """A user's controller that passes the applied thrust on and reports what it compensated."""

    def applied(self, tau_p):
        self.inner.applied(tau_p)

    @property
    def tau_d_hat(self) -> np.ndarray:
        return self.inner.tau_d_hat


@pytest.mark.parametrize("limit", [None, 30.0])
def test_python_command_equals_the_kernel_with_the_observer(limit):
    """SlidingModeController.command runs the same observer on the thrust the simulator reports
    applied, saturated or not (at 30 N IISMC's front thrusters saturate most of the time)."""
    extra = [] if limit is None else [f"vehicle.thrusters.max_thrust={limit}"]
    _, scenario, ctrl = build("controller=iismc", "compensation=observer", "sim.duration=3", *extra)
    compiled = run_episode(scenario, ctrl, seed=2)
    python = run_episode(scenario, Observing(ctrl), seed=2)
    assert compiled.status == python.status == "completed"
    if limit is not None:
        assert np.mean(np.abs(compiled.u_p) >= limit - 1e-9) > 0.1
    np.testing.assert_allclose(python.eta, compiled.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.tau_d_hat, compiled.tau_d_hat, rtol=0, atol=1e-8)


def test_a_command_nobody_reported_on_counts_as_applied():
    """Driving the controller by hand (no applied()): the observer takes each command as the
    thrust, which is the simulator's thrust while nothing saturates."""
    _, scenario, ctrl = build("controller=iismc", "compensation=observer", "sim.duration=2")
    compiled = run_episode(scenario, ctrl, seed=1)
    by_hand = run_episode(scenario, Delegating(ctrl), seed=1)  # Delegating passes no applied() on
    np.testing.assert_allclose(by_hand.eta, compiled.eta, rtol=0, atol=1e-9)


def test_feedforward_and_none_record_what_they_compensate():
    _, scenario, ctrl = build("controller=smc", "sim.duration=1")
    ep = run_episode(scenario, ctrl)
    np.testing.assert_allclose(ep.tau_d_hat, scenario.disturbance(ep.t), rtol=0, atol=1e-12)
    _, scenario, ctrl = build("controller=smc", "sim.duration=1", "compensation=none", "disturbance=none")
    assert not run_episode(scenario, ctrl).tau_d_hat.any()


def test_a_non_positive_time_constant_is_refused():
    with pytest.raises(ConfigError, match="observer_time_constant"):
        build("controller=smc", "controller.observer_time_constant=-1")
