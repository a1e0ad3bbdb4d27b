"""Closed-loop simulation: scenarios, the episode runner, the batched path and ``simulate``."""

from __future__ import annotations

from auvctl.sim.episode import BatchResult, Episode
from auvctl.sim.runner import Scenario, run_batch, run_episode

__all__ = ["BatchResult", "Episode", "Scenario", "run_batch", "run_episode", "simulate", "build"]


def build(*overrides: str, fetch=None):
    """(config, scenario, controller) of the composed ``simulate`` config with Hydra-style overrides;
    ``fetch`` resolves a ``runs:/`` policy (e.g. ``auvctl.tracking.artifact_fetcher(None)``: the
    default store)."""
    from auvctl.compose import compose_config
    from auvctl.control import build_controller

    cfg = compose_config("simulate", overrides)
    scenario = Scenario.from_config(cfg)
    return cfg, scenario, build_controller(cfg.controller, scenario, fetch)


def simulate(*overrides: str, fetch=None) -> Episode:
    """One closed-loop episode of the root config with overrides, e.g. ``simulate("controller=smc", "sim.dt=0.01")``
    (``fetch``: see :func:`build`)."""
    cfg, scenario, controller = build(*overrides, fetch=fetch)
    return run_episode(scenario, controller, seed=cfg.seed)
