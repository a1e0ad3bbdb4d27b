"""Compose configs from the package's YAML tree (``pkg://auvctl.conf``) with Hydra's Compose API."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from auvctl.schema import register_configs, validate

CONFIG_MODULE = "auvctl.conf"


def compose_raw(config_name: str = "simulate", overrides: Sequence[str] = (), return_hydra_config: bool = False) -> Any:
    """The composed DictConfig, types checked, values not yet validated (with Hydra's own
    ``hydra`` node when ``return_hydra_config``)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_module(config_module=CONFIG_MODULE, version_base=None):
        return compose(config_name=config_name, overrides=list(overrides), return_hydra_config=return_hydra_config)


def compose_config(config_name: str = "simulate", overrides: Sequence[str] = ()) -> Any:
    """The composed config as schema objects, every value rule checked (raises ConfigError)."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_object(compose_raw(config_name, overrides))
    validate(cfg)
    return cfg


def launcher_choice(config_name: str, overrides: Sequence[str] = ()) -> str:
    """The ``hydra/launcher`` option a composition picks: from the overrides, or from a preset
    (``experiment=...``) that overrides it (``basic`` when nothing does)."""
    cfg = compose_raw(config_name, overrides, return_hydra_config=True)
    return str(cfg.hydra.runtime.choices.get("hydra/launcher") or "basic")
