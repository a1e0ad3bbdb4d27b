"""Install a trained policy as the shipped one: ``python -m auvctl.policies REPORT.json``.

REPORT.json is what ``auvctl train --json`` printed; the policy, the run's resolved config
and the run summary are copied into ``auvctl/policies/diismc/`` (``make policy`` does all).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from auvctl.control.diismc import GainPolicy, shipped_policy_path


def main(report_path: str) -> None:
    report = json.loads(Path(report_path).read_text())
    (run,) = report["runs"]
    if run["status"] != "completed":
        raise SystemExit(f"the training run {run.get('run_id')} did not complete: {run.get('reason')}")
    source = Path(run["policy_dir"])
    GainPolicy.load(source)  # refuses anything unusable before it replaces the shipped one
    target = shipped_policy_path().parent
    target.mkdir(parents=True, exist_ok=True)
    shutil.copy2(source / "policy.npz", target / "policy.npz")
    shutil.copy2(source / "policy.json", target / "policy.json")
    shutil.copy2(Path(run["output_dir"]) / ".hydra" / "config.yaml", target / "config.yaml")
    summary = {**run["train"], "command": " ".join(["auvctl train", *run["overrides"]]),
               "policy_source": run["policy"]}
    (target / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"installed {source} as {target}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(sys.argv[1])
