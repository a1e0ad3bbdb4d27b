"""Reference trajectory, disturbance and noise (model.md §3-4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvctl.scenario.disturbance import SinusoidalDisturbance
from auvctl.scenario.noise import NoiseModel
from auvctl.scenario.trajectory import Helix


@pytest.fixture(scope="module")
def helix() -> Helix:
    return Helix(radius=2.0, period=20.0, sink_rate=0.1)


def test_helix_derivatives_match_finite_differences(helix):
    t = np.linspace(0.3, 19.7, 97)
    h = 1e-5
    ref = helix(t)
    plus, minus = helix(t + h), helix(t - h)
    d_eta = plus.eta_d - minus.eta_d
    d_eta[:, 5] = (d_eta[:, 5] + np.pi) % (2 * np.pi) - np.pi  # psi_d is wrapped
    np.testing.assert_allclose(d_eta / (2 * h), ref.eta_d_dot, atol=1e-7)
    np.testing.assert_allclose((plus.eta_d_dot - minus.eta_d_dot) / (2 * h), ref.eta_d_ddot, atol=1e-7)


def test_helix_closed_form(helix):
    w = 2 * math.pi / 20.0
    ref = helix(0.0)
    np.testing.assert_allclose(ref.eta_d, [0, 0, 0, 0, math.atan2(0.1, 2 * w), 0], atol=1e-15)
    assert ref.eta_d[4] == pytest.approx(0.158, abs=1e-3)
    np.testing.assert_allclose(ref.eta_d_dot, [2 * w, 0, 0.1, 0, 0, -w], atol=1e-15)
    # psi_d = -w t wrapped: no jump of pi at t = 5 s or 15 s (the atan(y'/x') mistake).
    t = np.linspace(0, 20, 2001)
    psi = helix(t).eta_d[:, 5]
    np.testing.assert_allclose(psi, (-w * t + np.pi) % (2 * np.pi) - np.pi, atol=1e-12)
    jumps = np.abs(np.diff(psi))
    assert np.sum(jumps > 1.0) == 1  # the single 2 pi wrap at t = 10 s
    assert abs(t[1:][jumps > 1.0][0] - 10.0) < 0.02


def test_disturbance_eq28():
    d = SinusoidalDisturbance(np.full(6, 0.4), np.full(6, 0.3), np.full(6, 0.2), np.full(6, 0.1), np.full(6, 0.5))
    t = 3.0
    np.testing.assert_allclose(d(t), 0.4 + 0.3 * math.sin(0.6) + 0.1 * math.cos(1.5))
    assert d(np.array([0.0, 1.0])).shape == (2, 6)
    np.testing.assert_array_equal(SinusoidalDisturbance.none()(np.linspace(0, 5, 7)), 0.0)


def test_noise_is_seeded_and_scaled():
    noise = NoiseModel(np.arange(12) * 0.01, 0.5)
    a, b = noise.draw(7, 1000), noise.draw(7, 1000)
    np.testing.assert_array_equal(a.sensor, b.sensor)
    assert a.sensor.shape == (1001, 12) and a.process.shape == (1000, 6)
    np.testing.assert_allclose(a.sensor.std(axis=0), np.arange(12) * 0.01, rtol=0.1)
    assert not np.array_equal(a.sensor, noise.draw(8, 1000).sensor)
    off = NoiseModel(0.0, 0.0).draw(1, 10)
    assert off.sensor.size == 0 and off.process.size == 0
