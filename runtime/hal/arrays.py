"""Small checks shared by every device kind: shapes, finiteness, clamping with a flag.

Each function is cheap enough for a 1 kHz loop (a few numpy calls on arrays of at most 36 values).
"""
from __future__ import annotations

import math

import numpy as np

from . import flags as F


class BadValue(ValueError):
    """A command field had the wrong shape or a non-finite value."""


def vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a float64 array of shape ``(n,)``; :class:`BadValue` if shape or finiteness is wrong."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise BadValue(f"{name} must have shape ({n},), got {arr.shape}")
    values = arr.tolist()
    if not all(map(math.isfinite, values)):  # a Python loop beats three numpy calls on 6 values
        raise BadValue(f"{name} contains NaN or infinity: {values}")
    return arr


class Bounds:
    """Per-element ``[lo, hi]`` of a fixed-size vector, with a fast path for the common in-range case.

    ``clip(value, name)`` validates shape and finiteness and clamps; a value already inside the bounds is
    returned as is (as float64) after one pass of Python comparisons, which on the 6-element vectors of a hand
    costs about a microsecond, against several for the equivalent numpy calls.
    """

    __slots__ = ("n", "lo", "hi", "_lo", "_hi")

    def __init__(self, lo, hi, n: int) -> None:
        self.n = n
        self.lo = np.broadcast_to(np.asarray(lo, dtype=np.float64), (n,)).copy()
        self.hi = np.broadcast_to(np.asarray(hi, dtype=np.float64), (n,)).copy()
        self._lo, self._hi = self.lo.tolist(), self.hi.tolist()

    def contains(self, values: list[float]) -> bool:
        """All of ``values`` within the bounds (False for NaN)."""
        return all(lo <= v <= hi for v, lo, hi in zip(values, self._lo, self._hi))

    def clip(self, value, name: str) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (self.n,):
            raise BadValue(f"{name} must have shape ({self.n},), got {arr.shape}")
        values = arr.tolist()
        if self.contains(values):
            return arr
        if not all(map(math.isfinite, values)):
            raise BadValue(f"{name} contains NaN or infinity: {values}")
        return np.minimum(np.maximum(arr, self.lo), self.hi)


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


def sanitize_reading(value: np.ndarray, last_valid: np.ndarray, bounds: "Bounds | None") -> tuple[np.ndarray, int]:
    """Repair a sensor reading: non-finite entries take the last valid value, the rest are clamped.

    Returns the (repaired) array and the flags (:data:`~flags.NONFINITE`, :data:`~flags.CLAMPED`) that apply.
    ``bounds`` may be ``None`` for an unbounded quantity (only finiteness is checked). The common case, a
    clean reading, costs one pass of Python comparisons and returns ``value`` itself (as float64).
    """
    out = np.asarray(value, dtype=np.float64)
    values = out.tolist()
    if bounds is None:
        if all(map(math.isfinite, values)):
            return out, 0
    elif bounds.contains(values):  # also False for NaN
        return out, 0
    out = out.copy()
    flag = 0
    bad = ~np.isfinite(out)
    if bad.any():
        out[bad] = last_valid[bad]
        flag |= F.NONFINITE
    if bounds is not None:
        clipped = np.clip(out, bounds.lo, bounds.hi)
        if not np.array_equal(clipped, out):
            flag |= F.CLAMPED
        out = clipped
    return out, flag
