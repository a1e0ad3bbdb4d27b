"""Errors auvctl reports to its users."""

from __future__ import annotations

from typing import Any


class ConfigError(ValueError):
    """An invalid configuration value: names the key, the value and the rule it breaks."""

    def __init__(self, key: str, value: Any, rule: str) -> None:
        self.key = key
        self.value = value
        self.rule = rule
        super().__init__(f"{key}={value!r}: {rule}")


class ArtifactError(ValueError):
    """A ``runs:/`` artifact that cannot be fetched: no store there, no such run or file."""
