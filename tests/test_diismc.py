"""DIISMC: the policy file and its loader's errors, the policy-in-the-loop simulation against
its Python reference and against IISMC (a constant policy is IISMC)."""

from __future__ import annotations

import numpy as np
import pytest

from auvctl.compose import compose_config, option_config
from auvctl.control.diismc import (
    ACTION_ROWS,
    DIISMC,
    GainPolicy,
    PolicyError,
    gains_from_action,
    load_policy,
    observation_scale,
)
from auvctl.control.sliding_mode import IISMC
from auvctl.errors import ConfigError
from auvctl.sim import Scenario
from auvctl.sim.runner import _run_python_controller, run_batch

TABLE3_ENV = option_config("env", "paper")  # the action onto Table 3's DIISMC ranges
LOW, HIGH = np.array(TABLE3_ENV.action_low), np.array(TABLE3_ENV.action_high)


def random_policy(period: int = 1, seed: int = 0, hidden=(128, 64)) -> GainPolicy:
    rng = np.random.default_rng(seed)
    shapes = [(hidden[0], 36), (hidden[0],), (hidden[1], hidden[0]), (hidden[1],), (6, hidden[1]), (6,)]
    weights = [rng.normal(0.0, 0.3, s) for s in shapes]
    return GainPolicy(weights, observation_scale([0.1] * 6, [0.5] * 6, period * 0.01), LOW, HIGH, period, 0.01)


def constant_policy(action: np.ndarray) -> GainPolicy:
    """Zero weights, the output bias atanh(action): the same action whatever it observes."""
    weights = [np.zeros((8, 36)), np.zeros(8), np.zeros((8, 8)), np.zeros(8), np.zeros((6, 8)), np.arctanh(action)]
    return GainPolicy(weights, np.ones(36), LOW, HIGH, 1, 0.01)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.from_config(compose_config("eval", ["experiment=paper_table4", "sim.duration=3"]))


def test_policy_file_round_trip(tmp_path):
    policy = random_policy(period=3)
    path = policy.save(tmp_path / "policy")
    assert path.name == "policy.npz"
    loaded = GainPolicy.load(tmp_path / "policy")  # the folder works as well as the file
    obs = np.random.default_rng(1).normal(size=(5, 36))
    np.testing.assert_array_equal(loaded.gains(obs), policy.gains(obs))
    assert (loaded.policy_period, loaded.dt) == (3, 0.01)
    np.testing.assert_array_equal(loaded.obs_scale, policy.obs_scale)


def test_numpy_policy_is_the_torch_actor():
    import torch

    from auvctl.rl.ddpg import Actor

    torch.manual_seed(0)
    actor = Actor(36, 6, (128, 64))
    policy = GainPolicy.from_actor(actor, TABLE3_ENV, dt=0.01)
    obs = np.random.default_rng(2).normal(size=(7, 36)).astype(np.float32)
    with torch.no_grad():
        expected = actor(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(policy.actions(obs), expected, atol=1e-6)
    np.testing.assert_allclose(policy.gains(obs), gains_from_action(expected, LOW, HIGH), atol=1e-5)


def _write(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("case, message", [
    ("missing", "no policy file"),
    ("text", "is not a policy file"),
    ("keys", "lacks"),
    ("shape", "has shape (128, 35), expected (128, 36)"),
    ("nan", "non-finite"),
    ("ranges", "action_high must exceed action_low"),
    ("truncated", "is not a policy file"),
    ("corrupt", "not a readable policy file"),
    ("meta", "meta must be a JSON object, not a list"),
    ("period", "policy_period must be one integer"),
    ("dt", "dt must be one number"),
    # crafted (issue 30.11): RecursionError and MemoryError before
    ("deep", "JSON nested too deep"),
    ("huge", "claims 8,000,000,000,000 bytes"),
    # an adversarial pass: a string array failed as a bare ValueError (exit 1), a complex one was cast
    ("strings", "w0 must hold real numbers, not <U1"),
    ("complex", "obs_scale must hold real numbers, not complex128"),
])
def test_unusable_policy_files_are_clear_config_errors(tmp_path, case, message):
    good = random_policy().save(tmp_path / "good.npz")
    arrays = dict(np.load(good))
    path = tmp_path / f"{case}.npz"
    if case == "text":
        path.write_text("not a policy")
    elif case == "keys":
        _write(path, **{k: v for k, v in arrays.items() if k != "obs_scale"})
    elif case == "shape":
        _write(path, **{**arrays, "w0": np.zeros((128, 35))})
    elif case == "nan":
        _write(path, **{**arrays, "b1": np.full(64, np.nan)})
    elif case == "ranges":
        _write(path, **{**arrays, "action_high": arrays["action_low"]})
    elif case == "truncated":
        path.write_bytes(good.read_bytes()[:-200])
    elif case == "meta":
        _write(path, **{**arrays, "meta": np.str_("[1, 2]")})
    elif case == "period":
        _write(path, **{**arrays, "policy_period": np.array([2.5, 1.0])})
    elif case == "dt":
        _write(path, **{**arrays, "dt": np.str_("fast")})
    elif case == "strings":
        _write(path, **{**arrays, "w0": np.full(arrays["w0"].shape, "a")})
    elif case == "complex":
        _write(path, **{**arrays, "obs_scale": arrays["obs_scale"] + 1j})
    elif case == "deep":
        _write(path, **{**arrays, "meta": np.str_("[" * 200_000 + "]" * 200_000)})
    elif case == "huge":  # a member of no meaning whose header claims 8 TB (np.load allocated them)
        import io
        import zipfile

        from numpy.lib import format as npy

        header = io.BytesIO()
        npy.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**6)})
        _write(path, **arrays)
        with zipfile.ZipFile(path, "a") as archive:
            archive.writestr("extra.npy", header.getvalue())
    elif case == "corrupt":  # the archive's directory intact, a member's bytes not
        data = bytearray(good.read_bytes())
        data[200:260] = bytes(60)
        path.write_bytes(bytes(data))
    with pytest.raises(ConfigError) as err:
        load_policy(str(path))
    assert err.value.key == "controller.policy" and message in str(err.value)
    if case != "missing":
        with pytest.raises(PolicyError):
            GainPolicy.load(path)


def test_policy_trained_at_another_time_step_is_refused(scenario, tmp_path):
    policy = random_policy()
    policy.dt = 0.02
    with pytest.raises(ConfigError, match="trained at dt = 0.02"):
        DIISMC.paper(policy, scenario.plant.model, scenario.dt, disturbance=scenario.disturbance)
    # the message names the policy as the user gave it, not the source its metadata records
    policy.meta = {"source": "runs:/0123/policy"}
    path = str(policy.save(tmp_path / "coarse.npz"))
    from auvctl.compose import compose_config
    from auvctl.control import build_controller

    cfg = compose_config("simulate", ["controller=diismc", f"controller.policy={path}"])
    with pytest.raises(ConfigError) as err:
        build_controller(cfg.controller, scenario)
    assert err.value.value == path and "0123" not in str(err.value)


@pytest.mark.parametrize("period", [1, 3])
def test_compiled_diismc_equals_its_python_reference(scenario, period):
    """The batched path (compiled Eq. 25, batched policy, compiled law) against DIISMC.command
    step by step: the same episode to rounding, with sensor noise and a policy that moves."""
    controller = DIISMC.paper(random_policy(period), scenario.plant.model, scenario.dt,
                              disturbance=scenario.disturbance)
    batch = run_batch(scenario, controller, seeds=[0, 1], record=True)
    python = _run_python_controller(scenario, controller, seed=0)
    assert batch.status[0] == python.status == "completed"
    np.testing.assert_allclose(batch.episodes[0].eta, python.eta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.episodes[0].u_p, python.u_p, rtol=0, atol=1e-9)
    assert not np.allclose(batch.episodes[0].eta, batch.episodes[1].eta)  # the seeds differ


def test_a_constant_policy_is_iismc_with_those_gains(scenario):
    action = np.array([-0.5, 0.2, 0.0, 0.9, -0.3, 0.1])
    lam1, mu, xi, lam, beta, a = gains_from_action(action, LOW, HIGH)
    diismc = DIISMC.paper(constant_policy(action), scenario.plant.model, scenario.dt, disturbance=scenario.disturbance)
    iismc = IISMC.paper(scenario.plant.model, scenario.dt, lam1=lam1, mu=mu, xi=xi, lam=lam, beta=beta, a=a,
                        disturbance=scenario.disturbance)
    tuned = run_batch(scenario, diismc, seeds=[3], record=True).episodes[0]
    fixed = run_batch(scenario, iismc, seeds=[3], record=True).episodes[0]
    np.testing.assert_allclose(tuned.eta, fixed.eta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tuned.error_stats, fixed.error_stats, rtol=1e-12, atol=1e-15)
    _run_python_controller(scenario, diismc, seed=3)  # the Python path sets the controller's own gains
    np.testing.assert_allclose(diismc.gains[list(ACTION_ROWS), 0], [lam1, mu, xi, lam, beta, a], rtol=1e-12)


def test_run_batch_refuses_gains_for_diismc(scenario):
    controller = DIISMC.paper(random_policy(), scenario.plant.model, scenario.dt, disturbance=scenario.disturbance)
    with pytest.raises(ValueError, match="policy"):
        run_batch(scenario, controller, gains=np.zeros((1, 9, 6)))


def test_the_shipped_policy_is_a_schedule_and_paper_eq26_the_corner():
    """The shipped policy (env=schedule) moves its gains; paper_eq26 (Eq. 26 alone) sits at one
    corner of Table 3's box, as the paper's reward makes it (issue 12). The shipped one retrained
    at bef609d (issue 26 item 4) moves lam1 alone, from 1 to 10 within the first second, and
    holds the other five on edges of the box (the one before it swept four gains)."""
    from auvctl.compose import compose_config
    from auvctl.control import build_controller
    from auvctl.sim import Scenario, run_episode

    gains = {}
    for name in ("shipped", "paper_eq26"):
        cfg = compose_config("eval", ["experiment=paper_table4", "controller=diismc", f"policy={name}",
                                      "sim.duration=4"])
        sc = Scenario.from_config(cfg)
        controller = build_controller(cfg.controller, sc)
        gains[name] = run_episode(sc, controller, seed=0).gains
        assert controller.period == (10 if name == "shipped" else 1)
    corner = np.where([False, True, False, True, False, True], HIGH, LOW)  # stiffest: low lam1, xi, beta
    np.testing.assert_allclose(gains["paper_eq26"], np.broadcast_to(corner, gains["paper_eq26"].shape), atol=1e-6)
    moved = np.ptp(gains["shipped"], axis=0) / (HIGH - LOW)
    assert moved[0] > 0.9, moved  # lam1 sweeps its range
    assert not np.allclose(gains["shipped"][-1], corner), gains["shipped"][-1]  # and ends off paper_eq26's corner
