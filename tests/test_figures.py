"""Figures: drawn through the figure server or straight from the CLI process, the same files."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from auvctl import figures
from auvctl.compose import compose_config
from auvctl.control import build_controller
from auvctl.evaluation import evaluate
from auvctl.sim import Scenario


@pytest.fixture(scope="module")
def episodes():
    cfg = compose_config("compare", ["sim.duration=2.0", "eval.seeds=1"])
    scenario = Scenario.from_config(cfg)
    return {name: evaluate(scenario, build_controller(c, scenario), [0], name).episode
            for name, c in cfg.controllers.items()}


def _names(paths) -> list[str]:
    return sorted(p.name for p in paths)


ALL = sorted(f"{name}.png" for name in figures.FIGURES)


def test_the_figure_server_draws_every_figure(episodes):
    with figures.figure_server():
        server = figures._server
        assert server is not None
        for _ in range(2):  # one server, several requests (the jobs of a multirun)
            job = figures.BackgroundFigures(episodes)
            try:
                assert job.server is server
                assert _names(job.files()) == ALL
            finally:
                job.cleanup()
    assert figures._server is None


def test_without_a_server_the_figures_are_forked_from_here(episodes):
    job = figures.BackgroundFigures(episodes)
    try:
        assert job.server is None and len(job.processes) == len(figures.SHARES)
        assert _names(job.files()) == ALL
    finally:
        job.cleanup()


def test_a_dead_figure_server_means_drawing_in_process(episodes):
    with figures.figure_server():
        server = figures._server
        server._process.kill()
        server._process.join()
        job = figures.BackgroundFigures(episodes)
        try:
            assert _names(job.files()) == ALL  # drawn here after the server did not answer
        finally:
            job.cleanup()
        assert figures._server is None  # not asked again


def test_episodes_diverged_at_the_start_draw_nothing(episodes):
    empty = dataclasses.replace(next(iter(episodes.values())), t=np.zeros(1))
    job = figures.BackgroundFigures({"smc": empty})
    try:
        assert job.files() == []
    finally:
        job.cleanup()
