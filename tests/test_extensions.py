"""Extension points (docs/extending.md): a user's controller named by ``_target_`` and a user's
vehicle, from runs/conf, a module on the path or a package, on simulate, eval and compare;
each refusal one line, exit 2, no run; a ``_target_`` in a run's files is never imported."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from store import all_runs, client

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SHORT = "sim.duration=1"
QUICK = (SHORT, "mlflow.log_figures=false")  # where no figure is checked: drawing is most of a short run
CANARY = "extension_canary"  # a module that leaves a file behind when it is imported

CONFIGS = {
    "controller/pid_named.yaml": """
        defaults: [my_pid, _self_]
        name: pid_fast
        kp: 120.0
    """,
    "controller/pid_factory.yaml": """
        _target_: user_controllers.make_pid
        stiffness: 2.0
    """,
    "controller/canary.yaml": f"""
        _target_: {CANARY}.Canary
    """,
    "controller/no_module.yaml": """
        _target_: no_such_module.PID
    """,
    "controller/no_class.yaml": """
        _target_: my_pid.NoSuchController
    """,
    "controller/not_a_controller.yaml": """
        _target_: collections.OrderedDict
    """,
    "controller/returns_a_string.yaml": """
        _target_: user_controllers.not_a_controller
    """,
    "controller/typo.yaml": """
        defaults: [my_pid, _self_]
        kpp: 3.0
    """,
    "controller/missing_kd.yaml": """
        _target_: my_pid.PIDController
        kp: 10.0
    """,
    "controller/sets_dt.yaml": """
        defaults: [my_pid, _self_]
        dt: 0.02
    """,
    "controller/not_a_path.yaml": """
        _target_: PIDController
    """,
    "controller/no_target.yaml": """
        kp: 10.0
    """,
    "vehicle/negative_mass.yaml": """
        defaults: [my_auv, _self_]
        mass: -1.0
    """,
}

USER_MODULE = '''
from my_pid import PIDController


def make_pid(model, dt, stiffness=1.0):
    """A factory: the PID of my_pid.yaml with its stiffness scaled (a function may stand for a class)."""
    return PIDController(model, dt, kp=[80.0 * stiffness] * 3 + [30.0] * 3, kd=[60.0] * 3 + [8.0] * 3)


def not_a_controller(model, dt):
    return "pid"
'''

CANARY_MODULE = f'''
from pathlib import Path

Path(__file__).with_name("{CANARY}.imported").write_text("imported")

from my_pid import PIDController


class Canary(PIDController):
    def __init__(self, model, dt):
        super().__init__(model, dt, kp=10.0, kd=5.0)
'''


@pytest.fixture(scope="module")
def user_tree(workdir: Path) -> Path:
    """The working folder of a user: the examples' runs/conf and modules, plus configs that are wrong."""
    shutil.copytree(EXAMPLES / "conf", workdir / "runs" / "conf", dirs_exist_ok=True)
    shutil.copy(EXAMPLES / "my_pid.py", workdir / "my_pid.py")
    for name, text in CONFIGS.items():
        (workdir / "runs" / "conf" / name).write_text(textwrap.dedent(text).lstrip())
    (workdir / "user_controllers.py").write_text(USER_MODULE)
    (workdir / f"{CANARY}.py").write_text(CANARY_MODULE)
    package = workdir / "user_pkg" / "conf" / "controller"  # a package that ships its own config tree
    package.mkdir(parents=True)
    (workdir / "user_pkg" / "__init__.py").write_text("")
    (workdir / "user_pkg" / "conf" / "__init__.py").write_text("")
    (package / "pkg_pid.yaml").write_text("_target_: user_controllers.make_pid\nname: packaged\n")
    return workdir


@pytest.fixture()
def user_cli(cli, user_tree, monkeypatch):
    """The command line in the user's folder, its modules importable (as PYTHONPATH=. would make them)."""
    monkeypatch.syspath_prepend(str(user_tree))
    for name in ("my_pid", "user_controllers", "user_pkg", "user_pkg.conf"):
        sys.modules.pop(name, None)
    return cli




def parse(result) -> dict:
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_simulate_a_controller_from_runs_conf_is_logged_like_a_builtin(user_cli, user_tree):
    report = parse(user_cli("simulate", "controller=my_pid", SHORT, "--json"))
    (run,) = report["runs"]
    assert report["status"] == "completed" and list(run["controllers"]) == ["my_pid"]  # named by its file
    logged = client(user_tree).get_run(run["run_id"])
    assert logged.info.status == "FINISHED" and logged.info.run_name == f"simulate my_pid {SHORT}"
    assert logged.data.tags["controller"] == "my_pid"
    params = logged.data.params
    assert params["controller._target_"] == "my_pid.PIDController" and params["controller.name"] == "my_pid"
    assert params["controller.kp"] == "[80.0, 80.0, 120.0, 30.0, 40.0, 10.0]"
    summary = run["controllers"]["my_pid"]["summary"]
    assert logged.data.metrics["pose_rms"] == pytest.approx(summary["pose_rms"])
    figures = {Path(a.path).name for a in client(user_tree).list_artifacts(run["run_id"])}
    assert {"trajectory_3d.png", "pose_tracking.png", "tracking_errors.png"} <= figures


def test_the_example_pid_tracks_the_helix(user_cli):
    # 10 s of the paper's scenario (Eq. 28 disturbance, noise): centimetres, as the sliding-mode laws
    report = parse(user_cli("eval", "controller=my_pid", "--seeds", "1", "sim.duration=10", "mlflow.log_figures=false",
                            "--json"))
    summary = report["runs"][0]["controllers"]["my_pid"]["summary"]
    assert report["status"] == "completed"
    assert summary["pose_rms"] < 0.05 and summary["pose_rms_steady"] < 0.03
    untuned = parse(user_cli("eval", "controller=my_pid", "--seeds", "1", "sim.duration=10", "controller.kp=1",
                             "controller.kd=1", "controller.ki=0", "mlflow.log_figures=false", "--json"))
    assert untuned["runs"][0]["controllers"]["my_pid"]["summary"]["pose_rms"] > 2 * summary["pose_rms"]


def test_eval_and_a_name_from_the_yaml(user_cli, user_tree):
    report = parse(user_cli("eval", "controller=pid_named", "--seeds", "2", *QUICK, "--json"))
    result = report["runs"][0]["controllers"]["pid_fast"]  # its YAML's name, not the file's
    assert result["seeds"] == [0, 1] and result["channels"]["x"]["std"]["spread"] > 0
    params = client(user_tree).get_run(report["runs"][0]["run_id"]).data.params
    assert params["controller.kp"] == "120.0" and params["controller._target_"] == "my_pid.PIDController"


def test_compare_with_a_user_controller_among_the_builtins(user_cli, user_tree):
    report = parse(user_cli("compare", "~controller@controllers.diismc", "+controller@controllers.my_pid=my_pid",
                            "+controller@controllers.factory=pid_factory", "--seeds", "2", *QUICK, "--json"))
    run = report["runs"][0]
    assert list(run["controllers"]) == ["smc", "iismc", "my_pid", "factory"]
    assert {"my_pid vs smc", "factory vs my_pid"} <= set(run["pairs"])
    children = {r.data.tags["controller"]: r for r in all_runs(user_tree)
                if r.data.tags.get("mlflow.parentRunId") == run["run_id"]}
    assert set(children) == {"smc", "iismc", "my_pid", "factory"}
    assert children["factory"].data.params["controller._target_"] == "user_controllers.make_pid"
    assert children["my_pid"].data.metrics["pose_rms"] == pytest.approx(
        run["controllers"]["my_pid"]["summary"]["pose_rms"])
    # the factory's stiffness doubles the position gains: another controller, other numbers
    assert run["controllers"]["factory"]["summary"]["pose_rms"] != run["controllers"]["my_pid"]["summary"]["pose_rms"]


def test_a_user_controller_placed_on_a_front_as_a_reference(user_cli):
    report = parse(user_cli("front", "+controller@references.my_pid=my_pid", "--trials", "2", "front.population=2",
                            "eval.seeds=1", *QUICK, "--json"))
    references = report["runs"][0]["front"]["references"]
    assert references["my_pid"]["controller"] == "my_pid" and references["my_pid"]["status"] == "completed"


def test_a_controller_config_shipped_in_a_package(user_cli):
    report = parse(user_cli("simulate", "controller=pkg_pid", "hydra.searchpath=[pkg://user_pkg.conf]", *QUICK,
                            "--json"))
    assert list(report["runs"][0]["controllers"]) == ["packaged"]


@pytest.mark.live
def test_the_console_command_with_the_module_on_pythonpath(user_tree):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["PYTHONPATH"] = os.pathsep.join([str(user_tree), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-m", "auvctl", "simulate", "controller=my_pid", *QUICK, "--json"],
                          cwd=user_tree, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["runs"][0]["controllers"]["my_pid"]["status"] == "completed"


def test_a_user_vehicle_changes_the_results_and_is_logged(user_cli, user_tree):
    quiet = ("noise=none", *QUICK, "controller=smc", "--json")
    paper = parse(user_cli("simulate", *quiet))["runs"][0]
    heavy = parse(user_cli("simulate", "vehicle=my_auv", *quiet))["runs"][0]
    assert heavy["status"] == "completed"
    # 4 kg more weight against the same buoyancy: the thrusters hold 39 N less of it (SMC's
    # feedforward computes with the plant's model, so it tracks as well, with other thrust)
    paper_effort, heavy_effort = (r["controllers"]["smc"]["summary"]["effort_net"] for r in (paper, heavy))
    assert heavy_effort != pytest.approx(paper_effort, rel=0.05)
    params = client(user_tree).get_run(heavy["run_id"]).data.params
    assert params["vehicle.name"] == "my_auv" and params["vehicle.mass"] == "14.0"
    # and with a user controller, in a compare
    report = parse(user_cli("compare", "vehicle=my_auv", "~controller@controllers.diismc",
                            "+controller@controllers.my_pid=my_pid", "--seeds", "1", *QUICK, "--json"))
    assert report["runs"][0]["controllers"]["my_pid"]["status"] == "completed"


REFUSED = [
    (["simulate", "controller=no_module"],
     "controller._target_='no_such_module.PID': does not import (No module named 'no_such_module')"),
    (["simulate", "controller=no_class"], "controller._target_='my_pid.NoSuchController': does not import"),
    (["simulate", "controller=not_a_controller"], "is a class but not an auvctl.control.Controller"),
    (["simulate", "controller=returns_a_string"], "returned a str, not an auvctl.control.Controller"),
    (["simulate", "controller=typo"], "controller.kpp=3.0: is not a parameter of my_pid.PIDController"),
    (["simulate", "controller=missing_kd"], "needs kd: set controller.kd"),
    (["simulate", "controller=my_pid", "controller.kp=-1"],
     "controller='my_pid.PIDController': building it raised ValueError: kp must be >= 0"),
    (["simulate", "controller=sets_dt"], "controller.dt=0.02: is passed by auvctl"),
    (["simulate", "controller=not_a_path"], "controller._target_='PIDController': must be a dotted path"),
    (["simulate", "controller=no_target"], "or name a Controller by _target_"),
    (["simulate", "controller=my_pid", "controller.bogus=1"], "controller.bogus"),
    (["compare", "+controller@controllers.mine=typo"], "controllers.mine.kpp=3.0: is not a parameter"),
    (["eval", "vehicle=negative_mass"], "vehicle.mass=-1.0: must be > 0"),
    (["train", "controller=my_pid"], "train sets the gains of the iismc law: a controller of your own"),
    (["tune", "controller=my_pid"], "tune searches the gains of smc or iismc: a controller of your own"),
    (["front", "controller=my_pid"], "front searches the constant gains of smc or iismc"),
    (["front", "+controller@references.mine=typo"], "references.mine.kpp=3.0: is not a parameter"),
    (["robustness", "+controller@controllers.my_pid=my_pid"],
     "controllers.my_pid='my_pid.PIDController': robustness varies what the sliding-mode laws are told"),
]


@pytest.mark.parametrize(("args", "message"), REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_bad_user_input_is_one_line_exit_2_and_no_run(user_cli, user_tree, args, message):
    before = len(all_runs(user_tree))
    result = user_cli(*args, *QUICK)
    assert result.exit_code == 2, result.output
    assert message in result.stderr
    assert "Traceback" not in result.output and len(result.stderr.strip().splitlines()) == 1
    assert len(all_runs(user_tree)) == before


HOSTILE = {  # a controller YAML someone handed over: each would act if called, and none builds a Controller
    "opens": ("_target_: builtins.open\nfile: {out}\nmode: w\n", "is a function of io, Python's own"),
    "copies": ("_target_: shutil.copyfile\nsrc: /etc/hostname\ndst: {out}\n", "is a function of shutil, Python's own"),
    "makes_a_folder": ("_target_: pathlib.Path.mkdir\nself: {out}\n", "is a function of pathlib, Python's own"),
    "makes_a_temp": ("_target_: tempfile.mkdtemp\ndir: {out}\n", "is a function of tempfile, Python's own"),
    "nested": ("_target_: user_controllers.make_pid\nstiffness: {{_target_: builtins.open, file: {out}, mode: w}}\n",
               "controller.stiffness._target_='builtins.open': is a function of io, Python's own"),
    # a review: a dunder, or a method bound to a standard-library object, has no module of its own
    "through_call": ("_target_: auvctl.control.base.Controller\n_args_: [{{_target_: builtins.open.__call__, "
                     "_args_: [{out}, w]}}]\n", "controller._args_[0]._target_='builtins.open.__call__': is reached "
                     "through a dunder attribute"),
    "bound_method": ("_target_: user_controllers.make_pid\nstiffness: {{_target_: sys.path.append, _args_: [{out}]}}\n",
                     "controller.stiffness._target_='sys.path.append': is a function of builtins, Python's own"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_a_standard_library_target_is_refused_before_it_is_called(user_cli, user_tree, tmp_path, name):
    """An adversarial pass (issue 30): `_target_: builtins.open` (or shutil.copyfile, Path.mkdir,
    tempfile.mkdtemp, or one nested in a parameter) was called, and its file written, before the
    result was refused as no Controller. Now refused, in one line, before any call."""
    out = tmp_path / "made_by_the_yaml"
    text, said = HOSTILE[name]
    (user_tree / "runs" / "conf" / "controller" / f"hostile_{name}.yaml").write_text(text.format(out=out))
    if name == "makes_a_temp":
        out.mkdir()
    before = len(all_runs(user_tree))
    result = user_cli("simulate", f"controller=hostile_{name}", *QUICK)
    assert result.exit_code == 2 and said in result.stderr, result.output
    assert len(result.stderr.strip().splitlines()) == 1 and len(all_runs(user_tree)) == before
    assert (list(out.iterdir()) == []) if name == "makes_a_temp" else not out.exists()


def test_a_sliding_mode_subclass_that_overrides_command_is_refused(user_tree):
    from auvctl.compose import controller_options
    from auvctl.control import SMC
    from auvctl.control.sliding_mode import LAM
    from auvctl.control.user import build_user_controller
    from auvctl.errors import ConfigError
    from auvctl.sim import build, run_episode

    _, scenario, builtin = build(SHORT, "controller=smc", "controller.lam=8")
    table3 = controller_options("smc")  # the gains a user's YAML would give (the schema has none of its own)
    smc = build_user_controller({"_target_": "auvctl.control.SMC", "lam1": table3["lam1"], "xi": table3["xi"],
                                 "lam": 8.0}, scenario)
    assert isinstance(smc, SMC) and smc.model is scenario.plant.model  # the law's own VehicleModel: compiled
    assert np.all(smc.gains[LAM] == 8.0)
    np.testing.assert_array_equal(run_episode(scenario, smc).errors, run_episode(scenario, builtin).errors)
    with pytest.raises(ConfigError, match="overrides command"):
        build_user_controller({"_target_": f"{__name__}.rewritten_smc"}, scenario)


def rewritten_smc(model, dt, disturbance):
    """A factory for the test above: SMC with a command() of its own, which the kernel would skip."""
    from auvctl.control import SMC

    class Rewritten(SMC):
        def command(self, t, eta, nu, ref):
            return np.zeros(6)

    return Rewritten.paper(model.model, dt, disturbance=disturbance)


def test_the_python_api_composes_the_same_extension(user_tree, monkeypatch):
    from auvctl import simulate
    from auvctl.compose import compose_config

    monkeypatch.syspath_prepend(str(user_tree))
    search = f"hydra.searchpath=['file://{user_tree / 'runs' / 'conf'}']"
    cfg = compose_config("simulate", ["controller=my_pid", search])
    assert cfg.controller["name"] == "my_pid" and cfg.controller["_target_"] == "my_pid.PIDController"
    assert simulate("controller=my_pid", search, SHORT).status == "completed"


# --- a `_target_` in what a user is handed (policy files, a run's config.yaml) imports nothing ---


def _canary_imported(folder: Path) -> bool:
    return (folder / f"{CANARY}.imported").exists() or CANARY in sys.modules


def _forget_canary(folder: Path) -> None:
    (folder / f"{CANARY}.imported").unlink(missing_ok=True)
    sys.modules.pop(CANARY, None)


def test_the_canary_is_imported_when_the_users_own_config_names_it(user_cli, user_tree):
    # the check below can fail: the same _target_ from the composed config does import
    _forget_canary(user_tree)
    parse(user_cli("simulate", "controller=canary", *QUICK, "--json"))
    assert _canary_imported(user_tree)
    _forget_canary(user_tree)


def test_a_target_inside_a_policy_file_imports_nothing(user_cli, user_tree):
    from auvctl.control.policy import GainPolicy, shipped_policy_path

    policy = GainPolicy.load(shipped_policy_path())
    policy.meta.update({"_target_": f"{CANARY}.Canary", "controller": {"_target_": f"{CANARY}.Canary"}})
    path = policy.save(user_tree / "handed_policy.npz")
    _forget_canary(user_tree)
    report = parse(user_cli("eval", "controller=diismc", f"policy={path}", "--seeds", "1", *QUICK, "--json"))
    assert report["runs"][0]["controllers"]["diismc"]["status"] == "completed"
    assert not _canary_imported(user_tree)


def test_a_target_inside_a_runs_config_yaml_is_refused_on_resume(user_tree, monkeypatch):
    from omegaconf import OmegaConf

    from auvctl.app.jobs.train import stored_config
    from auvctl.compose import compose_raw
    from auvctl.errors import ConfigError

    handed = OmegaConf.to_container(compose_raw("train"), resolve=True, enum_to_str=True)
    handed["controller"] = {"_target_": f"{CANARY}.Canary"}
    path = user_tree / "handed_config.yaml"
    path.write_text(OmegaConf.to_yaml(handed))
    monkeypatch.syspath_prepend(str(user_tree))
    _forget_canary(user_tree)
    with pytest.raises(ConfigError, match="names a _target_ at controller._target_"):
        stored_config("0123", lambda uri: path)  # fetches the run's config.yaml: the handed file
    assert not _canary_imported(user_tree)


@pytest.mark.parametrize("value", ["${oc.env:SECRET_TOKEN}", "${oc.decode:${oc.env:SECRET_TOKEN}}",
                                   "x ${ oc.env : SECRET_TOKEN } y"])
def test_a_resolver_inside_a_runs_config_yaml_is_refused_on_resume(tmp_path, monkeypatch, value):
    """A resumed run's config.yaml edited to read an environment variable: resolved on the merge,
    its value would land in policy.npz's meta and policy.json, both logged. Refused, named; a
    plain interpolation of another key is the config's own and stays."""
    from omegaconf import OmegaConf

    from auvctl.app.jobs.train import stored_config
    from auvctl.compose import compose_raw
    from auvctl.errors import ConfigError

    monkeypatch.setenv("SECRET_TOKEN", "t0ken")
    handed = OmegaConf.to_container(compose_raw("train"), resolve=True, enum_to_str=True)
    handed["controller"]["name"] = value
    path = tmp_path / "handed_config.yaml"
    path.write_text(OmegaConf.to_yaml(handed))
    with pytest.raises(ConfigError, match=r"calls a resolver at controller\.name") as refused:
        stored_config("0123", lambda uri: path)
    assert "t0ken" not in str(refused.value)
    handed["controller"]["name"] = "${trainer.algo}"  # (not a resolver: a key of the same file)
    path.write_text(OmegaConf.to_yaml(handed))
    kept = stored_config("0123", lambda uri: path)
    assert OmegaConf.to_container(kept, resolve=False)["controller"]["name"] == "${trainer.algo}"
