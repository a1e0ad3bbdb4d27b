"""The value rules' shared parts: a violation's shape, the checks of numbers and vectors, the
machine's memory as a bound, and the walk that validates a config object.

OmegaConf checks types, unknown keys and unknown group options when Hydra composes; value rules
are each schema's ``check()``, which :func:`validate` walks, raising one
:class:`~auvctl.errors.ConfigError` naming the full key, the value and the rule.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from omegaconf import MISSING

from auvctl.errors import ConfigError

Violation = tuple[str, Any, str]  # (field, value, rule)
MISSING_RULE = "must be given: it has no default (the config's YAML option sets it)"

MAX_SEED = 2**32 - 1  # seeds feed numpy's int64 arrays and torch's manual_seed, with room for offsets
RECORDED_SAMPLE_BYTES = 3 * 72 * 8  # a recorded sample: 54 trace and 18 noise floats, ~3 copies on the way to MLflow
TRANSITION_BYTES = (2 * 36 + 6 + 2) * 4  # a replay-buffer row: obs, next obs, action, reward, terminated (float32)


def memory_bytes() -> int:
    """This machine's physical memory."""
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def too_big(needed: float) -> str | None:
    """None if ``needed`` bytes fit in half of this machine's memory, else the rule broken."""
    have = memory_bytes()
    if needed <= 0.5 * have:
        return None
    size = f"{needed / 2**30:,.1f}" if needed < 2**70 else f"{needed / 2**30:.3g}"  # (not 300 digits)
    return f"needs ~{size} GiB, more than half of this machine's {have / 2**30:.0f} GiB"


def vector(value: Any, width: int) -> np.ndarray | None:
    """``value`` as a float vector of ``width`` (a scalar broadcasts), or None if it is not one."""
    try:
        arr = np.asarray(list(value) if not np.isscalar(value) else value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.ndim == 0:
        return np.full(width, float(arr))
    if arr.shape != (width,):
        return None
    return arr


def check_vector(name: str, value: Any, width: int, rule: str, ok) -> Iterator[Violation]:
    """Yield a violation unless ``value`` is a scalar or a ``width``-vector all of whose entries pass ``ok``."""
    arr = vector(value, width)
    if arr is None:
        yield name, value, f"must be a number or a list of {width} numbers"
    elif not np.all(np.isfinite(arr)):  # (inf passes "> 0": the rule broken is finiteness)
        yield name, value, f"must be finite ({rule})"
    elif not np.all(ok(arr)):
        yield name, value, rule


def check_positive(obj: Any, *names: str) -> Iterator[Violation]:
    """Yield a violation for each named scalar field that is not a finite number > 0."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, (int, float)) and not math.isfinite(value):
            yield name, value, "must be finite (> 0)"
        elif not (isinstance(value, (int, float)) and value > 0):
            yield name, value, "must be > 0"


def check_list(name: str, value: Any, width: int, rule: str, ok) -> Iterator[Violation]:
    """Like :func:`check_vector` but a list of exactly ``width`` is required."""
    if np.isscalar(value):
        yield name, value, f"must be a list of {width} numbers"
    else:
        yield from check_vector(name, value, width, rule, ok)


def missing_fields(obj: Any) -> list[str]:
    """The fields of a schema dataclass left MISSING (``???``): built directly, not from a YAML option."""
    return [f.name for f in dataclasses.fields(obj) if isinstance(getattr(obj, f.name), str)
            and getattr(obj, f.name) == MISSING]


def violations(obj: Any, prefix: str = "") -> Iterator[Violation]:
    """Every rule ``obj`` (a schema dataclass, nested ones included) breaks, with full keys; a
    field left MISSING is one (and its object's own rules, which read every field, wait for it)."""
    missing = missing_fields(obj)
    for name in missing:
        yield f"{prefix}{name}", MISSING, MISSING_RULE
    if hasattr(obj, "check") and not missing:
        for name, value, rule in obj.check():  # (name "": a rule on the object as a whole)
            yield f"{prefix}{name}" if name else prefix.rstrip("."), value, rule
    for f in dataclasses.fields(obj):
        child = getattr(obj, f.name)
        if dataclasses.is_dataclass(child):
            yield from violations(child, f"{prefix}{f.name}.")
        elif isinstance(child, dict):
            for key, value in child.items():
                if dataclasses.is_dataclass(value):
                    yield from violations(value, f"{prefix}{f.name}.{key}.")


def validate(obj: Any, prefix: str = "") -> None:
    """Raise :class:`ConfigError` for the first rule ``obj`` breaks."""
    for key, value, rule in violations(obj, prefix):
        raise ConfigError(key, value, rule)
