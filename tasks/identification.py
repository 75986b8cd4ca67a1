"""Stiffness identification over the 1 s window after contact onset (Hu et al. 2025, §3.1).

The paper: when the force exceeds 0.15 N "the stiffness identification process begins. The data collection
... continues for 1 s ... After collecting the force information, the rate of variation of the force is
computed. The force and its rate of variation are then used as inputs to the fuzzy logic module", whose
outputs are the *maximum* reference force F_r and stiffness K_r.

Our reading (what must hold):
- The window opens at the hand-level contact onset and lasts ``window_s`` (1 s). Each sample inside it
  contributes the hand force (the largest F_n over the fingers in contact) and the hand rate (the largest Ḟ_n
  over the fingers in contact).
- The window's samples are combined by their peaks: F = max F, Ḟ = max Ḟ over the window. Under a fixed
  torque every object ends near the same equilibrium force, so the end-of-window force (or the mean rate,
  which telescopes to (F_end − F_start)/1 s) hardly tells objects apart; the peak rate, which scales with the
  object's stiffness times the closing speed, does.
- At the first sample at or after ``onset + window_s`` the identifier is evaluated once on (F, Ḟ), giving
  (F_r, K_r); the result stays until the hand releases. The other samples only update two running maxima
  (a few hundred nanoseconds).
- A hand release before the window ends aborts the identification (counted in ``aborted``); the next onset
  starts a new window.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .fuzzy import IdentifierParams, StiffnessIdentifier, default_stiffness_identifier


@dataclass(frozen=True)
class IdentificationParams:
    window_s: float = 1.0  # paper §3.1: data collection continues for 1 s after contact
    identifier: IdentifierParams = field(default_factory=IdentifierParams)

    def __post_init__(self) -> None:
        if not self.window_s >= 0.0:
            raise ValueError("window_s must be >= 0")


@dataclass(frozen=True, slots=True)
class Identification:
    """One finished identification."""

    F_r: float  # N, reference (maximum) grasp force
    K_r: float  # stiffness coefficient, reference (maximum) grasp stiffness
    force_N: float  # peak hand force over the window (fuzzy input before scaling)
    rate_N_per_s: float  # peak hand force rate over the window
    onset_ns: int
    done_ns: int


class StiffnessIdentification:
    """State machine idle → collecting → identified, driven by contact state and samples."""

    def __init__(self, params: IdentificationParams | None = None, identifier: StiffnessIdentifier | None = None):
        self.params = params or IdentificationParams()
        self.identifier = identifier or default_stiffness_identifier(self.params.identifier)
        self._window_ns = int(round(self.params.window_s * 1e9))
        self.state = "idle"
        self.onset_ns = 0
        self.peak_force = 0.0
        self.peak_rate = 0.0
        self.result: Identification | None = None
        self.completed = 0
        self.aborted = 0

    @property
    def identified(self) -> bool:
        return self.state == "identified"

    def start(self, onset_ns: int) -> None:
        """Open a window at a hand-level onset (discarding any previous result)."""
        self.state = "collecting"
        self.onset_ns = onset_ns
        self.peak_force = 0.0
        self.peak_rate = -math.inf
        self.result = None

    def release(self) -> None:
        """The hand let go: abort a window in progress, forget the result."""
        if self.state == "collecting":
            self.aborted += 1
        self.state = "idle"
        self.result = None

    def sample(self, force: np.ndarray, rate: np.ndarray, in_contact: np.ndarray, stamp_ns: int) -> Identification | None:
        """Feed one sample (per-finger F_n, Ḟ_n, contact mask); returns the result on the sample that finishes it."""
        if self.state != "collecting":
            return None
        for f, r, c in zip(force.tolist(), rate.tolist(), in_contact.tolist()):
            if c:
                if f > self.peak_force:
                    self.peak_force = f
                if r > self.peak_rate:
                    self.peak_rate = r
        if stamp_ns - self.onset_ns < self._window_ns:
            return None
        rate_in = self.peak_rate if self.peak_rate > -math.inf else 0.0
        f_r, k_r = self.identifier.identify(self.peak_force, rate_in)
        self.result = Identification(f_r, k_r, self.peak_force, rate_in, self.onset_ns, stamp_ns)
        self.state = "identified"
        self.completed += 1
        return self.result
