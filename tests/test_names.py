"""Bad names answered before anything heavy (issue 27, item 2): an unknown key or group option is
one line naming the nearest valid one, exit 2, no run, and nothing of MLflow, matplotlib, torch or
Hydra loaded nor any helper process forked; the names seen without composing agree with the
composed config."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import DictConfig, OmegaConf

from auvctl.app import checks, names
from auvctl.app.errors import BadInput
from auvctl.app.registry import COMMANDS
from auvctl.compose import compose_config, compose_raw

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "conf"

SMCC = "no such option 'smcc' in group 'controller' (did you mean 'smc'? available: diismc, iismc, smc)"
SUGGESTED = [
    (["eval", "contoller=smc"], "contoller=smc: unknown key 'contoller' (did you mean 'controller'?)"),
    (["eval", "controller.lamb=3"],
     "controller.lamb=3: unknown key 'controller.lamb' (did you mean 'controller.lam'?)"),
    (["simulate", "vehicle.inertia.ixxx=1"],
     "vehicle.inertia.ixxx=1: unknown key 'vehicle.inertia.ixxx' (did you mean 'vehicle.inertia.ixx'?)"),
    (["eval", "controller=smc", "controller.lam1=1", "controller.mu=1"],  # smc has no mu
     "controller.mu=1: unknown key 'controller.mu' (`auvctl config show` lists the keys)"),
    (["eval", "controller=smcc"], f"controller=smcc: {SMCC}"),
    (["eval", "--controller", "smcc"], f"controller=smcc: {SMCC}"),
    (["eval", "-m", "controller=smc,iismcc"],
     "controller=smc,iismcc: no such option 'iismcc' in group 'controller' (did you mean 'iismc'? "
     "available: diismc, iismc, smc)"),
    (["simulate", "experiment=heldoutt"], "experiment=heldoutt: no such option 'heldoutt' in group 'experiment' "
     "(did you mean 'heldout'? available: heldout, observed_disturbance, paper_table4, paper_training, "
     "randomized_start, unknown_disturbance)"),
    (["train", "env/reward=tradeof"],
     "env/reward=tradeof: no such option 'tradeof' in group 'env/reward' (did you mean 'tradeoff'? "
     "available: paper, tradeoff)"),
    (["sweep", "--command", "compare", "controllers.smc.lamm=1,2"],  # left to composing: its error says the same
     "controllers.smc.lamm=1: unknown key 'controllers.smc.lamm' (did you mean 'controllers.smc.lam'?) "
     "(job controllers.smc.lamm=1)"),
    (["config", "show", "contoler=smc"], "contoler=smc: unknown key 'contoler' (did you mean 'controller'?)"),
    (["config", "show", "--command", "train", "trainer.gama=0.9"],
     "trainer.gama=0.9: unknown key 'trainer.gama' (did you mean 'trainer.gamma'?)"),
]


def _one_line(result) -> str:
    said = result.stderr + result.stdout
    lines = [line for line in said.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1 and "Traceback" not in said, said
    return lines[0]


@pytest.mark.parametrize(("args", "said"), SUGGESTED)
def test_an_unknown_key_or_option_names_the_nearest_one(cli_in, tmp_path, args, said):
    assert _one_line(cli_in(tmp_path, *args)) == f"error: {said}"
    assert not (tmp_path / "runs").exists()  # no run, no store, no output folder


@pytest.mark.parametrize(("args", "said"), SUGGESTED)
def test_composing_says_the_same_where_the_names_check_is_skipped(cli_in, tmp_path, monkeypatch, args, said):
    """Hydra's and OmegaConf's errors get the same suggestions (a sweep's job overrides aside)."""
    monkeypatch.setattr(names, "check_names", lambda command, overrides: None)
    line = _one_line(cli_in(tmp_path, *args))
    if "-m" in args:  # the job's own override, as Hydra's sweeper spells it
        said = said.replace("controller=smc,iismcc: ", "controller=iismcc: ") + " (job controller=iismcc)"
    assert line == f"error: {said}"


def test_debug_shows_the_names_checks_traceback(cli_in, tmp_path):
    result = cli_in(tmp_path, "eval", "contoller=smc", "--debug")
    assert result.exit_code == 2 and "Traceback" in result.stderr and "did you mean 'controller'" in result.stderr


HEAVY = ("mlflow", "matplotlib", "torch", "hydra", "omegaconf", "pandas", "numpy", "numba", "auvctl.forked")
IN_PROCESS = """
import os, sys
forks = []
os.register_at_fork(before=lambda: forks.append(os.getpid()))
from auvctl.app.cli import main
sys.argv = ["auvctl", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    code = exc.code
print("LOADED", [m for m in {heavy!r} if m in sys.modules], "FORKS", len(forks), "EXIT", code)
"""


@pytest.mark.parametrize("args", [["eval", "contoller=smc"], ["eval", "controller=smcc"],
                                  ["eval", "controller.lamb=3"], ["compare", "--seeds", "2", "baselin=smc"],
                                  ["config", "show", "contoller=smc"]])
def test_a_rejected_name_loads_nothing_heavy_and_forks_nothing(tmp_path, args):
    """Checked in the sys.modules of the process that answered, the console entry's main()."""
    done = subprocess.run([sys.executable, "-c", IN_PROCESS.format(heavy=HEAVY), *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.strip().endswith("LOADED [] FORKS 0 EXIT 2"), (done.stdout, done.stderr)
    assert "did you mean" in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_a_runs_conf_option_is_an_option_and_a_users_controller_is_not_second_guessed(cli_in, tmp_path):
    shutil.copytree(EXAMPLES, tmp_path / "runs" / "conf")
    said = _one_line(cli_in(tmp_path, "simulate", "controller=my_pidd"))
    assert "(did you mean 'my_pid'? available: diismc, iismc, my_pid, smc)" in said, said
    overrides = ["controller=my_pid", "controller.kp=[1,1,1,1,1,1]", "controller.anything=1", "vehicle=my_auv"]
    names.check_names("simulate", [*overrides, f"hydra.searchpath=['file://{tmp_path / 'runs' / 'conf'}']"])
    with pytest.raises(BadInput, match="did you mean 'vehicle.mass'"):
        names.check_names("simulate", ["vehicle=my_auv", "vehicle.mas=3",
                                       f"hydra.searchpath=['file://{tmp_path / 'runs' / 'conf'}']"])
    # a package on the search path may hold any option: composing decides
    names.check_names("simulate", ["controller=pkg_pid", "hydra.searchpath=[pkg://user_pkg.conf]"])


GOOD = [
    ["controller=smc", "controller.lam=3"], ["controller=diismc", "policy=shipped", "controller.policy=x"],
    ["sim.duration=2", "mlflow.log_figures=false", "controller=iismc"], ["experiment=heldout", "controller.mu=1"],
    ["+vehicle@controller.model=paper", "controller.model.mass=11"], ["~controller.phases"],
    ["controller.phases=[{at: 5, lam: 3}]"], ["hydra.job.name=x"], ["executor=ray", "executor.ray.address=auto"],
    ["controller=smc,iismc", "controller.lam=2"], ["seed=3", "compensation=observer"], ["experiment=null"],
    ["++controller.new=1"], ["controller='smc'"], ["vehicle.thrusters.max_thrust=30"], ["eval.seeds=3"],
    ["executor=slurm", "+executor.submitit.slurm_partition=cpu"], ["executor.jobs=2"],
]


@pytest.mark.parametrize("override", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "+hydra.launcher.x=1",
                                      "eval.executor=ray", "+eval.submitit.mem_gb=4", "tune.executor=ray"])
def test_where_work_ran_before_the_executor_group_is_refused_with_its_new_name(override):
    """The three ways a user said where work runs (Hydra's launchers, eval.executor, tune.executor)
    are one group now: an old key is answered at once, with the new one."""
    with pytest.raises(BadInput, match=r"where work runs is the executor group now: executor"):
        names.check_names("tune", [override])


@pytest.mark.parametrize("overrides", GOOD)
def test_what_may_compose_is_not_refused(overrides):
    names.check_names("eval", overrides)


BAD = [("eval", ["contoller=smc"]), ("eval", ["controller.lamb=3"]), ("eval", ["controller=smcc"]),
       ("eval", ["experiment=heldout", "controller.lamm=1"]), ("simulate", ["sim.dtt=0.01"]),
       ("compare", ["controller=smc"]), ("compare", ["baselin=smc"]), ("train", ["env.reward.wieght=1"]),
       ("train", ["trainer=ddpgg"]), ("tune", ["tune.studdy=x"]), ("front", ["front.familly=scalar"]),
       ("robustness", ["robustness.metrik=x"]), ("eval", ["eval.seed=3"]), ("eval", ["env=paper"]),
       ("eval", ["mlflow.tracking=x"]), ("simulate", ["noise=papr"])]


@pytest.mark.parametrize(("command", "overrides"), BAD)
def test_what_the_names_check_refuses_composing_refuses_too(command, overrides):
    with pytest.raises(BadInput):
        names.check_names(command, overrides)
    with pytest.raises(Exception) as composed:  # noqa: PT011 - Hydra's or OmegaConf's own errors
        compose_config(command, overrides)
    assert checks.config_error_message(composed.value, command, overrides) is not None


def _typed_nodes(node: DictConfig, path: str = ""):
    """(path, node) of every node of the composed config that a schema dataclass types."""
    cls = OmegaConf.get_type(node)
    if isinstance(cls, type) and dataclasses.is_dataclass(cls):
        yield path, node
    for key in node:
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_none():
            yield from _typed_nodes(child, f"{path}.{key}" if path else str(key))


@pytest.mark.parametrize("command", list(COMMANDS))
def test_the_names_seen_without_composing_are_the_composed_configs(command):
    seen = 0
    for overrides in ([], *([f"controller={c}"] for c in ("smc", "iismc", "diismc") if command in (
            "simulate", "eval"))):
        for path, node in _typed_nodes(compose_raw(command, overrides)):
            keys = names.keys_at(command, path, overrides)
            if keys is None:  # left to composing (below a dict such as compare's controllers)
                assert path.split(".")[0] in ("controllers", "references"), path
                continue
            assert keys == set(node.keys()), (command, overrides, path)
            seen += 1
    assert seen >= 8


def test_the_memo_follows_the_files_it_read(tmp_path, monkeypatch):
    """What was read from the package's files is kept by their mtime and size: an edit is seen."""
    package = tmp_path / "auvctl"
    package.mkdir()
    library, source = package / "library.py", package / "app.py"
    for copy, original in zip((library, source), names.SCHEMA_SOURCES, strict=True):
        shutil.copy(original, copy)
    monkeypatch.setattr(names, "PACKAGE", package)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    names._memo.cache_clear()
    try:
        first = names._facts((library, source), "schema", names._read_schema)
        assert first["classes"]["SimConfig"]["dt"] is None and "Extra" not in first["classes"]
        assert (tmp_path / "cache" / "auvctl" / f"names-v{names.MEMO_VERSION}.json").is_file()
        names._memo.cache_clear()  # a later process
        assert names._facts((library, source), "schema", lambda path: pytest.fail("read again")) == first
        source.write_text(source.read_text() + "\n\n@dataclass\nclass Extra:\n    x: int = 0\n")
        names._memo.cache_clear()
        assert names._facts((library, source), "schema", names._read_schema)["classes"]["Extra"] == {"x": None}
        library.write_text(library.read_text() + "\n\n@dataclass\nclass Inner:\n    y: int = 0\n")  # the other file
        names._memo.cache_clear()
        assert names._facts((library, source), "schema", names._read_schema)["classes"]["Inner"] == {"y": None}
    finally:
        names._memo.cache_clear()
