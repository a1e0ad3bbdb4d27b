"""The DIISMC tuning environment (model.md §8): API, observation, reward, termination."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import auvctl.rl  # noqa: E402, F401  (registers the environment)
from auvctl.rl import ENV_ID, TrackingEnv  # noqa: E402
from auvctl.scenario.trajectory import Helix  # noqa: E402
from auvctl.vehicle.kinematics import J  # noqa: E402

SHORT = ("experiment=paper_training", "sim.duration=0.5")  # the paper's setting: the start on the helix


@pytest.fixture(scope="module")
def env() -> TrackingEnv:
    return TrackingEnv(SHORT)


@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value")
def test_passes_gymnasium_check_env():
    check_env(gym.make(ENV_ID, overrides=SHORT).unwrapped, skip_render_check=True)


def test_spaces(env):
    assert env.observation_space.shape == (36,)
    assert env.action_space.shape == (6,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)


def test_action_maps_onto_the_configured_ranges(env):
    """Onto env.action_low/high (Table 3's DIISMC ranges, test_paper_numbers pins them)."""
    low, high = np.array(env.config.env.action_low), np.array(env.config.env.action_high)
    assert np.all(high > low)
    np.testing.assert_allclose(env.gains_from_action(-np.ones(6)), low)
    np.testing.assert_allclose(env.gains_from_action(np.ones(6)), high)
    np.testing.assert_allclose(env.gains_from_action(np.zeros(6)), (low + high) / 2)
    np.testing.assert_allclose(env.gains_from_action(3 * np.ones(6)), env.gains_from_action(np.ones(6)))


def test_first_observation_is_eq25_at_t0():
    env = TrackingEnv((*SHORT, "noise=none"))
    obs, _ = env.reset(seed=0)
    ref = Helix(2.0, 20.0, 0.1)(0.0)
    e = -ref.eta_d  # the vehicle starts at rest at the origin
    e_dot = -ref.eta_d_dot
    raw = obs * env.obs_scale
    np.testing.assert_allclose(raw[0:6], e, atol=1e-6)
    np.testing.assert_allclose(raw[6:12], e_dot, atol=1e-6)
    np.testing.assert_allclose(raw[12:18], env.h * e, atol=1e-6)  # int over [-h, 0] with e(-h) = e(0)
    np.testing.assert_allclose(raw[18:24], 0.0, atol=1e-7)
    np.testing.assert_allclose(raw[24:30], e, atol=1e-6)
    np.testing.assert_allclose(raw[30:36], e_dot, atol=1e-6)


def test_observation_window_with_a_longer_policy_period():
    env = TrackingEnv((*SHORT, "noise=none", "env.policy_period=5"))
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.zeros(6))
    raw0, raw1 = obs0 * env.obs_scale, obs1 * env.obs_scale
    ep_e = env._traces.errors[0, :6, :6]  # true = measured without noise, samples 0 ... 4
    x = env._state.x[0]
    e5 = env._true_errors(5, x)[:6]
    window = np.vstack([ep_e, e5])
    np.testing.assert_allclose(raw1[12:18], np.trapezoid(window, dx=env.scenario.dt, axis=0), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(raw1[18:24], raw1[0:6] - raw0[0:6], rtol=1e-5, atol=1e-7)  # int e_dot = e(t) - e(t-h)
    np.testing.assert_allclose(raw1[24:30], raw0[0:6], rtol=1e-6)  # e(t - h)
    eta, nu = x[:6], x[6:]
    ref = Helix(2.0, 20.0, 0.1)(5 * env.scenario.dt)
    np.testing.assert_allclose(raw1[6:12], J(eta) @ nu - ref.eta_d_dot, rtol=1e-5, atol=1e-6)


def test_reward_cases(env):
    iota, kappa, chi = 0.1, 10.0, env.chi
    inside = np.zeros(12)
    inside[0] = 0.01
    expected = 1 / (0.01 + iota) + 11 / iota
    assert env.reward(inside, 0.0, False) == pytest.approx(expected)
    outside = inside.copy()
    outside[0] = chi[0] * 2
    assert env.reward(outside, 0.0, False) == pytest.approx(-kappa * chi[0] * 2 + 11 / iota)
    assert env.reward(inside, 2.5, False) == pytest.approx(expected + 2.5)  # k t with k = 1
    assert env.reward(inside, 0.0, True) == pytest.approx(expected - 1000.0)


def test_truncated_at_the_episode_length_not_terminated():
    env = TrackingEnv((*SHORT, "env.policy_period=10"))
    env.reset(seed=1)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(6))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert steps == 5 and info["t"] == pytest.approx(0.5)


def test_terminated_when_an_error_leaves_its_limit():
    env = TrackingEnv((*SHORT, "env.error_limits=[1,1,1,1,0.1,1]"))  # theta starts 0.158 from the reference
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert terminated and not truncated
    assert info["termination"] == "error_limit"
    assert reward < -900


def test_terminated_when_the_plant_diverges():
    env = TrackingEnv(("sim.duration=10", "disturbance=paper", "compensation=none"))
    env.reset(seed=0)
    for _ in range(1000):
        _, reward, terminated, truncated, info = env.step(np.zeros(6))
        if terminated or truncated:
            break
    assert terminated and info["termination"] in ("diverged", "error_limit")


def test_reset_seeds_everything():
    env = TrackingEnv(SHORT)
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 6))

    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, *_ = env.step(a)
            out.append(obs)
        return np.stack(out)

    np.testing.assert_array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))
