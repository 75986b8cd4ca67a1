"""Small checks shared by every device kind: shapes, finiteness, clamping with a flag.

Each function is cheap enough for a 1 kHz loop (a few numpy calls on arrays of at most 36 values).
"""
from __future__ import annotations

import numpy as np

from . import flags as F


class BadValue(ValueError):
    """A command field had the wrong shape or a non-finite value."""


def vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a float64 array of shape ``(n,)``; :class:`BadValue` if shape or finiteness is wrong."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise BadValue(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise BadValue(f"{name} contains NaN or infinity: {arr.tolist()}")
    return arr


def clamp(x: np.ndarray, lo, hi) -> np.ndarray:
    """``np.clip`` for finite inputs, about twice as fast on the small arrays of a control loop."""
    return np.minimum(np.maximum(x, lo), hi)


def finite_array(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Like :func:`vector` for any fixed shape."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise BadValue(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise BadValue(f"{name} contains NaN or infinity")
    return arr


def sanitize_reading(value: np.ndarray, last_valid: np.ndarray, lo, hi) -> tuple[np.ndarray, int]:
    """Repair a sensor reading: non-finite entries take the last valid value, the rest are clamped.

    Returns the (repaired) array and the flags (:data:`~flags.NONFINITE`, :data:`~flags.CLAMPED`) that apply.
    ``lo``/``hi`` may be ``None`` for an unbounded quantity (only finiteness is checked). The common case, a
    clean reading, costs two comparisons and returns ``value`` itself (as float64) without copying.
    """
    out = np.asarray(value, dtype=np.float64)
    if lo is None:
        if np.isfinite(out).all():
            return out, 0
    elif (out >= lo).all() and (out <= hi).all():  # also False for NaN
        return out, 0
    out = out.copy()
    flag = 0
    bad = ~np.isfinite(out)
    if bad.any():
        out[bad] = last_valid[bad]
        flag |= F.NONFINITE
    if lo is not None:
        clipped = np.clip(out, lo, hi)
        if not np.array_equal(clipped, out):
            flag |= F.CLAMPED
        out = clipped
    return out, flag
