"""The follower's 1 kHz hand step: target filter → contact → stiffness identification → DCP → impedance.

One :class:`HandPipeline` turns a :class:`~teleimpedance.runtime.hal.HandState` and the operator's joint
target into a :class:`~teleimpedance.runtime.hal.HandCommand`, plus what the master and the recorder need
(contact events, F_n, F_r, K_r, K_s). The task that reads the hand, runs it and writes the command is
:class:`~teleimpedance.tasks.hand_control.HandControl`.

Modes (``set_mode``; switching resets the DCP phase, keeps contact and identification):

- ``"position"`` — the baseline: the filtered target as a position command, nothing else.
- ``"fixed"`` — fixed-gain impedance throughout: K = ``impedance.k_fixed``.
- ``"adaptive"`` — FL-DCP (paper §2.4): fixed gain until the hand has been in contact for the identification
  window; then, for each finger in contact, K_s from the DCP K_0 → K_r whose phase is driven by
  R = min(F_n, F_r)/F_r, and its closing torque capped at (F_r + margin)·moment_arm so the static fingertip
  force stays at or under F_r. The cap comes on first order (``impedance.ceiling_time_constant_s``) from the
  torque in effect and never rises, so it never lets a finger press harder than it did (docs/algorithms.md,
  "Force ceiling"). A finger that releases goes back to K_0; a hand release forgets F_r/K_r.

A hand with the ``"torque"`` capability gets torques (and the target as positions). A hand without it gets the
force-limited position equivalent (target angle + FORCE_SET threshold + speed, see
:mod:`~teleimpedance.tasks.impedance`), with the threshold capped at F_r in adaptive mode.

What must hold: ``update`` does bounded work; its state arrays are preallocated, and per step it creates only
the returned ``HandCommand`` (whose arrays are internal buffers, overwritten by the next step: copy what you
keep), a few short Python lists from ``tolist()``, ``np.interp``'s 6-element result while the DCP runs, and the
event tuple on steps with events. A non-finite target is not used (the previous target is held and
``bad_targets`` counts it); a hand reading with a non-finite fingertip force is not a contact sample
(``contact.rejected`` counts it, see :mod:`~teleimpedance.tasks.contact`).

Resume: after :meth:`HandPipeline.begin_resume` (the hand task calls it when its authority goes from safe back to
active) the target entering the low-pass moves from where the filtered target is towards the operator's at no
more than ``resume_rate_rad_s`` per DOF, until it has reached it; so the commanded positions (and impedance set
points) move at most that fast, and a stall of the link cannot end in a step.

Bounds: the commanded positions (the filtered target) lie in [``lower``, ``upper``] at every step (clamped after
the low-pass, whose rounding could otherwise pass a limit by an ulp); K_s lies between K_0 and K_r (see
:mod:`~teleimpedance.tasks.dcp`); torques and FORCE_SET thresholds are clipped to their limits and caps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from teleimpedance.runtime.hal import HandCommand, HandState

from .contact import DOF_FINGER, HAND, NO_EVENTS, ContactDetector, ContactEvent, ContactParams
from .dcp import Dcp, DcpParams, DcpStiffness
from .identification import Identification, IdentificationParams, StiffnessIdentification
from .impedance import ImpedanceParams, force_limited_threshold, impedance_torque

Mode = Literal["position", "fixed", "adaptive"]
MODES: tuple[str, ...] = ("position", "fixed", "adaptive")
#: DOFs whose closing torque the adaptive force ceiling limits (the five fingertips, not thumb rotation).
CEILING_DOFS = np.array([True, True, True, True, True, False])


@dataclass(frozen=True)
class HandPipelineParams:
    """Everything the hand step needs, one dataclass per stage (values and units documented there)."""

    mode: Mode = "adaptive"
    target_cutoff_hz: float = 20.0  # follower-side low-pass of the (200 Hz, held) target; ours
    resume_rate_rad_s: float = 2.0  # joint speed of the target after begin_resume() until it has caught up
    contact: ContactParams = field(default_factory=ContactParams)
    identification: IdentificationParams = field(default_factory=IdentificationParams)
    dcp: DcpParams = field(default_factory=DcpParams)
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.dcp.k_initial != self.impedance.k_fixed:
            raise ValueError(
                f"dcp.k_initial ({self.dcp.k_initial}) must equal impedance.k_fixed ({self.impedance.k_fixed}): "
                "the DCP starts from the fixed gain used before contact"
            )
        if not self.target_cutoff_hz > 0:
            raise ValueError("target_cutoff_hz must be > 0")
        if not (math.isfinite(self.resume_rate_rad_s) and self.resume_rate_rad_s > 0):
            raise ValueError("resume_rate_rad_s must be a finite joint speed > 0")


class HandStepResult:
    """What one step produced. A single instance is reused: read it before the next step.

    ``command``: the HandCommand to write; ``events``: contact events of this step; ``forces`` / ``rates``:
    F_n (N) and Ḟ_n (N/s) per finger (little..thumb); ``contact``: per-finger contact; ``hand_contact``;
    ``identified``: whether F_r/K_r are valid (else NaN); ``identification``: the finished
    :class:`Identification` on the step that completed it, else ``None``; ``k_s``: stiffness coefficient per
    DOF in effect (N·m/rad = coefficient × stiffness_scale); ``torques``: the commanded torques (torque mode).
    """

    __slots__ = (
        "F_r",
        "K_r",
        "command",
        "contact",
        "events",
        "forces",
        "hand_contact",
        "identification",
        "identified",
        "k_s",
        "mode",
        "rates",
        "torques",
    )
    # set by the HandPipeline that owns this result: views of its contact detector's and its own arrays
    forces: np.ndarray
    rates: np.ndarray
    contact: np.ndarray
    k_s: np.ndarray
    torques: np.ndarray
    mode: Mode

    def __init__(self) -> None:
        self.command: HandCommand | None = None
        self.events: tuple[ContactEvent, ...] = NO_EVENTS
        self.identification: Identification | None = None
        self.F_r = math.nan
        self.K_r = math.nan
        self.identified = False
        self.hand_contact = False


class HandPipeline:
    """Compose the hand stages for one control period; see the module docstring."""

    def __init__(
        self,
        lower: ArrayLike,
        upper: ArrayLike,
        params: HandPipelineParams | None = None,
        *,
        torque_capable: bool = True,
        dcp: Dcp | None = None,
    ) -> None:
        self.params = params or HandPipelineParams()
        p = self.params
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        if self.lower.shape != (6,) or self.upper.shape != (6,) or not (self.lower < self.upper).all():
            raise ValueError("lower and upper must be (6,) arrays with lower < upper")
        self.torque_capable = torque_capable
        self.contact = ContactDetector(p.contact)
        self.identification = StiffnessIdentification(p.identification)
        self.dcp = dcp or Dcp.from_sigmoid(p.dcp)
        if self.dcp.params.k_initial != p.impedance.k_fixed:
            raise ValueError("the DCP's k_initial must equal impedance.k_fixed")
        self.stiffness = DcpStiffness(self.dcp, 6)
        self.gains = p.impedance.arrays()
        self._k_fixed_nm = p.impedance.k_fixed * self.gains.scale
        self._mode: Mode = p.mode
        self._dof_finger = np.asarray(DOF_FINGER)
        self._target = np.zeros(6)
        self._filtered = np.zeros(6)
        self._filtered_prev = np.zeros(6)
        self._target_rate = np.zeros(6)
        self._have_target = False
        self._ramp = np.zeros(6)  # the rate-limited target while resuming
        self._resuming = False
        self.resumes = 0
        self._k = np.full(6, p.impedance.k_fixed)  # stiffness coefficient in effect
        self._k_nm = np.zeros(6)
        self._k_adapted = False
        self._dof_force = np.zeros(6)
        self._dof_contact = np.zeros(6, dtype=bool)
        self._no_ceiling = np.ones(6, dtype=bool)
        self._tau = np.zeros(6)
        self._tau_scratch = np.zeros(6)
        self._tau_low = -self.gains.torque_limit
        self._tau_high = self.gains.torque_limit.copy()
        self._force_cap = np.full(6, p.impedance.force_cap_N)
        # the adaptive force ceiling (N per DOF) and what it approaches: min(top, F_r + margin), top = the torque
        # limit over the lever (torque mode) or the FORCE_SET cap
        self._ceiling_N = np.zeros(6)
        self._ceiling_target_N = np.zeros(6)
        self._ceiling_excess_N = np.zeros(6)  # how far above the target the ceiling started (N per DOF)
        self._ceiling_decay = 0.0  # exp(−(time since switch-on)/τ); 0 once the ceiling has arrived
        self._ceiling_start_N = np.zeros(6)
        self._ceiling_top_N = (
            self.gains.torque_limit / self.gains.moment_arm if torque_capable else np.full(6, p.impedance.force_cap_N)
        )
        self._ceiling_on = False  # the adaptive ceiling applied in the previous step
        self._command_known = False  # _tau / _force_limit hold the previous step's command (not after position mode)
        self._ceiling_tau_s = p.impedance.ceiling_time_constant_s
        self._force_limit = np.zeros(6)
        self._omega = 2.0 * math.pi * p.target_cutoff_hz
        self.bad_targets = 0
        self.steps = 0
        r = self.result = HandStepResult()
        r.forces = self.contact.force
        r.rates = self.contact.rate
        r.contact = self.contact.in_contact
        r.k_s = self._k
        r.torques = self._tau
        r.mode = self._mode

    # ------------------------------------------------------------------ mode
    @property
    def mode(self) -> Mode:
        return self._mode

    def set_mode(self, mode: Mode) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self._mode = mode
        self.result.mode = mode
        self.stiffness.reset()

    @property
    def resuming(self) -> bool:
        """Whether the target is still rate-limited after :meth:`begin_resume`."""
        return self._resuming

    def begin_resume(self) -> None:
        """From the next step, move the target towards the operator's at no more than ``resume_rate_rad_s``
        from where the filtered target is now, until it has caught up (no-op before a first target)."""
        if self._have_target:
            self._ramp[:] = self._filtered
            self._resuming = True
            self.resumes += 1

    # ------------------------------------------------------------------ step
    def update(self, state: HandState, target: np.ndarray, now_ns: int, period_s: float) -> HandStepResult:
        """One control period: returns :attr:`result` (reused) with the command to write."""
        p = self.params
        r = self.result
        dt = period_s if period_s > 0.0 else 1e-3
        self.steps += 1

        # 1. target: hold the last good one on NaN, clip to the limits, low-pass, differentiate.
        target = np.asarray(target, dtype=float)
        if target.shape == (6,) and math.isfinite(sum(target.tolist())):
            np.maximum(target, self.lower, out=self._target)
            np.minimum(self._target, self.upper, out=self._target)
            if not self._have_target:
                self._filtered[:] = self._target
                self._have_target = True
        else:
            self.bad_targets += 1
            if not self._have_target:
                self._target[:] = state.positions
                self._filtered[:] = state.positions
                self._have_target = True
        goal = self._target
        if self._resuming:  # the low-pass input moves towards the target at the resume rate
            ramp, step = self._ramp, self._tau_scratch
            max_step = p.resume_rate_rad_s * dt
            np.subtract(self._target, ramp, out=step)
            np.clip(step, -max_step, max_step, out=step)
            ramp += step
            np.subtract(self._target, ramp, out=step)
            np.abs(step, out=step)
            if float(step.max()) <= 1e-12:
                self._resuming = False  # caught up: from the next step the target goes to the low-pass directly
            goal = ramp
            # a first-order low-pass of a signal that moves at most max_step a step, starting where the signal
            # does, moves at most max_step a step too: |Δq_f| = a |ramp_k − q_f,k−1| ≤ a (max_step (1 − a)/a
            # + max_step) = max_step, by induction on the lag ramp − q_f
        # first-order low-pass: q_f += a (q_t − q_f); its rate is the step divided by dt
        gain = 1.0 - math.exp(-self._omega * dt)
        rate = self._target_rate
        np.subtract(goal, self._filtered, out=rate)
        rate *= gain / dt
        np.multiply(rate, dt, out=self._tau_scratch)
        self._filtered += self._tau_scratch
        # q_f stays between clipped targets in exact arithmetic; rounded, a gain near 1 (period >= 0.3 s)
        # could put it an ulp past a limit
        np.maximum(self._filtered, self.lower, out=self._filtered)
        np.minimum(self._filtered, self.upper, out=self._filtered)

        # 2. contact (3-sample mean, rate, hysteresis) and its consequences.
        contact = self.contact
        events = contact.update(state.forces, state.stamp_ns)
        r.events = events
        if events:
            self._on_events(events)
        r.hand_contact = contact.hand_contact

        # 3. identification window (running peaks; one fuzzy evaluation when the window closes).
        ident = self.identification
        r.identification = ident.sample(contact.latest, state.stamp_ns)
        identified = ident.identified
        if identified != r.identified or r.identification is not None:
            r.identified = identified
            found = ident.result if identified else None  # identified: result is the Identification
            r.F_r = found.F_r if found is not None else math.nan
            r.K_r = found.K_r if found is not None else math.nan

        if self._mode == "position":
            self._ceiling_on = self._command_known = False
            r.command = HandCommand(positions=self._filtered)
            return r

        # 4. stiffness per DOF: K_0 (the fixed gain) or the DCP's K_s.
        adaptive = identified and self._mode == "adaptive"
        if adaptive:
            contact.force.take(self._dof_finger, out=self._dof_force)
            self._k[:] = self.stiffness.step(self._dof_force, r.F_r, r.K_r, dt, self._dof_contact)
            np.multiply(self._k, self.gains.scale, out=self._k_nm)
            k_nm = self._k_nm
        else:
            if self._k_adapted:
                self._k.fill(p.impedance.k_fixed)
            k_nm = self._k_fixed_nm
        self._k_adapted = adaptive

        # 5. impedance (torque mode) or its force-limited position equivalent, under the adaptive ceiling.
        switched_on = adaptive and not self._ceiling_on
        self._ceiling_on = adaptive
        if self.torque_capable:
            high = self.gains.torque_limit
            if adaptive:
                start = None
                if switched_on and self._command_known:  # the closing torque in effect, as a fingertip force
                    start = np.divide(self._tau, self.gains.moment_arm, out=self._ceiling_start_N)
                high = self._tau_high
                np.multiply(self._ceiling(r.F_r, switched_on, start, dt), self.gains.moment_arm, out=high)
                np.copyto(high, self.gains.torque_limit, where=self._no_ceiling)
            impedance_torque(
                k_nm,
                self.gains.damping,
                self._filtered,
                self._target_rate,
                state.positions,
                state.velocities,
                self.gains.feedforward,
                self._tau_low,
                high,
                out=self._tau,
                scratch=self._tau_scratch,
            )
            r.command = HandCommand(positions=self._filtered, torques=self._tau)
        else:
            cap = self._force_cap
            if adaptive:
                # the FORCE_SET threshold in effect (the previous step's) is where the ceiling starts
                start = self._force_limit if self._command_known else None
                np.copyto(cap, self._ceiling(r.F_r, switched_on, start, dt))
                np.copyto(cap, p.impedance.force_cap_N, where=self._no_ceiling)
            else:
                cap.fill(p.impedance.force_cap_N)
            force_limited_threshold(
                k_nm,
                self._filtered,
                state.positions,
                self.gains.moment_arm,
                p.impedance.force_floor_N,
                cap,
                out=self._force_limit,
            )
            r.command = HandCommand(positions=self._filtered, max_forces=self._force_limit, speeds=self.gains.speed)
        self._command_known = True
        return r

    def _ceiling(self, f_r: float, switched_on: bool, start_N: np.ndarray | None, dt: float) -> np.ndarray:
        """The adaptive force ceiling per DOF (N) for this step: target + E·exp(−t/τ), where target =
        min(top, F_r + margin), τ = ``ceiling_time_constant_s``, t the time since it switched on, and E how far
        the force equivalent of the previous step's command (``start_N``) was above the target then (clipped to
        [0, top − target]; 0 when there is none, after position mode). It never rises, so it never lets a finger
        press harder than the command in effect when it switched on. DOFs without the ceiling (thumb rotation,
        fingers not in contact) have E = 0, so a finger whose contact begins later gets the target at once. Once
        exp(−t/τ) is below 1e-12 it is the target itself: the steady state costs what a step-change ceiling
        costs. Returns an internal buffer."""
        target = self._ceiling_target_N
        np.minimum(self._ceiling_top_N, f_r + self.params.impedance.force_margin_N, out=target)
        excess = self._ceiling_excess_N
        if switched_on:
            if start_N is not None and self._ceiling_tau_s > 0.0:
                np.clip(start_N, target, self._ceiling_top_N, out=excess)
                excess -= target
                self._ceiling_decay = 1.0
            else:
                self._ceiling_decay = 0.0
        if self._ceiling_decay == 0.0:
            return target
        self._ceiling_decay *= math.exp(-dt / self._ceiling_tau_s)
        if self._ceiling_decay < 1e-12:
            self._ceiling_decay = 0.0
            return target
        np.copyto(excess, 0.0, where=self._no_ceiling)
        ceiling = self._ceiling_N
        np.multiply(excess, self._ceiling_decay, out=ceiling)
        ceiling += target
        return ceiling

    def _on_events(self, events: tuple[ContactEvent, ...]) -> None:
        for ev in events:
            if ev.finger == HAND:
                if ev.kind == "onset":
                    self.identification.start(ev.time_ns)
                else:
                    self.identification.release()
                    self.stiffness.reset()
            elif ev.kind == "release":
                self.stiffness.reset(self._dof_finger == ev.finger)
        self.contact.in_contact.take(self._dof_finger, out=self._dof_contact)
        # DOFs that keep the plain torque limit / force cap: thumb rotation and fingers not in contact
        np.logical_not(self._dof_contact, out=self._no_ceiling)
        self._no_ceiling |= ~CEILING_DOFS
