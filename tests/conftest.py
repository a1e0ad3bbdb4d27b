"""Shared fixtures: the paper's vehicle and short scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from auvctl.vehicle import AUV


@pytest.fixture(scope="session")
def auv() -> AUV:
    return AUV.paper()


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
