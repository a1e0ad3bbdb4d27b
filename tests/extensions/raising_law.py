"""A law that raises mid-episode when told to (tests/test_scale.py: one job of a sweep that fails)."""

from __future__ import annotations

import numpy as np

from auvctl.control import Controller


class RaisingLaw(Controller):
    """Zero thrust; ``fail_at`` >= 0 raises RuntimeError once t reaches it."""

    def __init__(self, fail_at: float = -1.0) -> None:
        self.fail_at = float(fail_at)

    def command(self, t, eta, nu, ref) -> np.ndarray:
        if 0 <= self.fail_at <= t:
            raise RuntimeError(f"forced failure at t={t:.2f} s")
        return np.zeros(6)
