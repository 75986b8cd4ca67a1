"""Glove flexion → hand joint targets: sliding-window mean filter, then a scale transform (Hu et al. 2025, §3).

What must hold:
- Input: glove flexion in rad, shape (5, 2), fingers thumb → pinky, joints proximal → distal (the
  ``DataGlove`` contract); larger = more flexed.
- Filter: the mean of the last ``window`` samples per joint (before ``window`` samples exist, the mean of those
  seen). A sample with a NaN or infinity is not used: the previous valid sample is repeated in its place and
  ``rejected`` counts it.
- Scale transform: each hand DOF (Inspire order little, ring, middle, index, thumb bend, thumb rotation) takes a
  weighted sum ``a`` of glove joints (``weights``, shape (6, 10) over the flattened (5, 2) flexion), and maps it
  linearly from the glove range [``glove_open_rad``, ``glove_closed_rad``] onto [``lower``, ``upper``] of the hand:
  ``q = lower + (upper − lower) · clip((a − open) / (closed − open), 0, 1)``. The result is always within the
  limits passed at construction.
- ``update`` returns an internal buffer (overwritten by the next call); its arrays are preallocated. Its
  arithmetic is plain floats on the 10 values, in the order numpy used (the same bits for 0/1 weights).

Default routing: little ← pinky (both joints), ring ← ring, middle ← middle, index ← index (both joints),
thumb bend ← thumb distal joint, thumb rotation ← thumb proximal joint. The default glove ranges are typical
operator flexions (a finger's two joints sum to about 2.8 rad in a fist); calibrate them per operator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import isfinite

import numpy as np
from numpy.typing import ArrayLike

from teleimpedance.runtime.hal import DataGlove, DeviceError
from teleimpedance.runtime.ports import Authority, Mode, Port

from .hand_control import HandTarget
from .hand_pipeline import Mode as ControlMode


def default_weights() -> np.ndarray:
    """(6, 10) routing matrix: row = hand DOF, column = glove joint ``finger * 2 + joint``."""
    w = np.zeros((6, 10))
    for dof, glove_finger in enumerate((4, 3, 2, 1)):  # little←pinky, ring←ring, middle←middle, index←index
        w[dof, 2 * glove_finger] = 1.0
        w[dof, 2 * glove_finger + 1] = 1.0
    w[4, 1] = 1.0  # thumb bend ← thumb distal
    w[5, 0] = 1.0  # thumb rotation ← thumb proximal
    return w


@dataclass(frozen=True)
class GloveMappingParams:
    """Filter length and scale transform; the paper names both steps but gives no numbers (ours documented)."""

    # Samples in the sliding mean: 80 ms at the sim glove's 62.5 Hz (the grasp experiment feeds each new sample
    # once), ~83 ms at a Nova 2's ~60 Hz. A caller that feeds every tick of a faster loop, repeats included,
    # gets a window of `window` ticks instead.
    window: int = 5
    weights: np.ndarray = field(default_factory=default_weights)
    glove_open_rad: tuple[float, ...] = (0.0,) * 6
    glove_closed_rad: tuple[float, ...] = (2.8, 2.8, 2.8, 2.8, 1.0, 0.8)

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError("window must be >= 1")
        if np.asarray(self.weights).shape != (6, 10):
            raise ValueError("weights must have shape (6, 10)")
        span = np.asarray(self.glove_closed_rad, float) - np.asarray(self.glove_open_rad, float)
        if span.shape != (6,) or not (span != 0).all():
            raise ValueError("glove_open_rad and glove_closed_rad need 6 values each and must differ")


class GloveMapper:
    """Stateful filter + scale transform; see the module docstring."""

    def __init__(self, lower: ArrayLike, upper: ArrayLike, params: GloveMappingParams | None = None) -> None:
        self.params = params or GloveMappingParams()
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        if self.lower.shape != (6,) or self.upper.shape != (6,) or not (self.lower < self.upper).all():
            raise ValueError("lower and upper must be (6,) arrays with lower < upper")
        p = self.params
        self._count = 0
        self._slot = 0
        self._mean = np.zeros(10)
        self._weights = np.asarray(p.weights, dtype=float).copy()
        self._open = np.asarray(p.glove_open_rad, dtype=float)
        self._inv_span = 1.0 / (np.asarray(p.glove_closed_rad, dtype=float) - self._open)
        self._range = self.upper - self.lower
        self._a = np.zeros(6)
        self.target = self.lower.copy()
        self.rejected = 0
        # the per-sample arithmetic's plain-float copies (see update)
        self._rows: list[list[float]] = [[0.0] * 10 for _ in range(p.window)]
        self._last_list: list[float] = [0.0] * 10
        self._per_dof = tuple(
            zip(
                # each DOF's nonzero weights (glove joint, weight) in column order: a zero weight adds an exact
                # zero (the sum, its sign after the clips, is the same without it)
                [tuple((k, w) for k, w in enumerate(row) if w != 0.0) for row in self._weights.tolist()],
                self._open.tolist(),
                self._inv_span.tolist(),
                self.lower.tolist(),
                self._range.tolist(),
                self.upper.tolist(),
                strict=True,
            )
        )

    def update(self, flexion: np.ndarray) -> np.ndarray:
        """One glove sample (5, 2) in rad → the 6 hand joint targets in rad (Inspire order).

        Plain float arithmetic on the 10 values (numpy on them costs more than it computes), in numpy's order:
        the window summed row after row in slot order, times 1/count; each target the weighted sum over the
        glove joints in column order, then the scale transform and the clips elementwise."""
        flat = np.asarray(flexion, dtype=float).reshape(10).tolist()
        if all(map(isfinite, flat)):
            self._last_list = flat
        else:
            self.rejected += 1
            if self._count == 0:
                return self.target
        window = len(self._rows)
        self._rows[self._slot] = self._last_list
        self._slot = (self._slot + 1) % window
        if self._count < window:
            self._count += 1
        rows = self._rows[: self._count]
        total = list(rows[0])
        for row in rows[1:]:
            total = [x + y for x, y in zip(total, row, strict=True)]
        scale = 1.0 / self._count
        mean = [x * scale for x in total]
        self._mean[:] = mean
        target = []
        for w, o, inv, lo, rng, hi in self._per_dof:
            a = 0.0
            for k, wk in w:
                a += wk * mean[k]
            a = (a - o) * inv
            a = 0.0 if a < 0.0 else 1.0 if a > 1.0 else a
            q = a * rng + lo
            target.append(lo if q < lo else hi if q > hi else q)
        self.target[:] = target
        return self.target

    @property
    def filtered_flexion(self) -> np.ndarray:
        """The current sliding-window mean, (5, 2) rad."""
        return self._mean.reshape(5, 2)


class GloveOperator:
    """Master-side task: the glove's newest reading → :class:`GloveMapper` → a
    :class:`~teleimpedance.tasks.hand_control.HandTarget` on ``target``, every step.

    What must hold: a glove sample is mapped once (a repeated sample, same ``stamp_ns``, keeps the previous
    target: the mapper's sliding window holds distinct samples, though a 60 Hz glove is read at 200 Hz), but
    the target is written every step, stamped with the sample's time (``source_ns``), so a master sends a
    command every period. A :class:`~teleimpedance.runtime.hal.DeviceError` is reported to the authority; in
    mode ``ERROR`` nothing is read or written (the follower's watchdog then makes the hand safe).
    """

    def __init__(
        self,
        glove: DataGlove,
        mapper: GloveMapper,
        *,
        authority: Authority,
        mode: ControlMode = "adaptive",
        name: str = "glove",
    ) -> None:
        self.name = name
        self.glove = glove
        self.mapper = mapper
        self.authority = authority
        self.mode = mode
        self.errors = 0
        self._stamp: int | None = None
        self._positions: np.ndarray | None = None
        self.target: Port[HandTarget] = Port("hand_target")

    def step(self, now_ns: int, period_s: float) -> None:
        if self.authority.mode == Mode.ERROR:
            return
        try:
            g = self.glove.read()
        except DeviceError as exc:
            self.errors += 1
            self.authority.device_failed(self.glove, str(exc), now_ns)
            return
        if g.stamp_ns != self._stamp or self._positions is None:
            self._stamp = g.stamp_ns
            self._positions = self.mapper.update(g.flexion).copy()
        self.target.write(HandTarget(self._positions, self.mode, source_ns=g.stamp_ns), now_ns)
