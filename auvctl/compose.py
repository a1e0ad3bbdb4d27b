"""Compose configs from the package's YAML tree (``pkg://auvctl.conf``) with Hydra's Compose API."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from auvctl.schema import TARGET_KEY, register_configs, validate

CONFIG_MODULE = "auvctl.conf"


def compose_raw(config_name: str = "simulate", overrides: Sequence[str] = (), return_hydra_config: bool = False) -> Any:
    """The composed DictConfig, types checked, values not yet validated (with Hydra's own
    ``hydra`` node when ``return_hydra_config``); a user's controller is named by its option
    when it sets no name (:func:`name_user_controllers`)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import open_dict

    register_configs()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_module(config_module=CONFIG_MODULE, version_base=None):
        cfg = compose(config_name=config_name, overrides=list(overrides), return_hydra_config=True)
    name_user_controllers(cfg, cfg.hydra.runtime.choices)
    if not return_hydra_config:
        with open_dict(cfg):
            del cfg["hydra"]
    return cfg


def name_user_controllers(cfg: Any, choices: Any) -> None:
    """A user's controller (``_target_``) that sets no ``name`` is named by its option:
    ``controller=my_pid`` (runs/conf/controller/my_pid.yaml) is ``my_pid`` in reports and runs,
    as a built-in's YAML names it. ``choices``: Hydra's runtime choices of this composition."""
    from omegaconf import DictConfig, OmegaConf, open_dict

    for group, option in choices.items():
        base, _, package = str(group).partition("@")
        if base != "controller" or not isinstance(option, str):
            continue
        node = OmegaConf.select(cfg, package or "controller", default=None)
        if isinstance(node, DictConfig) and TARGET_KEY in node and "name" not in node:
            with open_dict(node):
                node["name"] = option.rpartition("/")[2]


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
