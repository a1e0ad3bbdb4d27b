"""Results of a simulation: one Episode, or a BatchResult of B members."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from auvctl.control.tracking_error import CHANNELS
from auvctl.metrics import control_metrics, error_metric_arrays, error_metrics
from auvctl.sim.kernel import (
    COMPLETED,
    NONFINITE_COMMAND,
    NONFINITE_STATE,
    PITCH_LIMIT,
    POSITION_LIMIT,
    RUNNING,
)

if TYPE_CHECKING:
    import pandas as pd


def outcome_text(
    outcome: int, n_samples: int, dt: float, fail_value: float, sim_limits: tuple[float, float]
) -> tuple[str, str]:
    """(status, reason) of a member: status 'completed' or 'diverged'; the reason names the limit."""
    t = n_samples * dt
    pitch_limit, position_limit = sim_limits
    if outcome == COMPLETED:
        return "completed", ""
    if outcome == NONFINITE_STATE:
        return "diverged", f"non-finite state at t={t:.2f} s"
    if outcome == NONFINITE_COMMAND:
        return "diverged", f"non-finite control command at t={t:.2f} s"
    if outcome == PITCH_LIMIT:
        return "diverged", (f"|theta|={np.degrees(abs(fail_value)):.1f} deg reached the pitch limit "
                            f"{np.degrees(pitch_limit):.1f} deg at t={t:.2f} s")
    if outcome == POSITION_LIMIT:
        return "diverged", (f"position error {fail_value:.2f} m exceeded the limit {position_limit:g} m "
                            f"at t={t:.2f} s")
    if outcome == RUNNING:
        return "running", f"stopped at t={t:.2f} s before the end of the episode"
    raise ValueError(f"unknown outcome code {outcome}")


@dataclass(frozen=True)
class Episode:
    """One closed-loop episode; arrays cover the recorded samples t_k = k Ts (N + 1 when completed).

    ``tau`` and ``u_p`` hold the applied generalized force and thruster commands computed at
    each sample (the last one is computed but never applied).
    """

    status: str
    reason: str
    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    eta_d: np.ndarray
    tau: np.ndarray
    u_p: np.ndarray
    errors: np.ndarray
    dt: float
    error_stats: np.ndarray
    control_stats: np.ndarray
    gains: np.ndarray | None = None  # DIISMC: (samples, 6) lam1, mu, xi, lam, beta, a in force at each sample
    gain_bounds: np.ndarray | None = None  # DIISMC: (2, 6) the lowest and highest gains its schedule may set
    tau_d_hat: np.ndarray | None = None  # (samples, 6) what the law compensated (0: a Python controller without one)
    tau_d: np.ndarray | None = None  # (samples, 6) the disturbance acting from each sample (process noise included)

    @property
    def channels(self) -> tuple[str, ...]:
        return CHANNELS

    def metrics(self) -> pd.DataFrame:
        """Per-channel std, min, max, rmse, iae, max_abs of the 12 error channels."""
        return error_metrics(self.error_stats, len(self.t), self.dt)

    def control(self) -> dict[str, float]:
        """Control effort (raw and net of hover) and chattering."""
        return control_metrics(self.control_stats)


@dataclass(frozen=True)
class BatchResult:
    """B members simulated together; per-member statistics, traces only when recorded."""

    status: list[str]
    reason: list[str]
    n_samples: np.ndarray
    dt: float
    error_stats: np.ndarray  # (B, 12, .)
    control_stats: np.ndarray  # (B, .)
    episodes: list[Episode] | None = None

    def __len__(self) -> int:
        return len(self.status)

    def metrics(self) -> pd.DataFrame:
        """Long table indexed by (member, channel), columns as :meth:`Episode.metrics`."""
        import pandas as pd

        columns = error_metric_arrays(self.error_stats, self.n_samples, self.dt)
        index = pd.MultiIndex.from_product([range(len(self)), CHANNELS], names=["member", "channel"])
        return pd.DataFrame({k: v.reshape(-1) for k, v in columns.items()}, index=index)

    def member_metrics(self, b: int) -> pd.DataFrame:
        return error_metrics(self.error_stats[b], int(self.n_samples[b]), self.dt)
