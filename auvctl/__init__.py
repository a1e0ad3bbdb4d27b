"""auvctl: experiment runner for AUV trajectory-tracking control (Zhang et al. 2026 and beyond).

Heavy modules (numba kernels, pandas, hydra) load on first use, so ``import auvctl`` is cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from auvctl import cache as _cache

_cache.configure()  # before any kernel module is imported

__version__ = "0.1.0"
__all__ = ["simulate", "__version__"]

if TYPE_CHECKING:
    from auvctl.sim import simulate


def __getattr__(name: str) -> Any:
    if name == "simulate":
        from auvctl.sim import simulate

        return simulate
    raise AttributeError(f"module 'auvctl' has no attribute {name!r}")
