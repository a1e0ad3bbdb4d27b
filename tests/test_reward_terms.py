"""Issue 12: the reward's cost terms, the decision period, randomized starts and noise scales,
and several training seeds summarised on one parent run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from auvctl.rl import TrackingEnv  # noqa: E402

SHORT = ("sim.duration=0.5",)
PAPER = ("experiment=paper_training", "sim.duration=0.5")  # Eq. 26 alone, every control step
ACTION_A = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.0], dtype=np.float32)
ACTION_B = np.array([-0.1, 0.4, 0.1, -0.5, 0.2, 0.6], dtype=np.float32)


def test_each_cost_term_on_a_hand_computed_case():
    env = TrackingEnv((*SHORT, "env.reward.chattering=2", "env.reward.effort_net=0.5", "env.reward.gain_rate=3"))
    assert env.costs(1.5, 4.0, 0.25) == {"chattering": 3.0, "effort_net": 2.0, "gain_rate": 0.75}
    off = TrackingEnv(PAPER)  # env/reward=paper: every weight 0
    assert off.costs(1.5, 4.0, 0.25) == {"chattering": 0.0, "effort_net": 0.0, "gain_rate": 0.0}


def test_the_step_charges_its_own_chattering_effort_and_action_change():
    w = {"chattering": 2.0, "effort_net": 0.5, "gain_rate": 3.0}
    env = TrackingEnv((*SHORT, "env.policy_period=5", *(f"env.reward.{k}={v}" for k, v in w.items())))
    plain = TrackingEnv((*SHORT, "env/reward=paper", "env.policy_period=5"))
    env.reset(seed=3)
    plain.reset(seed=3)
    chattering, effort = [], []
    for i, action in enumerate((ACTION_A, ACTION_B, ACTION_B)):
        _, reward, _, _, info = env.step(action)
        _, reward_plain, _, _, info_plain = plain.step(action)
        k0, k1 = 5 * i, 5 * i + 5
        # chattering of the step: |u_p[k] - u_p[k-1]| for its control steps k0..k1-1 (none before k = 0)
        u = env._traces.u_p[0]
        expected = np.abs(np.diff(u[max(k0 - 1, 0):k1], axis=0)).sum()
        assert info["chattering"] == pytest.approx(expected, rel=1e-12)
        change = 0.0 if i == 0 else np.abs((ACTION_A if i == 1 else ACTION_B) - ACTION_B).sum()
        assert info["costs"]["gain_rate"] == pytest.approx(3.0 * change, rel=1e-6)
        assert info["costs"]["chattering"] == pytest.approx(2.0 * expected, rel=1e-12)
        assert info["costs"]["effort_net"] == pytest.approx(0.5 * info["effort_net"], rel=1e-12)
        # the same closed loop: the reward differs by exactly the costs
        assert reward == pytest.approx(reward_plain - sum(info["costs"].values()), rel=1e-9, abs=1e-9)
        assert info_plain["chattering"] == pytest.approx(info["chattering"], rel=1e-12)
        chattering.append(info["chattering"])
        effort.append(info["effort_net"])
    # the steps add up to the episode's own accumulators (Table 4's chattering and net effort)
    stats = env._state.control_stats[0]
    assert sum(chattering) == pytest.approx(stats[2], rel=1e-12)
    assert sum(effort) == pytest.approx(stats[1], rel=1e-12)
    assert all(c > 0 for c in chattering) and all(e > 0 for e in effort)


def test_the_paper_preset_is_eq26_alone():
    from auvctl.compose import compose_config

    cfg = compose_config("train", ["env/reward=paper"])
    r = cfg.env.reward
    assert cfg.env.policy_period == 1
    assert (r.kappa, r.iota, r.time_bonus, r.penalty) == (10.0, 0.1, 1.0, 1000.0)
    assert list(r.chi) == [0.05] * 6 + [0.1] * 6
    assert (r.chattering, r.effort_net, r.gain_rate) == (0.0, 0.0, 0.0)
    env = TrackingEnv(PAPER)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(ACTION_A)
    true = env._true_errors(1, env._state.x[0])
    a = np.abs(true)
    eq26 = np.where(a < env.chi, 1.0 / (a + 0.1), -10.0 * a).sum() + 1.0 * 0.01
    assert reward == pytest.approx(eq26, rel=1e-12)
    trade = compose_config("train", ["env/reward=tradeoff"])
    assert trade.env.policy_period >= 10 and trade.env.reward.chattering > 0
    default = compose_config("train", [])  # what `auvctl train` learns by default: a schedule
    assert default.env.policy_period == 10 and default.env.reward.chattering == trade.env.reward.chattering
    assert max(default.sim.eta0_spread) > 0 and list(default.env.randomize.noise_scale) == [0.5, 2.0]


def test_the_decision_period_holds_the_gains():
    from auvctl.compose import compose_config, option_config
    from auvctl.control.diismc import DIISMC, GainPolicy
    from auvctl.sim import Scenario, run_episode

    table3 = option_config("env", "paper")
    cfg = compose_config("eval", ["experiment=paper_table4", "sim.duration=1"])
    sc = Scenario.from_config(cfg)
    rng = np.random.default_rng(0)
    weights = [rng.normal(0, 0.5, s) for s in ((8, 36), (8,), (8, 8), (8,), (6, 8), (6,))]
    policy = GainPolicy(weights, np.full(36, 0.1), table3.action_low, table3.action_high, 10, sc.dt)
    ep = run_episode(sc, DIISMC.paper(policy, sc.plant.model, sc.dt, disturbance=sc.disturbance), seed=1)
    blocks = ep.gains[:100].reshape(10, 10, 6)
    assert np.all(blocks == blocks[:, :1, :])  # constant within each policy period
    assert np.any(np.diff(blocks[:, 0, :], axis=0) != 0)  # and the policy does move them


def test_randomized_start_is_per_seed_bounded_and_shared_by_every_path():
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.sim import Scenario, run_batch, run_episode

    cfg = compose_config("eval", ["experiment=randomized_start", "sim.duration=0.5"])
    sc = Scenario.from_config(cfg)
    x0 = sc.initial_states([0, 1, 2, 1])
    spread = np.concatenate([cfg.sim.eta0_spread, cfg.sim.nu0_spread])
    assert np.all(np.abs(x0 - sc.x0) <= spread) and np.any(spread > 0)
    np.testing.assert_array_equal(x0[1], x0[3])  # the seed decides
    assert not np.allclose(x0[0], x0[1])
    controller = build_controller(cfg.controller, sc)
    batch = run_batch(sc, controller, seeds=[0, 1, 2], record=True)
    for b, seed in enumerate([0, 1, 2]):
        one = run_episode(sc, controller, seed=seed)
        np.testing.assert_array_equal(one.eta[0], x0[b, :6])
        np.testing.assert_array_equal(batch.episodes[b].eta, one.eta)
    plain = Scenario.from_config(compose_config("eval", ["sim.duration=0.5"]))
    np.testing.assert_array_equal(plain.initial_states([0, 5]), np.repeat(plain.x0[None], 2, axis=0))
    env = TrackingEnv(("sim.duration=0.3", "sim.eta0_spread=[0.1,0.1,0.1,0.05,0.05,0.1]"))
    starts = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        starts.append(env._state.x[0].copy())
    np.testing.assert_array_equal(starts[0], starts[2])
    assert not np.allclose(starts[0], starts[1]) and np.all(np.abs(starts[0][:6]) <= 0.1)


def test_noise_scale_is_drawn_per_episode_and_scales_the_noise():
    fixed = TrackingEnv((*SHORT, "env.randomize.noise_scale=[1.0,1.0]"))
    double = TrackingEnv((*SHORT, "env.randomize.noise_scale=[2.0,2.0]"))
    fixed.reset(seed=4)
    double.reset(seed=4)
    np.testing.assert_allclose(double._noise.sensor, 2.0 * fixed._noise.sensor, rtol=1e-15)
    ranged = TrackingEnv((*SHORT, "env.randomize.noise_scale=[0.5,3.0]"))
    scales = [ranged.reset(seed=s)[1]["noise_scale"] for s in range(6)]
    assert all(0.5 <= s <= 3.0 for s in scales) and len(set(scales)) == 6
    assert ranged.reset(seed=2)[1]["noise_scale"] == scales[2]


def test_training_seeds_summary():
    from auvctl.app.jobs.sweep import training_seeds

    def job(n, seed, pose):
        return {"job": n, "status": "completed", "run_id": f"r{n}", "policy": f"runs:/r{n}/policy",
                "overrides": [f"seed={seed}"],
                "train": {"seed": seed, "eval.pose_rms": pose, "eval.mean_std_12": pose / 2, "final_return": 10.0,
                          "wall_time_s": 1.0, "steps_per_s": 100.0}}

    failed = {"job": 2, "status": "failed", "reason": "boom", "controllers": {}, "overrides": ["seed=2"]}
    out = training_seeds([job(0, 0, 0.01), job(1, 1, 0.03), failed])
    assert out["completed"] == 2 and out["total"] == 3
    assert [r["seed"] for r in out["seeds"]] == [0, 1, 2]  # every seed reported, the failed one too
    assert out["seeds"][2]["status"] == "failed" and out["seeds"][2]["eval.pose_rms"] is None
    s = out["statistics"]["eval.pose_rms"]
    assert s["mean"] == pytest.approx(0.02) and s["spread"] == pytest.approx(0.01) and s["n"] == 2
    assert (s["min"], s["max"]) == (0.01, 0.03)


@pytest.mark.parametrize("override, key", [
    ("env.reward.chattering=-1", "env.reward.chattering"),
    ("env.reward.gain_rate=nan", "env.reward.gain_rate"),
    ("env.policy_period=0", "env.policy_period"),
    ("env.randomize.noise_scale=[2,1]", "env.randomize.noise_scale"),
    ("sim.eta0_spread=[0.1,0,0,0,0,-1]", "sim.eta0_spread"),
])
def test_bad_training_settings_are_one_line_errors(cli, override, key):
    result = cli("train", override)
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0], result.output


def test_training_under_the_observer_runs_the_observer():
    """compensation=observer in training: the law compensates the observer's estimate, not tau_d."""
    from auvctl.options import Compensation

    fed = TrackingEnv((*SHORT, "env.randomize.noise_scale=[1.0,1.0]"))
    observed = TrackingEnv((*SHORT, "env.randomize.noise_scale=[1.0,1.0]", "compensation=observer"))
    assert observed.controller.compensation == Compensation.observer and fed.scenario.disturbance.params is not None
    fed.reset(seed=1)
    observed.reset(seed=1)
    for _ in range(3):
        _, r_fed, term_fed, _, _ = fed.step(ACTION_A)
        _, r_obs, term_obs, _, _ = observed.step(ACTION_A)
        assert np.isfinite(r_obs) and not term_obs and not term_fed
    # the observer's estimate starts at zero and lags tau_d: the closed loops differ
    assert not np.allclose(fed._state.x, observed._state.x)
    assert np.any(observed._state.observer != 0)
