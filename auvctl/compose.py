"""Compose configs from the package's YAML tree (``pkg://auvctl.conf``) with Hydra's Compose API.

That tree is the one home of the paper's numbers (the schema gives those fields no default):
:func:`option_config` reads one group option as its schema object, :func:`paper_vehicle` is
Table 2's vehicle and :func:`controller_options` the numbers ``SMC.paper``/``IISMC.paper`` take.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from auvctl.vehicle import AUV

from auvctl.config.app import register_configs
from auvctl.config.library import TARGET_KEY
from auvctl.config.rules import validate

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


def compose_job(config_name: str, overrides: Sequence[str] = ()) -> tuple[Any, Any, Any]:
    """One job's one composition: (the DictConfig the job runs, the whole composition with Hydra's
    own node, the schema objects with every value rule checked; raises ConfigError)."""
    from omegaconf import OmegaConf, open_dict

    whole = compose_raw(config_name, overrides, return_hydra_config=True)
    node = copy.deepcopy(whole)
    with open_dict(node):
        del node["hydra"]
    cfg = OmegaConf.to_object(node)
    validate(cfg)
    return node, whole, cfg


def compose_config(config_name: str = "simulate", overrides: Sequence[str] = ()) -> Any:
    """The composed config as schema objects, every value rule checked (raises ConfigError)."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_object(compose_raw(config_name, overrides))
    validate(cfg)
    return cfg


# The root config each group is composed in (its interpolations, e.g. ${compensation}, resolve
# against that root's values): the groups only training has, the rest in simulate.
_ROOT_OF_GROUP = {"env": "train", "trainer": "train"}


@functools.cache
def _option_config(group: str, option: str) -> Any:
    from omegaconf import OmegaConf

    root = _ROOT_OF_GROUP.get(group, "simulate")
    return OmegaConf.to_object(compose_raw(root, [f"{group}={option}"])[group])


def option_config(group: str, option: str = "paper") -> Any:
    """One option of a config group of the package's YAML as its schema object, e.g.
    ``option_config("vehicle")`` (Table 2), ``option_config("controller", "iismc")`` (Table 3),
    ``option_config("trainer", "ddpg")`` (Table 1); a fresh copy each call (composed once a process)."""
    return copy.deepcopy(_option_config(group, option))


def paper_vehicle() -> AUV:
    """The paper's AUV (Table 2), from conf/vehicle/paper.yaml."""
    from auvctl.config.library import build_vehicle

    return build_vehicle(option_config("vehicle", "paper"))


# Controller config fields that are not numbers of the law: what it is, whose model it computes
# with, its policy, and what it is told of tau_d (the caller's choice, passed with the disturbance).
_NOT_LAW_OPTIONS = ("name", "model", "policy", "compensation")


def controller_options(option: str) -> dict[str, Any]:
    """The keyword arguments of a law's class from ``conf/controller/<option>.yaml``: its gains,
    boundary layer, switching and observer time constants (``IISMC(model, dt, **controller_options("iismc"))``)."""
    import dataclasses

    cfg = option_config("controller", option)
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name not in _NOT_LAW_OPTIONS}
