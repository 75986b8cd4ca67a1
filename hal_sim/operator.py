"""A scripted operator: the finger flexion curves a person wearing the glove makes when closing on an object.

What must hold:
- :class:`ScriptedOperator` is a pure function of time since the trial started: ``flexion(t)`` is a
  ``(5, 2)`` array in rad (thumb → pinky, proximal → distal joint; 0 = open, larger = more flexed) and
  ``abduction(t)`` a ``(5,)`` array in rad (only the thumb's moves).
- Each finger rests open, then closes with a minimum-jerk profile (smooth in position, velocity and
  acceleration) from 0 to its target flexion, holds, and opens again at ``release_s`` if that is set. The
  thumb's proximal joint (its opposition across the palm) and its abduction lead: they move during the
  ``thumb_lead_s`` before the thumb's own onset, so the thumb is opposed before it bends.
- Per-trial variability: the onset, the closing duration, each finger's stagger and each target's amplitude are
  drawn from ``numpy.random.default_rng((seed, trial))``, so a trial is reproducible from its two integers and
  different trials differ. ``trial_parameters`` says what was drawn.

Nominal amplitudes are chosen for ``teleimpedance.tasks.glove_mapping``'s default scale transform (finger
DOF ← proximal + distal over 2.8 rad; thumb bend ← thumb distal over 1.0 rad; thumb rotation ← thumb
proximal over 0.8 rad): fingers 45° + 50° map to 93° of hand flexion, 13° past the object walls at 80°; the
thumb's 36.7° proximal maps to 60° of rotation (where its wall is) and its 34.4° distal to 40° of bend,
10° past the wall at 30°. See docs/simulation.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_DEG = np.pi / 180.0


def min_jerk(s: np.ndarray | float) -> np.ndarray:
    """Minimum-jerk blend 10s³ − 15s⁴ + 6s⁵ of ``s`` clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def min_jerk_scalar(s: float) -> float:
    """:func:`min_jerk` of one float in plain float arithmetic: the same operations in the same order, so the
    same bits (NaN stays NaN, as through ``np.clip``), at a fraction of the cost of numpy on one value."""
    s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def _default_flexion() -> np.ndarray:
    return (
        np.array(
            [[36.7, 34.4], [45.0, 50.0], [45.0, 50.0], [45.0, 50.0], [45.0, 50.0]]  # thumb, index, middle, ring, pinky
        )
        * _DEG
    )


@dataclass(frozen=True)
class GraspProfile:
    """Nominal closing motion and the spread of its per-trial variability."""

    onset_s: float = 0.5  # fingers start closing this long after the trial starts
    close_s: float = 0.8  # duration of the closing motion
    flexion_rad: np.ndarray = field(default_factory=_default_flexion)  # (5, 2) target flexion
    thumb_abduction_rad: float = 30.0 * _DEG  # thumb abduction target (moves with the opposition)
    thumb_lead_s: float = 0.4  # the thumb opposes (proximal joint, abduction) during this time before its onset
    release_s: float | None = None  # open again at this time after the trial start (None: keep holding)
    # Variability (standard deviations): onset (s), closing duration (relative), per-finger stagger (s),
    # per-joint amplitude (relative).
    onset_jitter_s: float = 0.05
    duration_jitter: float = 0.10
    stagger_jitter_s: float = 0.02
    amplitude_jitter: float = 0.05


@dataclass(frozen=True)
class TrialParameters:
    onset_s: np.ndarray  # (5,) each finger's closing onset
    close_s: float
    flexion_rad: np.ndarray  # (5, 2)
    thumb_abduction_rad: float


class ScriptedOperator:
    """Finger curves of one trial of one seeded operator."""

    def __init__(self, profile: GraspProfile | None = None, *, seed: int = 0, trial: int = 0) -> None:
        self.profile = profile if profile is not None else GraspProfile()
        self.seed = int(seed)
        self.trial = int(trial)
        p = self.profile
        flex = np.asarray(p.flexion_rad, dtype=np.float64)  # a rig file gives nested lists
        if flex.shape != (5, 2):
            raise ValueError(f"flexion_rad must have shape (5, 2) (thumb → pinky, proximal → distal), got {flex.shape}")
        rng = np.random.default_rng((self.seed, self.trial))
        onset = p.onset_s + rng.normal(0.0, p.onset_jitter_s)
        stagger = rng.normal(0.0, p.stagger_jitter_s, 5)
        close = p.close_s * max(0.2, 1.0 + rng.normal(0.0, p.duration_jitter))
        amp = np.clip(1.0 + rng.normal(0.0, p.amplitude_jitter, (5, 2)), 0.5, 1.5)
        abd = p.thumb_abduction_rad * float(np.clip(1.0 + rng.normal(0.0, p.amplitude_jitter), 0.5, 1.5))
        self.parameters = TrialParameters(
            onset_s=np.maximum(onset + stagger, p.thumb_lead_s),
            close_s=close,
            flexion_rad=flex * amp,
            thumb_abduction_rad=abd,
        )
        # the per-read curves run on these plain floats (numpy on 5 values costs more than it computes)
        self._onset: tuple[float, ...] = tuple(self.parameters.onset_s.tolist())
        self._close = float(close)
        self._flex: tuple[tuple[float, float], ...] = tuple((a, b) for a, b in self.parameters.flexion_rad.tolist())
        self._abduction = float(abd)

    def _opened(self, t: float) -> float:
        """Factor (1 → 0) of the release that starts at ``release_s``."""
        release = self.profile.release_s
        if release is None or t <= release:
            return 1.0
        return 1.0 - min_jerk_scalar((t - release) / self._close)

    def _opposition(self, t: float) -> float:
        """Fraction of the thumb's opposition done at ``t`` (it ends at the thumb's onset)."""
        lead = self.profile.thumb_lead_s
        start = self._onset[0] - lead
        return min_jerk_scalar((t - start) / lead) if lead > 0 else float(t >= start)

    def flexion(self, t: float) -> np.ndarray:
        """(5, 2) joint flexion in rad at ``t`` s after the trial start (plain floats, one array at the end)."""
        close, opened = self._close, self._opened(t)
        rows = []
        for i, (proximal, distal) in enumerate(self._flex):
            frac = min_jerk_scalar((t - self._onset[i]) / close)
            first = self._opposition(t) if i == 0 else frac
            rows.append((proximal * first * opened, distal * frac * opened))
        return np.array(rows)

    def abduction(self, t: float) -> np.ndarray:
        """(5,) abduction in rad; only the thumb's moves, with its opposition."""
        return np.array((self._abduction * self._opposition(t) * self._opened(t), 0.0, 0.0, 0.0, 0.0))
