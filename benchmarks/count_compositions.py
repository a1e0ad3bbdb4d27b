"""How many times each command composes its config (issue 27.3: "one composition per job").

Every composition, the Compose API's and hydra.main's alike, goes through Hydra's config
loader; this counts its calls while the command runs in this process (Typer's CliRunner) in a
fresh folder (one for all), and its jobs. A multirun's launcher composes each job again in the worker (Hydra's
run_job), counted here for the basic launcher, which runs the jobs in this process.

    python benchmarks/count_compositions.py            # this checkout
    PYTHONPATH=<another checkout> python benchmarks/count_compositions.py   # another commit's

(The loader is Hydra's internal class: measuring it is all this script does with it.)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

QUICK = ["sim.duration=0.2", "mlflow.log_figures=false"]
COMMANDS = {
    "simulate": ["simulate", *QUICK],
    "eval": ["eval", "eval.seeds=2", *QUICK],
    "compare": ["compare", "eval.seeds=1", *QUICK],
    "tune (2 trials)": ["tune", "--trials", "2", "eval.seeds=1", *QUICK],
    "train (2 episodes)": ["train", "trainer.episodes=2", "trainer.warmup_steps=10", "trainer.eval_seeds=1",
                           "sim.duration=0.5", "mlflow.log_figures=false"],
    "eval -m, 2 jobs (Hydra's basic launcher)": ["eval", "-m", "controller=smc,iismc", "eval.seeds=1", *QUICK],
}


def count(args: list[str]) -> tuple[int, int]:
    """(compositions, exit code) of one command, in the working folder."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from typer.testing import CliRunner

    from auvctl.app.cli import app

    calls = [0]
    real = ConfigLoaderImpl.load_configuration

    def counted(self, *a, **k):
        calls[0] += 1
        return real(self, *a, **k)

    ConfigLoaderImpl.load_configuration = counted
    try:
        result = CliRunner().invoke(app, args, catch_exceptions=False)
    finally:
        ConfigLoaderImpl.load_configuration = real
    return calls[0], result.exit_code


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args()
    os.environ["AUVCTL_TRACKING_PROCESS"] = "0"  # (the store's calls in this process: nothing forked)
    import auvctl

    print(f"auvctl from {os.path.dirname(auvctl.__file__)}", file=sys.stderr)
    print("| command | compositions | exit |\n| --- | --- | --- |")
    with tempfile.TemporaryDirectory() as folder:  # (one store for all: MLflow keeps its engine per URI)
        os.chdir(folder)
        for name, args in COMMANDS.items():
            n, code = count(args)
            print(f"| `{name}` | {n} | {code} |", flush=True)


if __name__ == "__main__":
    main()
