"""Table-4 statistics of tracking errors and control metrics (model.md §10).

Error statistics are accumulated online, sample by sample, by the compiled simulation loop
(so a 1,000-member batch needs no stored time series); :func:`error_metrics` turns the
accumulators into the table. Samples are t_k = k Ts, k = 0 ... N, both ends included,
computed from the true state.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING

import numpy as np

from auvctl.control.tracking_error import CHANNELS
from auvctl.jit import inline_njit

if TYPE_CHECKING:
    import pandas as pd

# Columns of the per-channel accumulator (12, N_ERROR_STATS). The last four split the pose
# channels (0-5; zero on the velocity channels) at the transient window: sum of e^2 and the
# sample count over samples k < n_transient (t_k < transient_s), then over the rest.
MEAN, M2, MIN, MAX, SUMSQ, SUMABS, FIRSTABS, LASTABS = range(8)
SUMSQ_TRANSIENT, N_TRANSIENT, SUMSQ_STEADY, N_STEADY = range(8, 12)
N_ERROR_STATS = 12
# Columns of the control accumulator (N_CONTROL_STATS,): chattering split as above, each
# increment |u_p[k] - u_p[k-1]| counted in the window of its later command k.
EFFORT, EFFORT_NET, CHATTERING, CHATTERING_TRANSIENT, CHATTERING_STEADY = range(5)
N_CONTROL_STATS = 5

POSE_CHANNELS = CHANNELS[:6]
METRIC_COLUMNS = ("std", "min", "max", "rmse", "iae", "max_abs")


@inline_njit
def accumulate_error_into(stats: np.ndarray, n_before: int, channel: int, value: float) -> None:
    """Add one sample to a channel's accumulator: Welford mean/M2, bounds, sums (model.md §10)."""
    a = abs(value)
    if n_before == 0:
        stats[channel, MEAN] = value
        stats[channel, M2] = 0.0
        stats[channel, MIN] = value
        stats[channel, MAX] = value
        stats[channel, SUMSQ] = value * value
        stats[channel, SUMABS] = a
        stats[channel, FIRSTABS] = a
        stats[channel, LASTABS] = a
        return
    n = n_before + 1
    delta = value - stats[channel, MEAN]
    stats[channel, MEAN] += delta / n
    stats[channel, M2] += delta * (value - stats[channel, MEAN])
    stats[channel, MIN] = min(stats[channel, MIN], value)
    stats[channel, MAX] = max(stats[channel, MAX], value)
    stats[channel, SUMSQ] += value * value
    stats[channel, SUMABS] += a
    stats[channel, LASTABS] = a


def error_metric_arrays(stats: np.ndarray, n_samples: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """The table's columns from accumulators (..., 12, N_ERROR_STATS) and sample counts (...):
    std (population), min, max, rmse, iae (trapezoid), max |e|; NaN where nothing was sampled."""
    n = np.asarray(n_samples, dtype=np.float64)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        columns = {
            "std": np.sqrt(np.maximum(stats[..., M2], 0.0) / n),
            "min": stats[..., MIN].copy(),
            "max": stats[..., MAX].copy(),
            "rmse": np.sqrt(stats[..., SUMSQ] / n),
            "iae": np.where(n > 1, dt * (stats[..., SUMABS] - 0.5 * (stats[..., FIRSTABS] + stats[..., LASTABS])), 0.0),
            "max_abs": np.maximum(np.abs(stats[..., MIN]), np.abs(stats[..., MAX])),
        }
    empty = np.broadcast_to(n == 0, columns["std"].shape)
    for values in columns.values():
        values[empty] = np.nan
    return columns


def error_metrics(stats: np.ndarray, n_samples: int, dt: float) -> pd.DataFrame:
    """The per-channel table of one episode, indexed by channel (columns: METRIC_COLUMNS)."""
    import pandas as pd

    columns = error_metric_arrays(stats, np.asarray(n_samples), dt)
    return pd.DataFrame(columns, index=pd.Index(CHANNELS, name="channel"))


def control_metrics(stats: np.ndarray) -> dict[str, float]:
    """Effort sum ||tau_k||^2 Ts, the same net of the hover wrench g(eta_k), and chattering
    sum |u_p[k+1] - u_p[k]|, over the applied commands k = 0 ... N - 1 (the command computed at
    the last sample is never applied); chattering split at the transient window as in
    :func:`chattering_windows`."""
    return {"effort": float(stats[EFFORT]), "effort_net": float(stats[EFFORT_NET]),
            "chattering": float(stats[CHATTERING]), **chattering_windows(stats)}


def pose_rms(metrics: pd.DataFrame) -> float:
    """RMS of the six pose-error RMSEs, metres and radians mixed as in model.md §10: one absolute figure."""
    return float(np.sqrt(np.mean(metrics.loc[list(POSE_CHANNELS), "rmse"].to_numpy() ** 2)))


def pose_rms_windows(error_stats: np.ndarray) -> dict[str, float]:
    """``pose_rms`` over the transient window (samples t_k < transient_s) and over the rest.

    As :func:`pose_rms` takes the seeds' mean table: per seed and pose channel the RMSE over
    the window's own samples, sqrt(sum e^2 / n), averaged over the seeds that have samples
    there; then the RMS of the six. ``error_stats``: (12, N_ERROR_STATS) of one episode or
    (B, 12, N_ERROR_STATS) of B seeds. NaN where no seed has a sample in the window (a
    window of length 0, or an episode that stopped before it began).
    """
    import warnings

    stats = np.asarray(error_stats).reshape(-1, *np.shape(error_stats)[-2:])[:, :6]
    out = {}
    for key, total, count in (("pose_rms_transient", SUMSQ_TRANSIENT, N_TRANSIENT),
                              ("pose_rms_steady", SUMSQ_STEADY, N_STEADY)):
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # nanmean of a window no seed reached
            rmse = np.nanmean(np.sqrt(stats[..., total] / stats[..., count]), axis=0)
        out[key] = float(np.sqrt(np.mean(rmse**2)))
    return out


def chattering_windows(control_stats: np.ndarray) -> dict[str, float]:
    """Chattering over the transient window and over the rest, averaged over the seeds like
    ``chattering``: the increments |u_p[k] - u_p[k-1]| with 1 <= k < n_transient, then those
    with n_transient <= k <= N - 1 (the two add up to ``chattering``). ``control_stats``:
    (N_CONTROL_STATS,) or (B, N_CONTROL_STATS)."""
    stats = np.asarray(control_stats).reshape(-1, N_CONTROL_STATS).mean(axis=0)
    return {"chattering_transient": float(stats[CHATTERING_TRANSIENT]),
            "chattering_steady": float(stats[CHATTERING_STEADY])}


def mean_std(metrics: pd.DataFrame) -> float:
    """The mean of the 12 channels' standard deviations (model.md §10)."""
    return float(metrics["std"].mean())


def improvement(
    baseline: pd.DataFrame, candidate: pd.DataFrame, stat: str = "std", floor: float = 1e-3
) -> pd.DataFrame:
    """Per channel: baseline, candidate, % improvement (baseline - candidate) / baseline.

    ``below_floor`` flags channels whose baseline is under ``floor``: there the relative
    figure explodes and means little (model.md §10).
    """
    import pandas as pd

    base = baseline[stat].astype(float)
    cand = candidate[stat].astype(float).reindex(base.index)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = 100.0 * (base - cand) / base
    pct = pct.where(np.isfinite(pct))  # a zero baseline has no relative figure: NaN, not inf
    return pd.DataFrame(
        {"baseline": base, "candidate": cand, "improvement_pct": pct, "below_floor": base.abs() < floor}
    )


def headline(baseline: pd.DataFrame, candidate: pd.DataFrame, stat: str = "std") -> float:
    """The paper's headline: the mean over the 12 channels of the % improvement in ``stat``
    (channels with a zero baseline, which have no relative figure, are left out)."""
    return float(improvement(baseline, candidate, stat)["improvement_pct"].mean())


def paper_table4() -> pd.DataFrame:
    """The paper's Table 4 (std and the two printed bound magnitudes), indexed by (controller, channel)."""
    import pandas as pd

    with resources.files("auvctl.data").joinpath("table4.csv").open() as fh:
        table = pd.read_csv(fh, comment="#")
    return table.set_index(["controller", "channel"]).sort_index()
