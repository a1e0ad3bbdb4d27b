"""Seeded Gaussian sensor noise on the measured state and process noise on tau_d (spec 4)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class NoiseDraw(NamedTuple):
    """Noise for one episode, already scaled; an empty array means that noise is off."""

    sensor: np.ndarray  # (N + 1, 12): added to [eta, nu] at each sample k = 0 ... N
    process: np.ndarray  # (N, 6): added to tau_d, held over step k


class NoiseModel:
    """Per-channel standard deviations: 12 for the sensors ([eta, nu]), 6 for the process."""

    def __init__(self, sensor_std: np.ndarray, process_std: np.ndarray) -> None:
        self.sensor_std = np.broadcast_to(np.asarray(sensor_std, dtype=np.float64), (12,)).copy()
        self.process_std = np.broadcast_to(np.asarray(process_std, dtype=np.float64), (6,)).copy()

    @property
    def has_sensor_noise(self) -> bool:
        return bool(np.any(self.sensor_std > 0))

    @property
    def has_process_noise(self) -> bool:
        return bool(np.any(self.process_std > 0))

    def draw(self, seed: int, n_steps: int) -> NoiseDraw:
        """The noise of one episode of ``n_steps`` steps; the same seed gives the same draw.

        Sensor noise is drawn first, then process noise, from one ``numpy`` PCG64 stream.
        """
        rng = np.random.default_rng(seed)
        sensor = (rng.standard_normal((n_steps + 1, 12)) * self.sensor_std
                  if self.has_sensor_noise else np.zeros((0, 12)))
        process = (rng.standard_normal((n_steps, 6)) * self.process_std
                   if self.has_process_noise else np.zeros((0, 6)))
        return NoiseDraw(sensor, process)
