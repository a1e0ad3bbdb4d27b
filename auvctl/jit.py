"""How auvctl compiles its hot path with numba.

Every function the simulation step calls is ``inline_njit``: numba inlines it into its caller
at the IR level, so one control step compiles into one function. That matters: across a
real call boundary numba keeps the reference-count updates of every array it passes
(including arrays read from a NamedTuple), which cost ~5x the arithmetic of the model
here and serialize parallel members. Compiled code is cached on disk (see ``auvctl.cache``).
"""

from __future__ import annotations

from numba import njit

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM fast-math flags of the step: fused multiply-adds, reassociation, reciprocals (~8 % faster,
measured). Deliberately without ``nnan`` and ``ninf``: the divergence checks rely on
``math.isfinite`` seeing NaN and inf. Results change in the last bits only."""

inline_njit = njit(cache=True, inline="always", fastmath=FASTMATH)
"""Decorator for small kernels of the step: compiled, cached, inlined into their callers."""
