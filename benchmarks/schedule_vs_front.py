"""Issue 12's acceptance: does the learned gain schedule beat every constant gain, and where?

For each evaluation scenario (experiment=paper_table4, observed_disturbance, randomized_start)
a front of constant IISMC gains (`auvctl front`, 200 trials, the wide default box, pose_rms vs
chattering, the 10 default eval seeds) is searched once; then every policy given is placed on
the front of each scenario, on the same scenario and seeds (`auvctl front n_trials=0
policy=...`). A policy passes a scenario when no constant-gain trial dominates it and its pose
RMS is at least 30 % below the front's at its own chattering. Prints JSON.

    auvctl train --seeds 3 --json > seeds.json            # every training seed, not the best
    python benchmarks/schedule_vs_front.py --train-json seeds.json [--policy shipped] [--folder F]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

SCENARIOS = ("paper_table4", "observed_disturbance", "randomized_start")
TARGET_PCT = 30.0


def auvctl(folder: Path, *args: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "auvctl", *args, "--json"], cwd=folder, capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise SystemExit(f"auvctl {' '.join(args)} failed: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout)


def place(folder: Path, scenario: str, policy: str, trials: int) -> dict:
    report = auvctl(folder, "front", f"experiment={scenario}", f"front.study=accept_{scenario}",
                    f"n_trials={trials}", f"policy={policy}", "mlflow.log_figures=false")
    front = report["runs"][0]["front"]
    extra = front["references"].get("diismc") or front["references"]["diismc_shipped"]
    return {"pose_rms": extra["pose_rms"], "chattering": extra["chattering"], "dominated_by": extra["dominated_by"],
            "front_pose_rms_at_its_chattering": extra["front_pose_rms_at_its_chattering"],
            "vs_front_pct": extra["vs_front_pct"], "trials": front["trials_now"],
            "passes": (not extra["dominated"]) and (extra["vs_front_pct"] or -1e9) >= TARGET_PCT,
            "pose_rms_transient": extra.get("pose_rms_transient"), "pose_rms_steady": extra.get("pose_rms_steady")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-json", action="append", default=[], help="`auvctl train [--seeds N] --json` output")
    parser.add_argument("--policy", action="append", default=[], help="another policy: shipped, paper_eq26, a path")
    parser.add_argument("--folder", default=None, help="where the fronts' store lives (default: a temporary one)")
    args = parser.parse_args()
    policies = {}
    for path in args.train_json:
        for run in json.loads(Path(path).read_text())["runs"]:
            if run["status"] == "completed":
                policies[f"seed {run['train']['seed']} ({Path(path).name})"] = run["policy_dir"]
    policies.update({name: name for name in args.policy})
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.folder or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        results = {}
        for scenario in SCENARIOS:
            first = True
            for name, policy in policies.items():
                results.setdefault(name, {})[scenario] = place(folder, scenario, policy, 200 if first else 0)
                first = False
    summary = {name: all(r["passes"] for r in by.values()) for name, by in results.items()}
    print(json.dumps({"target_pct_below_front": TARGET_PCT, "scenarios": SCENARIOS, "policies": policies,
                      "results": results, "passes_every_scenario": summary}, indent=1))


if __name__ == "__main__":
    main()
