"""The run commands, each declared once: its primary config, its job, the checks it makes
before any run, and what it takes part in (figures, sweeps).

Jobs and checks are named ``"module:function"`` and imported when the command runs, so
``auvctl --help`` loads none of them and torch or optuna load only for the command that
needs them. Adding a command is one entry here, its config ``conf/<name>.yaml`` and a verb
in :mod:`auvctl.app.cli`.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Job = Callable[[Any, Any, list[str]], dict[str, Any]]  # (Session, composed DictConfig, overrides) -> result


def _resolve(ref: str) -> Callable[..., Any]:
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def _controller(cfg: Any) -> dict[str, Any]:
    return {"controller": cfg.controller}


def _controllers(cfg: Any) -> dict[str, Any]:
    return {f"controllers.{name}": node for name, node in cfg.controllers.items()}


def _none(cfg: Any) -> dict[str, Any]:
    return {}


@dataclass(frozen=True)
class Command:
    """One run command. ``controllers`` gives the controller configs its checks build, by their key
    (each with its own model; a DIISMC's policy loaded; a user's ``_target_`` instantiated);
    ``check`` (``"module:function"`` taking the config and its scenario) refuses what the job
    would refuse only later."""

    name: str
    job: str  # "module:function", a Job
    controllers: Callable[[Any], dict[str, Any]] = _controller
    check: str | None = None
    figures: bool = False  # draws figures (in the figure server, forked before numpy loads)
    sweepable: bool = False  # `auvctl sweep --command` takes it
    training: bool = False  # a multirun of it reports the training seeds (sweep.training_seeds)

    def run_job(self, session: Any, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
        return _resolve(self.job)(session, cfg_node, overrides)

    def run_checks(self, cfg: Any, scenario: Any, fetch: Callable[[str], Any] | None = None) -> None:
        if self.check is not None:
            _resolve(self.check)(cfg, scenario, fetch)


COMMANDS: dict[str, Command] = {c.name: c for c in (
    Command("simulate", "auvctl.app.jobs.evaluate:single_controller_job", figures=True, sweepable=True),
    Command("eval", "auvctl.app.jobs.evaluate:single_controller_job", figures=True, sweepable=True,
            check="auvctl.app.jobs.evaluate:check_chunks"),
    Command("compare", "auvctl.app.jobs.evaluate:compare_job", controllers=_controllers, figures=True, sweepable=True),
    Command("train", "auvctl.app.jobs.train:train_job", controllers=_none, check="auvctl.app.jobs.train:check_training",
            training=True),
    Command("tune", "auvctl.app.jobs.tune:tune_job", check="auvctl.app.jobs.tune:check_tuning"),
    Command("front", "auvctl.app.jobs.front:front_job",
            check="auvctl.app.jobs.front:check_front"),  # (and its references)
    Command("robustness", "auvctl.app.jobs.robustness:robustness_job", controllers=_controllers,
            check="auvctl.app.jobs.robustness:check_robustness"),
)}
SWEEP_COMMANDS = tuple(name for name, c in COMMANDS.items() if c.sweepable)


def run_job(session: Any, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    """Run the session's command on a composed config (an :class:`auvctl.app.session.Session`);
    exceptions propagate after the runs are ended."""
    t0 = time.perf_counter()
    result = COMMANDS[session.command].run_job(session, cfg_node, overrides)
    result["wall_time_s"] = time.perf_counter() - t0
    return result
