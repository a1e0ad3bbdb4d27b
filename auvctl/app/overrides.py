"""The command line's override grammar: options merged into Hydra overrides, sweeps expanded
into jobs, the keys auvctl keeps for itself refused."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

from auvctl.app.errors import BadInput
from auvctl.app.session import RUNS_DIR

# Hydra's own flags that auvctl passes through (inspection only: they start no run); with a value.
HYDRA_FLAGS = {"--cfg": True, "-c": True, "--package": True, "-p": True, "--resolve": False, "--info": True,
               "-i": True}
INSPECTION_FLAGS = ("--cfg", "-c", "--info", "-i")
# Set by auvctl, which reads the jobs' results from these folders.
RESERVED_KEYS = ("hydra.mode", "hydra.run.dir", "hydra.sweep.dir", "hydra.sweep.subdir", "hydra.job.chdir")
MAX_SWEEP_JOBS = 10_000  # checking costs ~0.1-0.2 s a job: past this, a search (tune, front) is the tool
SHOW_CHECKS_FROM = 20  # jobs: a sweep this large shows its checking as a bar


def _split(args: list[str]) -> tuple[list[str], list[str]]:
    """Hydra overrides and pass-through flags (e.g. --cfg job), flags last: Hydra refuses overrides after a flag."""
    overrides, flags = [], []
    expect_value = False
    for token in args:
        if expect_value:
            flags.append(token)
            expect_value = False
        elif token.startswith("-"):
            if token not in HYDRA_FLAGS:
                raise BadInput(f"{token}: no such option (see --help); overrides look like key=value")
            flags.append(token)
            expect_value = HYDRA_FLAGS[token]
        else:
            overrides.append(token)
    return overrides, flags


def merge_options(args: list[str], options: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Overrides from the extra arguments plus those the options stand for (``--controller smc`` is
    ``controller=smc``). The same key given both ways with different values is an error."""
    overrides, flags = _split(args)
    given = {}
    for token in overrides:
        key, _, value = token.partition("=")
        given[key.lstrip("+~")] = value
    for key, value in options.items():
        if value is None:
            continue
        value = str(value)
        if key in given and given[key] != value:
            raise BadInput(f"{key} is given twice with different values: as an option ({value!r}) and as an "
                           f"override ({given[key]!r})")
        if key not in given:
            overrides.append(f"{key}={value}")
    return overrides, flags


LOCAL_CONFIGS = RUNS_DIR / "conf"  # configs auvctl writes (auvctl tune's controller=tuned_<study>)


def with_local_configs(overrides: list[str]) -> list[str]:
    """Put runs/conf on Hydra's search path when it exists, so `controller=tuned_<study>` (the
    gains `auvctl tune` found) is an option like the package's own; unless the user sets
    hydra.searchpath themselves."""
    if not LOCAL_CONFIGS.is_dir() or any(o.lstrip("+~").startswith("hydra.searchpath") for o in overrides):
        return overrides
    path = str(LOCAL_CONFIGS.resolve()).replace("\\", "\\\\").replace("'", "\\'")  # quoted for Hydra's grammar
    return [*overrides, f"hydra.searchpath=['file://{path}']"]


# What '+' may add besides a config group option: submitit's job parameters, ray.init's keywords.
OPEN_KEYS = ("executor.submitit.", "executor.ray.")


def expand_sweeps(overrides: list[str], multirun: bool) -> list[list[str]]:
    """Every job's overrides: the cartesian product of the sweep values, spelled as Hydra's basic
    sweeper spells a multirun's jobs (one entry per key, at its first place, holding its last
    value; values in Hydra's form: ``false`` is ``False``), so that a batched sweep reports the
    overrides its Hydra jobs would have. A single run keeps the overrides as typed."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise BadInput(f"invalid override syntax: {str(exc).splitlines()[0]}") from exc
    by_key: dict[str, list[str]] = {}  # (BasicSweeper.split_arguments)
    swept: dict[str, str] = {}  # key -> the sweep override that lists its values
    for override in parsed:
        key = override.get_key_element()
        if not override.key_or_group:
            raise BadInput(f"{override.input_line}: names no key (an override is key=value)")
        if override.key_or_group in RESERVED_KEYS:
            raise BadInput(f"{override.input_line}: {override.key_or_group} is set by auvctl "
                           "(outputs go under runs/, results are read from there)")
        if (override.is_add() and override.key_or_group.split("/")[0] not in _config_groups()
                and not override.key_or_group.startswith(OPEN_KEYS)):
            raise BadInput(f"{override.input_line}: {override.key_or_group} is not a key of the config "
                           "('+' may only add a config group option, e.g. +vehicle@controller.model=paper)")
        if not override.is_sweep_override() and not override.is_delete() and override.value() == {}:
            raise BadInput(f"{override.input_line}: an empty dict changes nothing (Hydra merges a dict into "
                           f"{override.key_or_group}); remove entries with ~{override.key_or_group}.NAME")
        if override.key_or_group == "hydra.output_subdir" and not _inside(override.value()):
            raise BadInput(f"{override.input_line}: hydra.output_subdir must be a relative folder inside the job's "
                           "output folder (no '..', not absolute), or null")
        if override.is_sweep_override():
            if not multirun:
                raise BadInput(f"{override.input_line}: sweep syntax needs --multirun (-m)")
            try:  # (no more than the ceiling's worth: range(0,100000000) would be listed for minutes)
                values = list(itertools.islice(override.sweep_string_iterator(), MAX_SWEEP_JOBS + 1))
            except (HydraException, ValueError) as exc:
                raise BadInput(f"{override.input_line}: only choice (a,b,c) and range() sweeps can be listed "
                               f"({str(exc).splitlines()[0]})") from exc
            by_key[key] = [f"{key}={value}" for value in values]
            swept[key] = override.input_line
        else:
            by_key[key] = [f"{key}={override.get_value_element_as_str()}"]
            swept.pop(key, None)  # a later plain value ends the key's sweep, as in Hydra
    if not multirun:
        return [[override.input_line for override in parsed]]
    choices = list(by_key.values())
    count = math.prod(len(c) for c in choices)
    if count > MAX_SWEEP_JOBS:
        listed_whole = all(len(c) <= MAX_SWEEP_JOBS for c in choices)  # (else a range cut at the ceiling)
        size = f"{count:,} jobs, more than {MAX_SWEEP_JOBS:,}" if listed_whole else f"more than {MAX_SWEEP_JOBS:,} jobs"
        raise BadInput(f"{' '.join(swept.values())}: the sweep would be {size}; sweep fewer values, or search the "
                       "space with auvctl tune or auvctl front")
    return [list(combo) for combo in itertools.product(*choices)] if choices else [[]]


def _inside(value: Any) -> bool:
    """``value`` (hydra.output_subdir) names null or a folder inside the job's output folder."""
    if value is None:
        return True
    path = Path(str(value))
    return not path.is_absolute() and ".." not in path.parts


def _config_groups() -> set[str]:
    """The config groups of the package's tree (and Hydra's own) that '+group=option' may add."""
    from importlib import resources

    root = resources.files("auvctl.conf")
    return {p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("_")} | {"hydra"}
