"""Shared fixtures: the paper's vehicle, short scenarios, and the command line on a local store."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from auvctl.compose import paper_vehicle
from auvctl.vehicle import AUV


@pytest.fixture(scope="session")
def auv() -> AUV:
    return paper_vehicle()


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, request) -> Path:
    """One folder (and so one local store) per test module: creating a sqlite store costs seconds."""
    return tmp_path_factory.mktemp(request.module.__name__.rpartition(".")[2])


@pytest.fixture()
def cli_in(monkeypatch):
    """``cli_in(folder, "simulate", ...)``: the Typer app in this process, in ``folder``, on its local store."""
    from typer.testing import CliRunner

    from auvctl.app.cli import app

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    runner = CliRunner()

    def invoke(folder: Path, *args: str):
        monkeypatch.chdir(folder)
        return runner.invoke(app, list(args), catch_exceptions=False)

    return invoke


@pytest.fixture()
def cli(workdir, cli_in, monkeypatch):
    """``cli("eval", "--json", ...)``: ``cli_in`` in the module's ``workdir`` (one store a module)."""
    monkeypatch.chdir(workdir)
    return functools.partial(cli_in, workdir)
