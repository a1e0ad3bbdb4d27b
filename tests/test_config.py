"""Config tree: every option composes; each invalid value names key, value and rule."""

from __future__ import annotations

import dataclasses
import importlib.util
from importlib import resources

import pytest

from auvctl import simulate
from auvctl.compose import compose_config
from auvctl.config.library import DIISMCConfig, IISMCConfig, SMCConfig
from auvctl.control import build_controller
from auvctl.errors import ConfigError
from auvctl.sim import Scenario


def group_options() -> list[tuple[str, str]]:
    root = resources.files("auvctl.conf")
    found = []
    for group in sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("_")):
        for option in sorted(p.name for p in root.joinpath(group).iterdir() if p.name.endswith(".yaml")):
            found.append((group, option.removesuffix(".yaml")))
    return found


PRIMARY = ("simulate", "eval", "compare", "train", "tune", "front", "robustness")
ONLY_IN = {"env": "train", "trainer": "train"}  # groups that one primary config alone has
ONLY_IN_OPTION = {("experiment", "paper_training"): "train"}  # presets of one command's keys


def test_the_tree_has_the_groups_of_the_engine():
    groups = {g for g, _ in group_options()}
    assert {"vehicle", "trajectory", "disturbance", "noise", "controller", "sim", "eval", "mlflow",
            "experiment", "env"} <= groups


@pytest.mark.parametrize(("group", "option"), group_options())
def test_every_option_composes_and_builds(group, option):
    # `eval` has every shared group; compare places controller options under controllers.<name>.
    only = ONLY_IN_OPTION.get((group, option), ONLY_IN.get(group))
    cfg = compose_config(only or "eval", [f"{group}={option}"])
    scenario = Scenario.from_config(cfg)
    if only:
        return
    build_controller(cfg.controller, scenario)  # diismc: the shipped policy loads
    if group == "controller":
        compose_config("compare", [f"+controller@controllers.extra={option}"])
    else:
        compose_config("compare", [f"{group}={option}"])


@pytest.mark.parametrize("option", sorted(p.name.removesuffix(".yaml") for p in
                                           resources.files("auvctl.conf").joinpath("env", "reward").iterdir()
                                           if p.name.endswith(".yaml")))
def test_every_reward_preset_composes_on_either_env(option):
    for env in ("paper", "schedule"):
        cfg = compose_config("train", [f"env={env}", f"env/reward={option}"])
        assert cfg.env.policy_period >= 1 and cfg.env.reward.iota > 0


@pytest.mark.parametrize("primary", PRIMARY)
def test_every_primary_config_composes(primary):
    cfg = compose_config(primary)
    Scenario.from_config(cfg)


def test_controller_configs_are_typed():
    assert isinstance(compose_config("simulate", ["controller=smc"]).controller, SMCConfig)
    assert isinstance(compose_config("simulate", ["controller=iismc"]).controller, IISMCConfig)
    assert isinstance(compose_config("simulate", ["controller=diismc"]).controller, DIISMCConfig)


def test_per_dof_gains_and_controller_model():
    ep = simulate("controller=iismc", "controller.lam=[10,10,10,8,8,8]", "sim.duration=1")
    assert ep.status == "completed"
    # The controller's own model: any vehicle option placed at controller.model, then edited.
    mismatch = simulate("controller=iismc", "+vehicle@controller.model=paper", "controller.model.mass=11.0",
                        "sim.duration=1", "noise=none")
    exact = simulate("controller=iismc", "sim.duration=1", "noise=none")
    assert mismatch.status == "completed"
    assert abs(mismatch.metrics().loc["x", "rmse"] - exact.metrics().loc["x", "rmse"]) > 1e-6


INVALID = [
    ("vehicle.mass=-1", "vehicle.mass", "must be > 0"),
    ("vehicle.volume=0", "vehicle.volume", "must be > 0"),
    ("vehicle.inertia.ixy=1.0", "vehicle.inertia", "positive definite"),
    ("vehicle.inertia.ixx=1e-320", "vehicle.inertia", "positive definite"),  # (it named ixy, which was not set)
    ("sim.duration=inf", "sim.duration", "must be finite (> 0)"),
    ("vehicle.inertia.izz=0", "vehicle.inertia.izz", "must be > 0"),
    ("vehicle.added_mass=[1,2,3]", "vehicle.added_mass", "list of 6 numbers"),
    ("vehicle.linear_damping=[1,1,1,1,1,-1]", "vehicle.linear_damping", ">= 0"),
    ("vehicle.thrusters.max_thrust=10", "vehicle.thrusters.max_thrust", "what a thruster needs to hover"),
    ("vehicle.thrusters.alpha_deg=90", "vehicle.thrusters.alpha_deg", "(0, 90)"),
    ("controller.lam1=-1", "controller.lam1", "must be > 0"),
    ("controller.xi=0", "controller.xi", "must be > 0"),
    ("controller.a=1.5", "controller.a", "must be in (0, 1)"),
    ("controller.a=0", "controller.a", "must be in (0, 1)"),
    ("controller.beta=0", "controller.beta", "must be > 0"),
    ("controller.mu=-2", "controller.mu", "must be >= 0"),
    ("controller.lam=inf", "controller.lam", "must be finite (must be > 0)"),
    ("controller.xi=-inf", "controller.xi", "must be finite"),
    ("vehicle.mass=inf", "vehicle.mass", "must be finite (> 0)"),
    ("trajectory.radius=nan", "trajectory.radius", "must be finite"),
    ("controller.lam=[1,2]", "controller.lam", "a number or a list of 6 numbers"),
    ("controller.lam=abc", "controller.lam", "a number or a list of 6 numbers"),
    ("sim.dt=0.2", "sim.dt", "(0, 0.1]"),
    ("sim.dt=0", "sim.dt", "(0, 0.1]"),
    ("sim.duration=20.005", "sim.duration", "whole number of steps"),
    ("sim.pitch_limit_deg=95", "sim.pitch_limit_deg", "(0, 90)"),
    ("noise.std=-0.1", "noise.std", ">= 0"),
    ("trajectory.radius=0", "trajectory.radius", "must be > 0"),
    ("trajectory.period=-20", "trajectory.period", "must be > 0"),
    ("seed=-1", "seed", "must be in [0, 4294967295]"),
]


@pytest.mark.parametrize(("override", "key", "rule"), INVALID)
def test_invalid_values_name_key_value_and_rule(override, key, rule):
    with pytest.raises(ConfigError) as info:
        simulate(override)
    err = info.value
    assert err.key == key
    assert rule in err.rule
    value = override.split("=", 1)[1]
    assert str(err).startswith(f"{key}=")
    assert value.strip("[]").split(",")[0] in str(err)


def test_smc_rejects_a_bad_gain_too():
    with pytest.raises(ConfigError, match=r"controller\.lam=0: must be > 0"):
        simulate("controller=smc", "controller.lam=0")


def test_reference_pitch_must_stay_below_the_limit():
    with pytest.raises(ConfigError) as info:
        simulate("trajectory.sink_rate=100")
    assert info.value.key == "trajectory.sink_rate"
    assert "pitch" in info.value.rule


def test_unknown_key_and_option_are_refused():
    from hydra.errors import ConfigCompositionException, HydraException
    from omegaconf.errors import ConfigKeyError

    with pytest.raises((HydraException, ConfigKeyError)):
        simulate("vehicle.masss=3")
    with pytest.raises((HydraException, ConfigCompositionException)):
        simulate("controller=pid")
    with pytest.raises(HydraException):
        simulate("vehicle.mass=heavy")


def test_several_bad_fields_are_all_reported_without_crashing():
    from auvctl.compose import option_config
    from auvctl.config.rules import violations

    table2 = option_config("vehicle", "paper")
    bad = dataclasses.replace(table2, added_mass=[1.0, 2.0], mass=float("inf"))
    found = {key for key, _, _ in violations(bad, "vehicle.")}
    assert {"vehicle.mass", "vehicle.added_mass"} <= found

    keys = [key for key, _, _ in violations(dataclasses.replace(table2.inertia, ixx=float("inf")))]
    assert keys == ["ixx"]


EXECUTOR_OPTIONS = ("local", "ray", "slurm", "local_submitit")


@pytest.mark.parametrize("option", EXECUTOR_OPTIONS)
@pytest.mark.parametrize("command", ["simulate", "eval", "compare", "train", "tune", "front", "robustness"])
def test_the_executor_group_is_every_commands(command, option):
    """One group says where work runs, for every command: each option composes, names itself,
    and the default is this machine's processes, one job at a time."""
    cfg = compose_config(command, [f"executor={option}"])
    assert cfg.executor.name == option
    assert compose_config(command, []).executor.name == "local" and compose_config(command, []).executor.jobs == 1


def test_the_executor_group_lists_the_executors_the_code_runs():
    from auvctl.app.executors import SUBMITIT_CLUSTERS
    from auvctl.config.app import EXECUTORS

    options = {p.name.removesuffix(".yaml") for p in resources.files("auvctl.conf").joinpath("executor").iterdir()
               if p.name.endswith(".yaml")}
    assert options == set(EXECUTORS) == set(EXECUTOR_OPTIONS) == {"local", "ray", *SUBMITIT_CLUSTERS}


def test_the_slurm_presets_parameters_are_submitits():
    """executor=slurm's and local_submitit's job parameters are taken by submitit as they stand."""
    pytest.importorskip("submitit")
    from auvctl.app.executors import check_executor

    for option in ("slurm", "local_submitit"):
        executor = compose_config("eval", [f"executor={option}"]).executor
        assert executor.submitit["timeout_min"] >= 60
        refused = check_executor(executor)
        assert refused is None or (option == "slurm" and "srun" in refused[2])


@pytest.mark.parametrize(("overrides", "key", "rule"), [
    (["executor.name=pbs"], "executor.name", "must be one of local, ray, slurm, local_submitit"),
    (["executor.jobs=0"], "executor.jobs", "must be a count >= 1"),
    (["executor=ray", "executor.jobs=2"], "executor.jobs", "is executor=local's"),
    (["executor.jobs=100000"], "executor.jobs", "on this machine"),
])
def test_bad_executor_values_name_the_key(overrides, key, rule):
    with pytest.raises(ConfigError) as info:
        compose_config("eval", overrides)
    assert info.value.key == key and rule in info.value.rule


def test_the_executors_settings_are_checked_before_any_job():
    """A submitit parameter submitit refuses, a ray.init keyword Ray lacks: one line each."""
    from auvctl.app.executors import check_executor

    pytest.importorskip("submitit")
    bad = compose_config("eval", ["executor=local_submitit", "+executor.submitit.slurm_partiton=cpu"]).executor
    key, _, rule = check_executor(bad)
    assert key == "executor.submitit" and "submitit refuses" in rule
    named = compose_config("eval", ["executor=local_submitit", "+executor.submitit.name=x"]).executor
    assert check_executor(named)[0] == "executor.submitit.name"
    for bad, key in (("+executor.submitit.tasks_per_node=2", "tasks_per_node"),  # (each job would run twice)
                     ("+executor.submitit.cpus_per_task=0", "cpus_per_task"),
                     ("+executor.submitit.mem_gb=-1", "mem_gb")):
        assert check_executor(compose_config("eval", ["executor=local_submitit", bad]).executor)[0] == \
            f"executor.submitit.{key}"
    fine = compose_config("eval", ["executor=local_submitit", "executor.submitit.timeout_min=null",
                                   "+executor.submitit.mem_gb=null", "+executor.submitit.gpus_per_node=0"])
    assert check_executor(fine.executor) is None  # (a null drops a parameter)
    if importlib.util.find_spec("ray") is not None:
        ray = compose_config("eval", ["executor=ray", "+executor.ray.adress=auto"]).executor
        assert check_executor(ray)[:2] == ("executor.ray.adress", "auto")
        assert check_executor(compose_config("eval", ["executor=ray", "+executor.ray.namespace=x"]).executor) is None


def test_train_refuses_a_law_whose_gains_a_policy_already_sets():
    with pytest.raises(ConfigError) as info:
        compose_config("train", ["controller=diismc"])
    assert info.value.key == "controller" and "iismc" in info.value.rule
