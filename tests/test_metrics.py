"""Table-4 statistics (model.md §10): online accumulators equal the textbook formulas."""

from __future__ import annotations

import numpy as np
import pytest

from auvctl import simulate
from auvctl.metrics import headline, improvement, mean_std, paper_table4, pose_rms


@pytest.fixture(scope="module")
def episode():
    return simulate("controller=iismc", "sim.duration=6")


def test_online_statistics_equal_numpy(episode):
    m = episode.metrics()
    e = episode.errors
    np.testing.assert_allclose(m["std"], e.std(axis=0, ddof=0), rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(m["min"], e.min(axis=0))
    np.testing.assert_array_equal(m["max"], e.max(axis=0))
    np.testing.assert_allclose(m["rmse"], np.sqrt(np.mean(e**2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(m["iae"], np.trapezoid(np.abs(e), dx=episode.dt, axis=0), rtol=1e-10)
    np.testing.assert_array_equal(m["max_abs"], np.abs(e).max(axis=0))


def test_control_metrics(episode):
    c = episode.control()
    tau, u = episode.tau[:-1], episode.u_p[:-1]  # the last command is computed, never applied
    assert c["effort"] == pytest.approx(np.sum(tau**2) * episode.dt, rel=1e-12)
    assert c["chattering"] == pytest.approx(np.sum(np.abs(np.diff(u, axis=0))), rel=1e-12)
    assert 0 < c["effort_net"] < c["effort"]  # buoyancy dominates the raw figure


def test_paper_headline_is_18_8_percent():
    table = paper_table4()
    smc = table.loc["SMC"][["std"]]
    diismc = table.loc["DIISMC"][["std"]]
    assert headline(smc, diismc) == pytest.approx(18.8, abs=0.05)


def test_improvement_flags_near_zero_baselines():
    import pandas as pd

    idx = pd.Index(["x", "y"], name="channel")
    base = pd.DataFrame({"std": [0.04, 1e-5]}, index=idx)
    cand = pd.DataFrame({"std": [0.02, 2e-5]}, index=idx)
    table = improvement(base, cand, floor=1e-3)
    assert table.loc["x", "improvement_pct"] == pytest.approx(50.0)
    assert table.loc["y", "improvement_pct"] == pytest.approx(-100.0)
    assert list(table["below_floor"]) == [False, True]


def test_absolute_figures(episode):
    m = episode.metrics()
    assert pose_rms(m) == pytest.approx(np.sqrt(np.mean(m["rmse"].iloc[:6] ** 2)))
    assert mean_std(m) == pytest.approx(m["std"].mean())


@pytest.mark.parametrize("variants", [
    (["controller.lam=3"], ["controller.lam=9"]),
    (["compensation=observer", "controller.observer_time_constant=0.1"],  # a row of the gain array too
     ["compensation=observer", "controller.observer_time_constant=[0.4,0.4,0.4,0.02,0.02,0.02]"]),
])
def test_gain_sets_in_one_batch_equal_each_evaluated_alone(variants):
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.evaluation import evaluate, evaluate_gain_sets
    from auvctl.sim import Scenario

    cfgs = [compose_config("eval", ["controller=iismc", "sim.duration=2", *v]) for v in variants]
    scenario = Scenario.from_config(cfgs[0])
    controllers = [build_controller(c.controller, scenario) for c in cfgs]
    seeds = [[4, 5], [6]]
    together = evaluate_gain_sets(scenario, controllers, seeds, "iismc")
    for controller, own, ev in zip(controllers, seeds, together, strict=True):
        alone = evaluate(scenario, controller, own, "iismc")
        assert ev.seeds == own
        np.testing.assert_array_equal(ev.batch.error_stats, alone.batch.error_stats)
        np.testing.assert_array_equal(ev.batch.control_stats, alone.batch.control_stats)
        np.testing.assert_array_equal(ev.episode.eta, alone.episode.eta)
    assert together[0].summary()["mean_std_12"] != together[1].summary()["mean_std_12"]
