"""``GloveMapper.update`` in plain floats (issue #15) against the numpy version it replaced (kept here as the
reference) on random glove streams with NaN samples: the same bits with the default (0/1) routing, equal to
1e-12 with random weights (numpy's dot may sum in another order)."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.tasks.glove_mapping import GloveMapper, GloveMappingParams


class ReferenceMapper:
    """The numpy ``GloveMapper.update`` as it was."""

    def __init__(self, lower, upper, p: GloveMappingParams) -> None:
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self._ring, self._count, self._slot = np.zeros((p.window, 10)), 0, 0
        self._last, self._mean, self._a = np.zeros(10), np.zeros(10), np.zeros(6)
        self._weights = np.asarray(p.weights, float)
        self._open = np.asarray(p.glove_open_rad, float)
        self._inv_span = 1.0 / (np.asarray(p.glove_closed_rad, float) - self._open)
        self._range = self.upper - self.lower
        self.target = self.lower.copy()
        self.rejected = 0

    def update(self, flexion):
        flat = np.asarray(flexion, dtype=float).reshape(10)
        if np.isfinite(flat).all():
            self._last[:] = flat
        else:
            self.rejected += 1
            if self._count == 0:
                return self.target
        ring = self._ring
        ring[self._slot] = self._last
        self._slot = (self._slot + 1) % ring.shape[0]
        if self._count < ring.shape[0]:
            self._count += 1
        np.sum(ring[: self._count] if self._count < ring.shape[0] else ring, axis=0, out=self._mean)
        self._mean *= 1.0 / self._count
        a = self._a
        np.dot(self._weights, self._mean, out=a)
        a -= self._open
        a *= self._inv_span
        np.clip(a, 0.0, 1.0, out=a)
        np.multiply(a, self._range, out=self.target)
        self.target += self.lower
        np.clip(self.target, self.lower, self.upper, out=self.target)
        return self.target


def stream(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for k in range(n):
        x = rng.uniform(-0.5, 3.5, (5, 2))
        if rng.random() < 0.05:
            x[rng.integers(5), rng.integers(2)] = rng.choice([np.nan, np.inf, -np.inf])
        out.append(x if k else np.full((5, 2), np.nan) if rng.random() < 0.5 else x)
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("window", [1, 3, 5])
def test_default_routing_gives_the_same_bits_as_numpy(seed, window):
    rng = np.random.default_rng(seed)
    lower, upper = rng.uniform(-0.2, 0.1, 6), rng.uniform(0.5, 1.8, 6)
    p = GloveMappingParams(window=window)
    new, old = GloveMapper(lower, upper, p), ReferenceMapper(lower, upper, p)
    for x in stream(rng, 300):
        assert new.update(x).tobytes() == old.update(x).tobytes()
        assert new.filtered_flexion.tobytes() == old._mean.reshape(5, 2).tobytes()
    assert new.rejected == old.rejected > 0


@pytest.mark.parametrize("seed", range(4))
def test_random_weights_agree_with_numpy_to_1e12(seed):
    rng = np.random.default_rng(100 + seed)
    p = GloveMappingParams(window=4, weights=rng.uniform(-1, 1, (6, 10)), glove_closed_rad=tuple(rng.uniform(1, 3, 6)))
    lower, upper = np.zeros(6), np.full(6, 1.5)
    new, old = GloveMapper(lower, upper, p), ReferenceMapper(lower, upper, p)
    for x in stream(rng, 300):
        np.testing.assert_allclose(new.update(x), old.update(x), rtol=0, atol=1e-12)
