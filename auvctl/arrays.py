"""Shape handling shared by the public array functions: (6,) or (B, 6) in, matching out."""

from __future__ import annotations

import numpy as np


def as_batch(name: str, value: np.ndarray | list, width: int = 6) -> tuple[np.ndarray, bool]:
    """Return ``value`` as a C-contiguous float64 (B, width) array and whether it was a single row.

    Raises ``ValueError`` naming the argument when the shape is neither (width,) nor (B, width).
    """
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == width:
        return arr.reshape(1, width), True
    if arr.ndim == 2 and arr.shape[1] == width:
        return arr, False
    raise ValueError(f"{name} must have shape ({width},) or (B, {width}), got {arr.shape}")


def unbatch(out: np.ndarray, single: bool) -> np.ndarray:
    """Drop the batch axis again when the input was a single row."""
    return out[0] if single else out
