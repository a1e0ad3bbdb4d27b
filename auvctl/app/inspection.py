"""Hydra's inspection flags, answered from the composition auvctl's checks made: ``--cfg
job|hydra|all`` (with ``--resolve`` and ``--package``) prints it as Hydra's ``--cfg`` does, and
``--info`` the options chosen, the config's sources and the config. No ``hydra.main``: Hydra's
one entry to them reads ``sys.argv``, and composes the job again."""

from __future__ import annotations

from typing import Any

import typer

from auvctl.app.errors import BadInput
from auvctl.options import redact_text

CFG_PARTS = ("job", "hydra", "all")
INFO_PARTS = ("all", "config", "defaults", "searchpath", "plugins")


def _values(flags: list[str]) -> dict[str, str | None]:
    """The flags by their long name, each with its value (None: given bare, as ``--info`` may be)."""
    names = {"-c": "--cfg", "-p": "--package", "-i": "--info"}
    given: dict[str, str | None] = {}
    k = 0
    while k < len(flags):
        flag = names.get(flags[k], flags[k])
        takes_value = flag != "--resolve"
        value = flags[k + 1] if takes_value and k + 1 < len(flags) and not flags[k + 1].startswith("-") else None
        if takes_value and value is None and flag not in ("--info", "--cfg"):  # (those two say what they lack)
            raise BadInput(f"{flags[k]}: needs a value (e.g. {flags[k]} controller)")
        given[flag] = value
        k += 2 if value is not None else 1
    return given


def show(job: Any, flags: list[str]) -> None:
    """Print what the flags ask of ``job`` (a CheckedJob) on stdout, as Hydra would: BadInput
    naming a part Hydra has not, or a package the config lacks. Passwords in URIs are shown as ***."""
    from omegaconf import Container, OmegaConf

    given = _values(flags)
    if "--info" in given and "--cfg" in given:
        raise BadInput("--cfg and --info: only one of them (as Hydra): --cfg prints the config, --info about it")
    if "--info" in given:
        part = given["--info"] or "all"
        if part not in INFO_PARTS:
            raise BadInput(f"--info {part}: must be one of {', '.join(INFO_PARTS)}")
        typer.echo(redact_text(_info(job, part)), nl=False)
        return
    part = given.get("--cfg")
    if part not in CFG_PARTS:
        said = f"--cfg {part}" if part is not None else "--cfg"
        raise BadInput(f"{said}: must be followed by one of {', '.join(CFG_PARTS)}")
    cfg = {"job": job.node, "hydra": _sanitized_hydra(job.hydra), "all": job.whole}[part]
    package = given.get("--package")
    package = None if package in (None, "_global_") else package
    shown = cfg if package is None else OmegaConf.select(cfg, package)
    if shown is None:
        raise BadInput(f"--package {package}: not found in the config (--cfg {part})")
    if not isinstance(shown, Container):
        typer.echo(redact_text(str(shown)))
        return
    shown = OmegaConf.create(OmegaConf.to_container(shown, resolve="--resolve" in given))
    heading = f"# @package {package}\n" if package is not None else ""
    typer.echo(redact_text(heading + OmegaConf.to_yaml(shown)), nl=False)


def _sanitized_hydra(hydra: Any) -> Any:
    """Hydra's node as Hydra's --cfg hydra shows it: without its --help texts."""
    from omegaconf import OmegaConf, open_dict

    node = OmegaConf.create({"hydra": OmegaConf.to_container(hydra, resolve=False)})
    with open_dict(node):
        for key in ("help", "hydra_help"):
            node.hydra.pop(key, None)
    return node


def _info(job: Any, part: str) -> str:
    from omegaconf import OmegaConf

    hydra = job.hydra
    sections = []
    if part in ("all", "searchpath"):
        rows = [f"  {s.provider:<16} {s.schema}://{s.path}" for s in hydra.runtime.config_sources if s.path]
        sections.append("Config search path (provider, path):\n" + "\n".join(rows))
    if part in ("all", "defaults"):
        rows = [f"  {group}: {option}" for group, option in sorted(hydra.runtime.choices.items())
                if not group.startswith(("hydra/", "schema"))]  # (auvctl's schemas: no option to choose)
        sections.append("Defaults (each config group's chosen option):\n" + "\n".join(rows))
    if part in ("all", "plugins"):
        sections.append("Plugins: none run the jobs: auvctl runs each where `executor` says "
                        "(conf/executor/), on the composition shown here")
    if part in ("all", "config"):
        sections.append("Config:\n" + OmegaConf.to_yaml(job.node).rstrip())
    return "\n\n".join(sections) + "\n"
