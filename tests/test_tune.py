"""`auvctl tune`: Optuna over a controller's gains, every trial a child run, a resumable study,
the best gains as a ready controller config; diverging trials pruned."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

FAST = ["eval.seeds=2", "sim.duration=4"]


def client(workdir: Path):
    import mlflow

    return mlflow.MlflowClient(f"sqlite:///{workdir}/runs/mlflow.db")


def tuned(result) -> dict:
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)["runs"][0]


def test_five_trials_are_five_child_runs_and_the_best_gains_a_controller(cli, workdir):
    run = tuned(cli("tune", "--trials", "5", "--study", "five", *FAST, "--json"))
    tune = run["tune"]
    assert (tune["trials_before"], tune["trials_now"], tune["pruned"]) == (0, 5, 0)
    values = [t["value"] for t in tune["trials"]]
    assert tune["best_value"] == pytest.approx(min(values))
    assert set(tune["best_params"]) == {"lam1", "mu", "xi", "lam", "beta", "a"}
    for name, value in tune["best_params"].items():
        low, high = tune["search"][name]
        assert low <= value <= high
    store = client(workdir)
    parent = store.get_run(run["run_id"])
    children = store.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert len(children) == 5 and all(c.info.status == "FINISHED" for c in children)
    best_child = store.get_run(tune["best_run_id"])
    assert best_child.data.metrics["mean_std_12"] == pytest.approx(tune["best_value"])
    assert float(best_child.data.params["controller.lam"]) == pytest.approx(tune["best_params"]["lam"])
    assert parent.data.tags["best_trial"] == str(tune["best_trial"])
    # the written controller reproduces the best trial, as an option of the controller group
    written = yaml.safe_load(Path(tune["controller_yaml"]).read_text())
    assert written["lam1"] == pytest.approx(tune["best_params"]["lam1"]) and written["name"] == "iismc"
    assert tune["use"] == "controller=tuned_five"
    head = Path(tune["controller_yaml"]).read_text().splitlines()[1]  # the scenario its gains are tuned to
    assert head.startswith("# tuned on: ") and all(o in head for o in FAST)
    again = json.loads(cli("eval", tune["use"], *FAST, "--json").stdout)["runs"][0]
    assert again["controllers"]["iismc"]["summary"]["mean_std_12"] == pytest.approx(tune["best_value"], rel=1e-12)


def test_the_same_study_resumes_with_new_trials(cli):
    first = tuned(cli("tune", "--trials", "2", "--study", "resumed", *FAST, "--json"))["tune"]
    second = tuned(cli("tune", "--trials", "2", "--study", "resumed", *FAST, "--json"))["tune"]
    assert (second["trials_before"], second["trials_now"]) == (2, 4)
    gains = [tuple(t[name] for name in second["search"]) for t in second["trials"]]
    assert len(set(gains)) == 4  # resumed sampling does not replay the first trials
    assert [t["trial"] for t in second["trials"][:2]] == [t["trial"] for t in first["trials"]]


def test_diverging_trials_are_pruned_and_their_runs_failed(cli, workdir):
    """With tau_d unknown (compensation none) the paper's gains lose the vehicle: pruned."""
    result = cli("tune", "--trials", "2", "--study", "pruned", "experiment=unknown_disturbance",
                 "eval.seeds=1", "--json")
    run = json.loads(result.stdout)["runs"][0]
    assert run["status"] == "diverged" and run["tune"]["pruned"] == 2
    assert all(t["state"] == "pruned" for t in run["tune"]["trials"])
    store = client(workdir)
    for t in run["tune"]["trials"]:
        child = store.get_run(t["run_id"])
        assert child.info.status == "FAILED" and child.data.tags["reason"].startswith("pruned:")
    assert store.get_run(run["run_id"]).info.status == "FAILED"


@pytest.mark.parametrize(("args", "message"), [
    (["controller=diismc"], "diismc's gains come from its policy"),
    (["n_trials=0"], "n_trials=0: must be >= 1"),
    (["tune.objective=speed"], "tune.objective='speed': must be one of"),
    (["tune.search.lam=[5,1]"], "tune.search.lam=[5.0, 1.0]: must be [low, high] with low < high"),
    (["tune.direction=up"], "tune.direction"),
    (["tune.study=../x"], "tune.study='../x': must be 1-100 letters"),
])
def test_bad_tuning_input_exits_2(cli, args, message):
    result = cli("tune", *args)
    assert result.exit_code == 2 and message in result.stderr


def test_smc_searches_only_its_own_gains(cli):
    tune = tuned(cli("tune", "--controller", "smc", "--trials", "1", "--study", "smc-gains", *FAST, "--json"))["tune"]
    assert set(tune["search"]) == {"lam1", "xi", "lam"}


def test_the_tune_run_has_its_history_and_importance_figures(cli, workdir):
    run = tuned(cli("tune", "--trials", "2", "--study", "figure", *FAST, "--json"))
    figures = [a.path for a in client(workdir).list_artifacts(run["run_id"], "figures")]
    assert figures == ["figures/param_importances.png", "figures/tuning_history.png"]
    import matplotlib

    assert matplotlib.rcParams["axes.facecolor"] == "white"  # (Optuna's ggplot style did not stay)


def test_the_tuned_controller_keeps_what_the_trials_ran_with(cli):
    """Settings outside the search (switching, width, a gain narrowed to one DOF set) are those
    of the trials: controller=tuned_<study> reproduces the best trial exactly."""
    setup = ["controller.switching=tanh", "controller.width=0.05", "tune.search={a:[0.1,0.3]}", *FAST]
    tune = tuned(cli("tune", "--trials", "2", "--study", "kept", *setup, "--json"))["tune"]
    written = yaml.safe_load(Path(tune["controller_yaml"]).read_text())
    assert (written["switching"], written["width"], written["compensation"]) == ("tanh", 0.05, "${compensation}")
    again = json.loads(cli("eval", tune["use"], *FAST, "--json").stdout)["runs"][0]
    assert again["controllers"]["iismc"]["summary"]["mean_std_12"] == pytest.approx(tune["best_value"], rel=1e-12)


def test_a_study_made_with_other_settings_is_refused(cli):
    tuned(cli("tune", "--trials", "1", "--study", "fixed", *FAST, "--json"))
    result = cli("tune", "--trials", "1", "--study", "fixed", "eval.seeds=3", "sim.duration=4")
    assert result.exit_code == 2 and "tune.study='fixed': was made with another seeds" in result.stderr
    result = cli("tune", "--trials", "1", "--study", "fixed", "--controller", "smc", *FAST)
    assert result.exit_code == 2 and "another controller" in result.stderr


@pytest.mark.live
@pytest.mark.parametrize("executor", ["local", "local_submitit"])
def test_two_workers_share_one_study_exactly_n_trials(cli, workdir, executor):
    """--workers 2 on a journal storage: the study gains exactly n_trials finished trials,
    numbered without gaps or twins, each a FINISHED child run of the tune run; nothing RUNNING.
    Forked processes (a shared count), or two submitit jobs (no count shared: 3 trials each)."""
    import optuna

    if executor != "local":
        pytest.importorskip("submitit", reason="no submitit (pip install -e '.[slurm]')")
    storage = f"journal:///{workdir}/runs/two.journal"
    run = tuned(cli("tune", "--workers", "2", "--trials", "6", "--study", f"two_{executor}", f"tune.storage={storage}",
                    "eval.seeds=2", "sim.duration=1", f"executor={executor}", "--json"))
    from auvctl.app.jobs.studies import open_storage

    study = optuna.load_study(study_name=f"two_{executor}", storage=open_storage(storage))
    numbers = sorted(t.number for t in study.trials)
    assert numbers == list(range(6))
    assert all(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED) for t in study.trials)
    assert run["tune"]["trials_now"] == 6 and len(run["tune"]["trials"]) == 6
    store = client(workdir)
    parent = store.get_run(run["run_id"])
    assert parent.info.status == "FINISHED", {k: v for k, v in parent.data.tags.items() if k in ("status", "reason")}
    children = store.search_runs([parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent.info.run_id}'")
    assert sorted(c.info.run_name for c in children) == sorted(f"trial {n}" for n in range(6))
    assert all(c.info.status == "FINISHED" for c in children)
    assert {t.user_attrs["run_id"] for t in study.trials} == {c.info.run_id for c in children}
    assert not store.search_runs([parent.info.experiment_id], "attributes.status = 'RUNNING'")


def test_workers_on_a_sqlite_study_are_refused_in_one_line(cli):
    result = cli("tune", "--workers", "2", "--trials", "2", *FAST)
    assert result.exit_code == 2
    assert "tune.workers=2: > 1 needs a storage safe for concurrent writers" in result.output


def test_a_tune_worker_orphaned_during_its_start_up_runs_no_trial(monkeypatch):
    """Issue 30.6: a worker read its parent's pid only after starting (a tracker, the store, its
    study: 34 s under load); killed meanwhile, auvctl's pid was already its adopter's, and all 6
    trials ran as children of a KILLED parent. The pid is handed over at the fork now."""
    import multiprocessing
    import os
    import types

    from auvctl.app.jobs import tune
    from auvctl.tracking import Tracker

    parents = iter([4242])  # auvctl's pid at the fork, then (start-up over) the adopter's
    monkeypatch.setattr(os, "getppid", lambda: next(parents, 1))
    monkeypatch.setattr(Tracker, "for_worker", staticmethod(lambda: types.SimpleNamespace(process=None)))
    asked = []
    study = types.SimpleNamespace(ask=lambda: asked.append(1) or pytest.fail("a trial asked for nobody"))
    left, finished = multiprocessing.Value("i", 6), multiprocessing.Value("i", 0)
    tune._trial_worker(0, lambda k: study, lambda tracker: None, None, left, finished, None, None, main=4242)
    assert asked == [] and left.value == 6
    monkeypatch.setattr(os, "getppid", lambda: 1)  # gone before the worker began: nothing started at all
    monkeypatch.setattr(Tracker, "for_worker", staticmethod(lambda: pytest.fail("a tracker for nobody")))
    tune._trial_worker(0, None, None, None, left, finished, None, None, main=4242)


def test_where_the_trials_ran_does_not_change_what_a_study_is():
    """A study (tune's, front's) and a chunked eval's kept chunks may go on on another executor:
    any gives the same numbers. The digests are those of before the executor group (a study made
    then still matches: c06ec27ccc91b4c2 is tune's default at 9278757)."""
    from auvctl.app.jobs import front, tune
    from auvctl.app.jobs.evaluate import chunks_key, config_objects
    from auvctl.compose import compose_config, compose_job

    assert tune.study_identity(compose_config("tune", []))["config"] == "c06ec27ccc91b4c2"
    for executor in ("ray", "local_submitit"):
        other = [f"executor={executor}"]
        assert tune.study_identity(compose_config("tune", other)) == tune.study_identity(compose_config("tune", []))
        assert front.study_identity(compose_config("front", other)) == front.study_identity(compose_config("front", []))
        keys = {chunks_key(config_objects(compose_job("eval", o)[0])[1]) for o in (other, [])}
        assert len(keys) == 1
