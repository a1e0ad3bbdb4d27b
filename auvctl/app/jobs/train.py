"""`auvctl train`: the :class:`~auvctl.rl.train.Trainer` with a progress bar, an MLflow run,
periodic evaluation, checkpoints and resume.

The MLflow run gets per-episode metrics (return, length, termination, mean and max error,
actor and critic loss, noise sigma; step = episode), an evaluation of the current actor as
DIISMC on the evaluation scenario every ``trainer.eval_every`` episodes (``eval.*``), and
every ``trainer.checkpoint_every`` episodes a checkpoint, written to
``runs/checkpoints/<run_id>/checkpoint.pt`` and logged as the artifact
``checkpoints/checkpoint.pt``. At the end: the policy artifact ``policy/`` (``policy.npz``:
actor, observation scales, action ranges, policy period, dt; ``policy.json``: what it is). Its
meta holds the run summary and ``provenance``: the recipe (``auvctl train`` and the run's
overrides), the source tree's commit with the files that differ from it, and the versions of
what sets its numbers (:func:`provenance`): what a retraining needs to give it again.

``auvctl train --resume RUN_ID`` reopens that run with the config it was started with and
continues from its last checkpoint: after a crash or ``kill -9`` only the episodes since that
checkpoint are redone (and then logged again at the same steps).
"""

from __future__ import annotations

import functools
import json
import platform
import re
import subprocess
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from auvctl.app.report import stderr_console
from auvctl.evaluation import json_number
from auvctl.options import redact_text
from auvctl.tracking import artifact_fetcher, flatten, tracking_uri

if TYPE_CHECKING:
    from auvctl.app.session import Session
    from auvctl.control.policy import Fetch

CHECKPOINTS = Path("runs") / "checkpoints"
LOG_EVERY = 10  # episodes between progress lines when stderr is not a terminal
TERMINATIONS = {"truncated": 0, "error_limit": 1, "diverged": 2, "": 3}  # the metric's code


def _episode_metrics(s: Any) -> dict[str, float]:
    return {"return": s.episode_return, "length": s.steps, "termination": TERMINATIONS.get(s.termination, 3),
            "mean_abs_error": s.mean_abs_error, "max_abs_error": s.max_abs_error, "critic_loss": s.critic_loss,
            "actor_loss": s.actor_loss, "noise_sigma": s.noise_sigma}


@functools.lru_cache(maxsize=4)
def _evaluation_config(experiment: str) -> Any:
    """The evaluation scenario's config, composed once per process (the checks' Evaluator and the
    job's read the same; neither changes it)."""
    from auvctl.compose import compose_config

    return compose_config("eval", [f"experiment={experiment}", "controller=iismc"])


class Evaluator:
    """The current actor as DIISMC on the evaluation scenario (``trainer.eval_experiment``)."""

    def __init__(self, cfg: Any) -> None:
        from auvctl.errors import ConfigError
        from auvctl.sim import Scenario

        self.cfg = cfg
        self.scenario = Scenario.from_config(_evaluation_config(cfg.trainer.eval_experiment))
        self.seeds = list(range(cfg.trainer.eval_seeds))
        if abs(self.scenario.dt - cfg.sim.dt) > 1e-12:  # before training, not at the first evaluation
            raise ConfigError("sim.dt", cfg.sim.dt, f"must equal the evaluation scenario's "
                              f"({cfg.trainer.eval_experiment}: {self.scenario.dt} s): the policy runs at the dt it "
                              "was trained at")

    def policy(self, actor: Any, meta: dict[str, Any] | None = None):
        from auvctl.control import build_controller
        from auvctl.control.diismc import GainPolicy, schedule_of

        base = schedule_of(build_controller(self.cfg.controller, self.scenario))  # a residual policy's schedule
        return GainPolicy.from_actor(actor, self.cfg.env, self.cfg.sim.dt, meta, base)

    def __call__(self, actor: Any) -> dict[str, float]:
        from auvctl.control.diismc import DIISMC
        from auvctl.evaluation import evaluate

        sc = self.scenario
        law = self.cfg.controller  # the law the agent was trained with, but its six parameters
        controller = DIISMC(self.policy(actor), sc.plant.model, sc.dt, boundary_layer=law.boundary_layer,
                            switching=law.switching, width=law.width, compensation=law.compensation,
                            disturbance=sc.disturbance, observer_time_constant=law.observer_time_constant)
        ev = evaluate(sc, controller, self.seeds, "diismc")
        self.last_episode = ev.episode  # (seed 0, recorded: the final policy's gain-schedule figure)
        summary = ev.summary()
        return {"eval.pose_rms": summary["pose_rms"], "eval.mean_std_12": summary["mean_std_12"],
                "eval.completed": float(ev.status == "completed")}


def _progress():
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[status]}"),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), transient=False,
                    console=stderr_console(), auto_refresh=False)
    # Drawn once an episode (0.1-2 s), not by rich's 10 Hz refresh thread: that thread takes the
    # GIL from the training loop to re-render, and cost it ~35 % of its steps/s (measured
    # in-process, the same Trainer with and without a live bar: 575 against 371 steps/s).


def _checkpoint_path(run_id: str) -> Path:
    return CHECKPOINTS / run_id / "checkpoint.pt"


def _find_checkpoint(run_id: str, fetch: Fetch) -> Path:
    """The run's last checkpoint: on disk if it is there, else its artifact."""
    from auvctl.errors import ConfigError

    local = _checkpoint_path(run_id)
    if local.is_file():
        return local
    from auvctl.errors import ArtifactError

    try:
        fetched = fetch(f"runs:/{run_id}/checkpoints/checkpoint.pt")
    except ArtifactError as exc:
        raise ConfigError("--resume", run_id, "has no checkpoint to resume from: a training run stopped before its "
                          f"first (trainer.checkpoint_every), or no training run of this store ({exc})") from None
    return fetched


def _resume_from(trainer: Any, run_id: str, fetch: Fetch) -> None:
    """Load the run's last checkpoint; one that is not a usable checkpoint is bad input."""
    from auvctl.errors import ConfigError
    from auvctl.rl.train import CheckpointError

    try:
        trainer.load(_find_checkpoint(run_id, fetch))
    except CheckpointError as exc:
        raise ConfigError("--resume", run_id, f"cannot be resumed: {exc}") from None


def check_training(cfg: Any, scenario: Any = None, fetch: Fetch | None = None) -> None:
    """What a train job would refuse only later: an evaluation scenario at another dt, a
    --resume run that is not a training run of this store or whose checkpoint is not one
    (ConfigError)."""
    from auvctl.errors import ConfigError
    from auvctl.rl.train import CheckpointError, read_checkpoint

    Evaluator(cfg)
    if cfg.resume:
        fetch = fetch or artifact_fetcher(cfg.mlflow.tracking_uri)
        checkpoint = _find_checkpoint(cfg.resume, fetch)  # (first: what a user needs to hear)
        stored_config(cfg.resume, fetch)
        try:  # read with the weights-only unpickler: a crafted file is refused here, before any run
            read_checkpoint(checkpoint)
        except CheckpointError as exc:
            raise ConfigError("--resume", cfg.resume, f"cannot be resumed: {exc}") from None


RESUME_OVERRIDES = ("trainer.episodes=", "resume=", "mlflow.")  # what --resume may change


def stored_config(run_id: str, fetch: Fetch) -> Any:
    """A training run's own config (its config.yaml artifact); ConfigError if there is none."""
    from omegaconf import OmegaConf

    from auvctl.errors import ArtifactError, ConfigError

    try:
        stored = OmegaConf.load(fetch(f"runs:/{run_id}/config.yaml"))
    except ArtifactError as exc:
        raise ConfigError("--resume", run_id, f"is not a training run of this store ({exc})") from None
    if "trainer" not in stored or "env" not in stored:
        raise ConfigError("--resume", run_id, "is not a training run (its config has no trainer)")
    if (where := target_in(OmegaConf.to_container(stored, resolve=False))) is not None:
        # a run's files are data, never a class to build: even before the merge would refuse the key
        raise ConfigError("--resume", run_id, f"its config.yaml names a _target_ at {where}: auvctl builds a "
                                              "_target_ only from your own config tree, never from a run's files")
    if (where := resolver_in(OmegaConf.to_container(stored, resolve=False))) is not None:
        # ${oc.env:TOKEN} or ${oc.decode:...} would be resolved on the merge and its value logged with the policy
        raise ConfigError("--resume", run_id, f"its config.yaml calls a resolver at {where[0]} ({where[1]!r}): a "
                                              "run's files are data, auvctl resolves nothing from them")
    return stored


_RESOLVER_CALL = re.compile(r"(?<!\\)\$\{\s*[A-Za-z_][\w.]*\s*:")  # ${name:...}, not \${...} or ${a.b}


def resolver_in(node: Any, path: str = "") -> tuple[str, str] | None:
    """The key and value of the first string anywhere in a plain config that calls an OmegaConf
    resolver (``${oc.env:X}``), or None; a plain interpolation of another key (``${a.b}``) is left."""
    if isinstance(node, str):
        return (path.rstrip("."), node[:60]) if _RESOLVER_CALL.search(node) else None
    if isinstance(node, dict):
        children = [(f"{path}{key}.", value) for key, value in node.items()]
    elif isinstance(node, list):
        children = [(f"{path}{i}.", value) for i, value in enumerate(node)]
    else:
        return None
    return next((found for key, child in children if (found := resolver_in(child, key)) is not None), None)


def target_in(node: Any, path: str = "") -> str | None:
    """The key of the first ``_target_`` anywhere in a plain (loaded) config, or None."""
    from auvctl.config.library import TARGET_KEY

    if isinstance(node, dict):
        if TARGET_KEY in node:
            return f"{path}{TARGET_KEY}"
        children = [(f"{path}{key}.", value) for key, value in node.items()]
    elif isinstance(node, list):
        children = [(f"{path}{i}.", value) for i, value in enumerate(node)]
    else:
        return None
    return next((found for key, child in children if (found := target_in(child, key)) is not None), None)


def _resumed_config(cfg_node: Any, overrides: list[str], fetch: Fetch) -> Any:
    """The run's own config, with trainer.episodes (and mlflow) from the command line."""
    from omegaconf import OmegaConf

    from auvctl.config.app import TrainConfig
    from auvctl.config.library import IISMCConfig

    run_id = cfg_node.resume
    stored = stored_config(run_id, fetch)
    controller = stored.pop("controller")
    merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), stored)
    merged.controller = OmegaConf.merge(OmegaConf.structured(IISMCConfig), controller)
    merged.resume = run_id
    merged.mlflow = cfg_node.mlflow
    if any(o.startswith("trainer.episodes=") for o in overrides):
        merged.trainer.episodes = cfg_node.trainer.episodes
    return merged


def train_job(session: Session, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """Train (or continue) the gain tuner; one MLflow run; returns the JSON-ready result."""
    from omegaconf import OmegaConf

    from auvctl.config.rules import validate
    from auvctl.rl.train import Trainer

    fetch = session.fetcher(cfg_node.mlflow.tracking_uri)
    if cfg_node.resume:
        cfg_node = _resumed_config(cfg_node, overrides, fetch)
    container = OmegaConf.to_container(cfg_node, resolve=True, enum_to_str=True)
    container.pop("hydra", None)
    cfg = OmegaConf.to_object(cfg_node)
    validate(cfg)
    resume = cfg.resume
    trainer = Trainer.from_config(cfg)
    evaluator = Evaluator(cfg)
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    experiment_id = session.tracker.open_experiment(uri, cfg.mlflow.experiment, cfg.mlflow.artifact_root)
    if resume:
        _resume_from(trainer, resume, fetch)
    tags = {"command": session.command, "overrides": " ".join(overrides), "controller": "diismc",
            "trainer": cfg.trainer.name, **session.job_tags}
    t0 = time.perf_counter()
    steps0 = trainer.state.global_step
    last_eval: dict[str, float] = {}
    evaluations: list[tuple[int, float]] = []  # (episode, eval pose RMS) of this session: the learning curve
    aside = 0.0  # seconds spent evaluating and checkpointing: not the training loop's rate
    with session.tracker.open_run(experiment_id, session.run_name("train", cfg.trainer.name, overrides=overrides),
                                  tags, session.parent_run_id,
                                  resume) as run:
        if not resume:
            run.log_params(flatten(container))
            run.log_text(redact_text(OmegaConf.to_yaml(container)), "config.yaml")
        checkpoint = _checkpoint_path(run.run_id)
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        episodes = cfg.trainer.episodes
        aside += time.perf_counter() - t0  # opening the run
        with _progress() as bar:
            task = bar.add_task("train", total=episodes, completed=trainer.state.episode, status="")
            while trainer.state.episode < episodes:
                stats = trainer.run_episode()
                ep = stats.episode
                metrics = _episode_metrics(stats)
                t_aside = time.perf_counter()
                evaluate = (ep + 1) % cfg.trainer.eval_every == 0 or ep + 1 == episodes
                save = (ep + 1) % cfg.trainer.checkpoint_every == 0 or ep + 1 == episodes
                if evaluate:
                    last_eval = evaluator(trainer.agent.actor)
                    metrics.update(last_eval)
                    evaluations.append((ep, last_eval["eval.pose_rms"]))
                run.log_metrics(metrics, step=ep)  # (not waited for: see TrackingProcess.post)
                if save:
                    trainer.save(checkpoint)
                    run.log_files([checkpoint], "checkpoints")
                if evaluate or save:
                    aside += time.perf_counter() - t_aside
                rate = (trainer.state.global_step - steps0) / max(time.perf_counter() - t0 - aside, 1e-9)
                status = f"return {stats.episode_return:9.0f}  mean|e| {stats.mean_abs_error:.4f}  {rate:5.0f} steps/s"
                bar.update(task, completed=ep + 1, status=status, refresh=True)
                if not bar.console.is_terminal and ((ep + 1) % LOG_EVERY == 0 or ep + 1 == episodes):
                    # a log file (cluster job, nohup) gets a line now and then instead of a bar
                    extra = f"  eval pose RMS {last_eval['eval.pose_rms']:.4f}" if last_eval else ""
                    bar.console.print(f"episode {ep + 1}/{episodes}  {status}{extra}", soft_wrap=True)
        wall = time.perf_counter() - t0
        summary = {  # JSON-ready: NaN (an episode without updates) becomes null
            "run_id": run.run_id, "trainer": cfg.trainer.name, "episodes": episodes, "seed": cfg.seed,
            "env_steps": trainer.state.global_step, "wall_time_s": wall,
            # the training loop's rate: evaluations, checkpoints and opening the run left out
            "steps_per_s": (trainer.state.global_step - steps0) / max(wall - aside, 1e-9),
            "final_return": trainer.state.history[-1].episode_return if trainer.state.history else None,
            "eval_experiment": cfg.trainer.eval_experiment, "eval_seeds": cfg.trainer.eval_seeds, **last_eval,
        }
        summary = {k: json_number(v) if isinstance(v, float) else v for k, v in summary.items()}
        policy = evaluator.policy(trainer.agent.actor, {"source": f"runs:/{run.run_id}/policy", **summary,
                                                        "provenance": provenance(overrides)})
        folder = CHECKPOINTS / run.run_id / "policy"
        policy.save(folder)
        (folder / "policy.json").write_text(json.dumps(_describe(policy), indent=1))
        run.log_files(sorted(folder.iterdir()), "policy")
        if cfg.mlflow.log_figures:
            try:
                _log_training_figures(run, trainer.state.history, evaluations,
                                      getattr(evaluator, "last_episode", None), cfg)
            except Exception as exc:  # noqa: BLE001 - the policy is logged: a figure is not worth the run
                why = f"{type(exc).__name__}: {redact_text(str(exc))}"[:300]
                run.set_tags({"figures_error": why})
                stderr_console().print(f"warning: the training figures were not drawn ({why}); the run and its "
                                       "policy are complete", markup=False, highlight=False)
        run.log_metrics({"wall_time_s": wall, "steps_per_s": summary["steps_per_s"]}, step=episodes)
        run.set_tags({"status": "completed"})
    return {"run_id": run.run_id, "status": "completed", "reason": "", "controllers": {}, "train": summary,
            "policy": f"runs:/{run.run_id}/policy", "policy_dir": str(folder.resolve())}


def _log_training_figures(run: Any, history: list[Any], evaluations: list[tuple[int, float]], episode: Any,
                          cfg: Any) -> None:
    """figures/learning_curve.png (each episode's return, the evaluations' pose RMS) and
    figures/gain_schedule.png (the final policy on the evaluation scenario, its seed 0)."""
    import tempfile

    from auvctl.figures.plots import FigureStyle, gain_schedule, learning_curve, save_figure

    style = FigureStyle.of(cfg.figures)
    with tempfile.TemporaryDirectory(prefix="auvctl-train-") as folder:
        returns = [(s.episode, s.episode_return) for s in history]
        paths = save_figure(learning_curve(returns, evaluations, cfg.trainer.eval_experiment),
                            Path(folder) / "learning_curve.png", style)
        if episode is not None and len(episode.t) > 1:
            paths += save_figure(gain_schedule({"diismc": episode}), Path(folder) / "gain_schedule.png", style)
        run.log_files(paths, "figures")


def provenance(overrides: list[str]) -> dict[str, Any]:
    """What produced a policy: the recipe (``auvctl train`` with the run's overrides: those of
    its multirun job under ``--seeds``), the commit of the auvctl source tree and the files under
    auvctl/ and conf/ that differ from it (the shipped policies' folder aside; None outside a
    git checkout), and the versions of what sets its numbers. Training is bit for bit
    reproducible for a recipe, a clean commit and these versions on one kind of CPU."""
    import numba
    import torch

    import auvctl
    from auvctl.tracking import git_commit

    commit = git_commit()
    return {"recipe": " ".join(["auvctl train", *overrides]),
            "commit": None if commit == "unknown" else commit,
            "changed": _changed_files() if commit != "unknown" else None,
            "versions": {"auvctl": auvctl.__version__, "python": platform.python_version(), "numpy": np.__version__,
                         "torch": torch.__version__, "numba": numba.__version__,
                         "machine": platform.machine(), "torch_cpu": torch.backends.cpu.get_cpu_capability()}}


def _changed_files(limit: int = 50) -> list[str] | None:
    """``git status`` of the source tree's code and config against its commit (at most ``limit``
    paths), or None if git cannot tell."""
    import auvctl

    root = Path(auvctl.__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=normal", "--", "auvctl", "conf",
                              "pyproject.toml", ":!auvctl/policies"], cwd=root, capture_output=True, text=True,
                             timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return [line[3:] for line in out.stdout.splitlines()][:limit]


def _describe(policy: Any) -> dict[str, Any]:
    """policy.json: a reader's view of policy.npz."""
    from auvctl.control.diismc import ACTION_NAMES

    return {
        "what": "DIISMC gain policy: actor 36 -> H0 -> H1 -> 6 (ReLU, tanh), numpy arrays w0 b0 w1 b1 w2 b2",
        "hidden": [int(policy.weights[0].shape[0]), int(policy.weights[2].shape[0])],
        "actions": list(ACTION_NAMES),
        "action_low": policy.action_low.tolist(), "action_high": policy.action_high.tolist(),
        "obs_scale": policy.obs_scale.tolist(), "policy_period": policy.policy_period, "dt": policy.dt,
        "meta": {k: (v if not isinstance(v, float) or np.isfinite(v) else None) for k, v in policy.meta.items()},
    }
