"""A Monte-Carlo evaluation split into chunks run in other processes: the same statistics, seed
for seed, as one batched call."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auvctl.app.chunks import local_map
from auvctl.compose import compose_config
from auvctl.control import build_controller
from auvctl.evaluation import evaluate, evaluate_chunked, split_seeds
from auvctl.sim import Scenario


def test_the_seeds_split_into_balanced_consecutive_chunks():
    seeds = list(range(10))
    parts = split_seeds(seeds, 3)
    assert parts == [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert split_seeds([5, 9], 4) == [[5], [9]]  # never an empty chunk
    assert split_seeds(seeds, 1) == [seeds]


@pytest.mark.parametrize("law", ["smc", "iismc", "diismc"])
def test_chunks_in_other_processes_equal_one_batched_call(law):
    cfg = compose_config("eval", [f"controller={law}", "sim.duration=1", "eval.seeds=7"])
    scenario = Scenario.from_config(cfg)
    controller = build_controller(cfg.controller, scenario)
    seeds = cfg.eval.seed_list()
    whole = evaluate(scenario, controller, seeds, law)
    chunked = evaluate_chunked(scenario, controller, seeds, law, 3, local_map)
    assert chunked.seeds == whole.seeds and chunked.batch.status == whole.batch.status
    np.testing.assert_array_equal(chunked.batch.error_stats, whole.batch.error_stats)
    np.testing.assert_array_equal(chunked.batch.control_stats, whole.batch.control_stats)
    np.testing.assert_array_equal(chunked.batch.n_samples, whole.batch.n_samples)
    assert chunked.summary()["mean_std_12"] == whole.summary()["mean_std_12"]
    np.testing.assert_array_equal(chunked.episode.eta, whole.episode.eta)  # seed 0, for the figures


def test_eval_with_chunks_reports_what_eval_without_reports(cli):
    args = ("eval", "--controller", "iismc", "--seeds", "5", "sim.duration=1", "mlflow.log_figures=false", "--json")
    plain = json.loads(cli(*args).stdout)["runs"][0]["controllers"]["iismc"]
    chunked = json.loads(cli(*args, "eval.chunks=2").stdout)["runs"][0]["controllers"]["iismc"]
    assert chunked["channels"] == plain["channels"] and chunked["seeds"] == plain["seeds"]
    for key in ("pose_rms", "mean_std_12", "effort", "chattering"):
        assert chunked["summary"][key] == plain["summary"][key]


@pytest.mark.parametrize(("override", "message"), [
    ("eval.chunks=0", "eval.chunks=0: must be a count >= 1"),
    ("eval.executor=slurm", "eval.executor='slurm': must be one of local, ray"),
])
def test_bad_chunking_is_refused_in_one_line(cli, override, message):
    result = cli("eval", "--seeds", "3", override)
    assert result.exit_code == 2 and message in result.output
