"""The scripted operator's curves in plain floats (issue #15) give the very bits of the numpy version they
replaced (kept here as the reference), over random seeds, trials, profiles and times, release included."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.hal_sim.operator import GraspProfile, ScriptedOperator, min_jerk, min_jerk_scalar


def reference_flexion(op: ScriptedOperator, t: float) -> np.ndarray:
    """``ScriptedOperator.flexion`` as it was (numpy on the five fingers)."""
    q = op.parameters
    frac = np.repeat(min_jerk((t - q.onset_s) / q.close_s)[:, None], 2, axis=1)
    frac[0, 0] = reference_opposition(op, t)
    return q.flexion_rad * frac * reference_opened(op, t)


def reference_abduction(op: ScriptedOperator, t: float) -> np.ndarray:
    out = np.zeros(5)
    out[0] = op.parameters.thumb_abduction_rad * reference_opposition(op, t) * float(reference_opened(op, t))
    return out


def reference_opened(op: ScriptedOperator, t: float):
    release = op.profile.release_s
    if release is None or t <= release:
        return 1.0
    return 1.0 - min_jerk((t - release) / op.parameters.close_s)


def reference_opposition(op: ScriptedOperator, t: float) -> float:
    lead = op.profile.thumb_lead_s
    start = op.parameters.onset_s[0] - lead
    return float(min_jerk((t - start) / lead)) if lead > 0 else float(t >= start)


@pytest.mark.parametrize("seed", range(8))
def test_flexion_and_abduction_are_bit_identical_to_the_numpy_version(seed):
    rng = np.random.default_rng(1000 + seed)
    profile = GraspProfile(
        onset_s=float(rng.uniform(0, 1)),
        close_s=float(rng.uniform(0.1, 2)),
        thumb_lead_s=float(rng.choice([0.0, rng.uniform(0, 0.6)])),
        release_s=None if seed % 2 else float(rng.uniform(1, 3)),
        flexion_rad=rng.uniform(0, 1.5, (5, 2)),
    )
    op = ScriptedOperator(profile, seed=seed, trial=int(rng.integers(0, 100)))
    for t in np.concatenate([rng.uniform(-0.5, 5.0, 400), [0.0, profile.onset_s, 10.0]]).tolist():
        new, old = op.flexion(t), reference_flexion(op, t)
        assert new.shape == (5, 2) and new.dtype == np.float64
        assert new.tobytes() == old.tobytes(), t  # the same bits, signed zeros included
        assert op.abduction(t).tobytes() == reference_abduction(op, t).tobytes(), t


def test_min_jerk_scalar_matches_min_jerk_bit_for_bit():
    s = np.concatenate([np.random.default_rng(3).uniform(-1, 2, 2000), [0.0, 1.0, -0.0, np.nan]])
    for x in s.tolist():
        assert np.float64(min_jerk_scalar(x)).tobytes() == np.float64(min_jerk(x)).tobytes()
