"""Controllers side by side under identical conditions, in the layout of the paper's Table 4.

``python -m auvctl.comparison [OVERRIDES]`` prints SMC and IISMC on the evaluation scenario
(Eq. 28 disturbance fed forward, sensor noise, 20 s) with the paper's numbers beside ours.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from auvctl.metrics import headline, improvement, mean_std, paper_table4, pose_rms
from auvctl.sim import Episode, simulate

PAPER_NAMES = {"smc": "SMC", "iismc": "IISMC", "diismc": "DIISMC"}


@dataclass(frozen=True)
class Comparison:
    episodes: dict[str, Episode]

    def table(self) -> pd.DataFrame:
        """Per channel and controller: our std, min, max and the paper's std (Table 4 layout)."""
        paper = paper_table4()
        blocks = {}
        for name, ep in self.episodes.items():
            m = ep.metrics()
            block = m[["std", "min", "max"]].copy()
            key = PAPER_NAMES.get(name)
            block["paper_std"] = paper.loc[key, "std"].reindex(m.index).to_numpy() if key in paper.index else np.nan
            blocks[name] = block
        return pd.concat(blocks, axis=1)

    def summary(self, baseline: str = "smc") -> pd.DataFrame:
        """Absolute figures and the paper's mean-of-12 relative headline, per controller."""
        base = self.episodes[baseline].metrics()
        rows = {}
        for name, ep in self.episodes.items():
            m = ep.metrics()
            rows[name] = {
                "status": ep.status,
                "pose_rms": pose_rms(m),
                "mean_std_12": mean_std(m),
                f"headline_vs_{baseline}_pct": headline(base, m),
                "channels_below_floor": int(improvement(base, m)["below_floor"].sum()),
                "effort_net": ep.control()["effort_net"],
                "chattering": ep.control()["chattering"],
            }
        return pd.DataFrame(rows).T


def compare(controllers: Sequence[str] = ("smc", "iismc"), overrides: Sequence[str] = ()) -> Comparison:
    """Simulate each controller option with the same overrides (and so the same noise seed)."""
    return Comparison({name: simulate(f"controller={name}", *overrides) for name in controllers})


def main(argv: Sequence[str] | None = None) -> None:
    overrides = list(sys.argv[1:] if argv is None else argv)
    result = compare(overrides=overrides)
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.float_format", "{:.4f}".format):
        print("Tracking-error statistics, ours beside the paper's Table 4 (std):")
        print(result.table())
        print()
        print(result.summary())
        paper = paper_table4()
        print(f"\nThe paper's own headline (DIISMC vs SMC, mean of 12 std improvements): "
              f"{headline(paper.loc['SMC'], paper.loc['DIISMC']):.1f} %")
        for name, ep in result.episodes.items():
            if ep.status != "completed":
                print(f"{name}: {ep.status}: {ep.reason}")


if __name__ == "__main__":
    main()
