"""Closed-loop simulation: scenarios, the episode runner, the batched path and ``simulate``."""

from __future__ import annotations

from auvctl.sim.episode import BatchResult, Episode
from auvctl.sim.runner import Scenario, run_batch, run_episode

__all__ = ["BatchResult", "Episode", "Scenario", "run_batch", "run_episode", "simulate", "build"]


def build(*overrides: str):
    """(config, scenario, controller) of the composed ``simulate`` config with Hydra-style overrides."""
    from auvctl.compose import compose_config
    from auvctl.control import build_controller

    cfg = compose_config("simulate", overrides)
    scenario = Scenario.from_config(cfg)
    return cfg, scenario, build_controller(cfg.controller, scenario)


def simulate(*overrides: str) -> Episode:
    """One closed-loop episode of the root config with overrides, e.g. ``simulate("controller=smc", "sim.dt=0.01")``."""
    cfg, scenario, controller = build(*overrides)
    return run_episode(scenario, controller, seed=cfg.seed)
