"""``SimSkeleton`` (``driver = "sim"``): a kinematic upper body driven by ground-truth joint angles, seen by a
Kinect-like tracker (25 joints in the camera frame, hand states), with noise, dropouts and hand-state flicker.

The body (reference C0; docs/skeleton.md): the operator stands ``distance_m`` in front of the camera, facing it
(turned by ``facing_rad`` about the vertical), upright. Body axes in the Kinect camera frame (+X the sensor's
left, +Y up, +Z towards the operator): the operator's left ``l = (-1, 0, 0)``, up ``u = (0, 1, 0)``, forward
``f = (0, 0, -1)`` (towards the camera), all turned by ``facing_rad``. Segments: shoulder half-width 0.18 m,
upper arm 0.30, forearm 0.27, wrist → HandLeft 0.09 (HandTip twice that), wrist → Thumb 0.06.

Each arm is driven by the six space-vector angles of :data:`~teleimpedance.runtime.hal.ARM_ANGLE_NAMES`
(α shoulder pitch, ψ shoulder yaw, ρ shoulder roll, ε elbow pitch, η elbow roll, h hand yaw). The left arm is
built so that those angles are exactly what the space-vector equations read from its points (the right arm is
the mirror image of a left arm with its own angles; E = its shoulder, D = the other one, O = SpineShoulder):

- upper arm ``a = cos α l + sin α (cos β (-u) + sin β f)``: α = ∠(DE, EF); β (below the shoulder line, in
  [-90°, 90°]) solves ``tan ψ = L1 sin α sin β / (w + L1 cos α)``, so ψ is the angle, in the horizontal plane,
  from the shoulder line to O→F, positive forward (the paper's ∠KOJ with K, J the projections of F and D);
- arm-plane normal ``n = cos ρ m + sin ρ (a × m)`` with ``m = unit(a × l)`` (ME ∝ EF × DE), forearm
  ``b = cos ε a + sin ε (n × a)``: ε = ∠(EF, FG), LE = EF × FG ∝ n, ρ = the angle from ME to LE about EF;
- hand ``c = cos η n + sin η b`` (η = ∠(LE, GN)), thumb ``t = cos h c + sin h (sin η n - cos η b)`` (h = ∠(GN, GQ)).

A script (:class:`Script`) gives both arms' angles and both hand states over time: phases with min-jerk
interpolation of the angles, a hand state per phase; ``time_scale`` stretches a trial (the per-trial time scaling
DTW needs). Built-in scripts: ``push-down`` (the paper's Fig. 12 motion), ``gripper-use`` (open/close without a
lasso, from ``seed``), ``on-off`` (the switching sequences, complete and broken ones, with their expected
events), ``teleop`` (on, two push-downs gripping, off: the demo's operator) and ``teach`` (on, one push-down,
off: a demonstration to learn from).

What must hold: ``read()`` at clock time t returns the frame of camera frame ``k = floor((t - t_configure) ·
rate_hz)`` (lockstep with an injected clock; ``seq = k + 1``), built from the script at ``k / rate_hz``; the
noise, dropouts and flicker of frame k depend only on ``seed`` and k (not on how often it is read); with
``noise_m = dropout = flicker = 0`` the joints are exactly the kinematic body's. A dropped joint is
``NOT_TRACKED`` with position zero; a flickered hand state is a uniformly chosen *other* state. After the
script's end the operator holds its last posture (or, with ``loop``, starts it again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from teleimpedance.runtime.clock import now_function
from teleimpedance.runtime.hal import (
    JOINT,
    N_JOINTS,
    DriverSettings,
    HandShape,
    SkeletonFrame,
    SkeletonTracker,
    StrictSetting,
    TrackingState,
)
from teleimpedance.runtime.hal.settings import accept_settings

O_, L_, C_ = HandShape.OPEN, HandShape.LASSO, HandShape.CLOSED


@dataclass(frozen=True)
class Body:
    """Segment lengths, m (reference C0)."""

    shoulder_half: float = 0.18
    upper_arm: float = 0.30
    forearm: float = 0.27
    hand: float = 0.09
    thumb: float = 0.06
    torso: float = 0.50  # SpineBase → SpineShoulder
    hip_half: float = 0.10
    thigh: float = 0.45
    shin: float = 0.42


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def arm_points(angles, body: Body = Body()) -> dict[str, np.ndarray]:
    """Points of a *left* arm in body coordinates (components along l, u, f; origin O = SpineShoulder):
    ``E`` shoulder, ``F`` elbow, ``G`` wrist, ``N`` hand, ``T`` hand tip, ``Q`` thumb. ``ValueError`` if ψ cannot be
    reached with α (``|sin β| > 1``) or α, ε are singular for the construction (α at 0 or π)."""
    alpha, psi, rho, eps, eta, h = (float(x) for x in angles)
    w, l1 = body.shoulder_half, body.upper_arm
    lat = w + l1 * math.cos(alpha)
    if not 1e-9 < alpha < math.pi - 1e-9 or lat <= 0.0:
        raise ValueError(f"shoulder pitch {alpha:.4f} rad cannot be built (needs 0 < α and w + L1 cos α > 0)")
    sin_beta = math.tan(psi) * lat / (l1 * math.sin(alpha))
    if abs(sin_beta) > 1.0 or abs(psi) >= math.pi / 2:
        raise ValueError(f"shoulder yaw {psi:.4f} rad is out of reach at shoulder pitch {alpha:.4f} rad")
    beta = math.asin(sin_beta)
    lx, ux, fx = np.eye(3)
    a = math.cos(alpha) * lx + math.sin(alpha) * (-math.cos(beta) * ux + math.sin(beta) * fx)
    m = _unit(np.cross(a, lx))
    n = math.cos(rho) * m + math.sin(rho) * np.cross(a, m)
    b = math.cos(eps) * a + math.sin(eps) * np.cross(n, a)
    c = math.cos(eta) * n + math.sin(eta) * b
    t = math.cos(h) * c + math.sin(h) * (math.sin(eta) * n - math.cos(eta) * b)
    e = w * lx
    f = e + l1 * a
    g = f + body.forearm * b
    return {"E": e, "F": f, "G": g, "N": g + body.hand * c, "T": g + 2 * body.hand * c, "Q": g + body.thumb * t}


_ARM_JOINTS = {
    "left": ("ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft", "HandTipLeft", "ThumbLeft"),
    "right": ("ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HandTipRight", "ThumbRight"),
}


def body_frame_axes(facing_rad: float = 0.0) -> np.ndarray:
    """Rows: the operator's left, up and forward in the Kinect camera frame."""
    c, s = math.cos(facing_rad), math.sin(facing_rad)
    left = np.array([-c, 0.0, s])
    forward = np.array([-s, 0.0, -c])
    return np.array([left, [0.0, 1.0, 0.0], forward])


def body_points(
    left_angles, right_angles, body: Body = Body(), *, distance_m: float = 2.0, facing_rad: float = 0.0
) -> np.ndarray:
    """The 25 Kinect joints ((25, 3), camera frame) of the body with these arm angles (noise-free)."""
    axes = body_frame_axes(facing_rad)
    origin = np.array([0.0, 0.0, distance_m])  # SpineBase
    shoulder = origin + body.torso * axes[1]  # O = SpineShoulder

    def at(base: np.ndarray, lx: float, ux: float, fx: float) -> np.ndarray:
        return base + lx * axes[0] + ux * axes[1] + fx * axes[2]

    p = np.zeros((N_JOINTS, 3))
    p[JOINT["SpineBase"]] = origin
    p[JOINT["SpineShoulder"]] = shoulder
    p[JOINT["SpineMid"]] = at(origin, 0, 0.5 * body.torso, 0)
    p[JOINT["Neck"]] = at(shoulder, 0, 0.08, 0)
    p[JOINT["Head"]] = at(shoulder, 0, 0.22, 0)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        hip = at(origin, sign * body.hip_half, 0, 0)
        p[JOINT[f"Hip{side}"]] = hip
        p[JOINT[f"Knee{side}"]] = at(hip, 0, -body.thigh, 0)
        p[JOINT[f"Ankle{side}"]] = at(hip, 0, -body.thigh - body.shin, 0)
        p[JOINT[f"Foot{side}"]] = at(hip, 0, -body.thigh - body.shin - 0.05, 0.10)
    for side, angles, sign in (("left", left_angles, 1.0), ("right", right_angles, -1.0)):
        pts = arm_points(angles, body)
        for name, key in zip(_ARM_JOINTS[side], ("E", "F", "G", "N", "T", "Q"), strict=True):
            lx, ux, fx = pts[key]
            p[JOINT[name]] = at(shoulder, sign * lx, ux, fx)
    return p


# ------------------------------------------------------------------------------------------------ scripts
def _min_jerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)


#: A relaxed arm: perpendicular to the shoulder line, a little forward, elbow bent 20°, hand in line.
REST = (math.radians(90), math.radians(20), math.radians(-60), math.radians(20), math.radians(90), 0.5)
#: Arm raised forward over the desk, elbow bent (the start of the push-down).
RAISED = (math.radians(95), math.radians(55), math.radians(-80), math.radians(60), math.radians(80), 0.5)
#: The workpiece pushed down: the upper arm lowered forward, the elbow opened.
PUSHED = (math.radians(90), math.radians(35), math.radians(-70), math.radians(25), math.radians(95), 0.6)


@dataclass(frozen=True)
class Phase:
    """``duration`` s moving (min-jerk) from the previous phase's end posture to ``left`` / ``right`` (angles),
    with the hands in ``hands`` = (left, right) the whole phase."""

    duration: float
    left: tuple[float, ...]
    right: tuple[float, ...]
    hands: tuple[int, int]
    name: str = ""


@dataclass
class Script:
    """Phases from a start posture; ``events`` are the switching events a correct hand-state switch must give:
    ``(t_s, "on" | "off")``, t at the end of the sequence's last phase start (where the last state begins)."""

    start: tuple[tuple[float, ...], tuple[float, ...]]
    phases: list[Phase]
    events: list[tuple[float, str]] = field(default_factory=list)
    name: str = ""

    def __post_init__(self) -> None:
        self.ends = np.cumsum([p.duration for p in self.phases]) if self.phases else np.zeros(0)
        for phase in self.phases:  # every posture must be buildable: fail at construction, not mid-trial
            arm_points(phase.left)
            arm_points(phase.right)

    @property
    def duration(self) -> float:
        return float(self.ends[-1]) if len(self.ends) else 0.0

    def scaled(self, factor: float) -> Script:
        """The same script ``factor`` times slower (events likewise)."""
        phases = [Phase(p.duration * factor, p.left, p.right, p.hands, p.name) for p in self.phases]
        return Script(self.start, phases, [(t * factor, e) for t, e in self.events], self.name)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int], str]:
        """(left angles, right angles, (left, right) hand states, phase name) at ``t`` s into the script."""
        if not self.phases:
            return np.asarray(self.start[0]), np.asarray(self.start[1]), (O_, O_), ""
        i = int(np.searchsorted(self.ends, t, side="right"))
        if i >= len(self.phases):
            last = self.phases[-1]
            return np.asarray(last.left), np.asarray(last.right), last.hands, last.name
        phase = self.phases[i]
        t0 = float(self.ends[i] - phase.duration)
        prev_l, prev_r = self.start if i == 0 else (self.phases[i - 1].left, self.phases[i - 1].right)
        s = _min_jerk((t - t0) / phase.duration)
        left = np.asarray(prev_l) + s * (np.asarray(phase.left) - np.asarray(prev_l))
        right = np.asarray(prev_r) + s * (np.asarray(phase.right) - np.asarray(prev_r))
        return left, right, phase.hands, phase.name


def _sequence(states: tuple[int, ...], right_hand: int, arm, hold_s: float = 0.5) -> list[Phase]:
    return [Phase(hold_s, arm, REST, (st, right_hand), f"sequence {HandShape(st).name.lower()}") for st in states]


def push_down_script(repeats: int = 1) -> Script:
    """The paper's push-down (Fig. 12) with the left arm: raise forward, push down, back to rest; hands open."""
    phases = []
    for _ in range(repeats):
        phases += [
            Phase(1.5, RAISED, REST, (O_, O_), "raise"),
            Phase(2.0, PUSHED, REST, (O_, O_), "push down"),
            Phase(1.5, REST, REST, (O_, O_), "return"),
        ]
    return Script((REST, REST), phases, name="push-down")


def on_off_script() -> Script:
    """Complete on and off sequences between broken ones that must not switch (expected events in ``events``).

    Every sequence is followed by 2.5 s in its last state: longer than the switch's 2 s sequence timeout, so a
    broken sequence cannot be completed by the next one's first state."""
    phases: list[Phase] = [Phase(1.0, REST, REST, (O_, O_), "rest")]
    events: list[tuple[float, str]] = []

    def add(states: tuple[int, ...], event: str | None, hold_s: float = 0.5) -> None:
        t_last = sum(p.duration for p in phases) + hold_s * (len(states) - 1)
        phases.extend(_sequence(states, O_, REST, hold_s))
        if event is not None:
            events.append((t_last, event))
        phases.append(Phase(2.5, REST, REST, (states[-1], O_), "hold"))

    add((L_, O_, C_), "on")
    add((L_, C_), None)  # broken: no final Open
    add((O_, C_, O_), None)  # gripper use, no lasso
    add((L_, C_, O_), "off")
    add((L_, O_, C_), "on")
    add((L_, O_, C_), None)  # already on: no second event
    add((L_, O_, O_), None)  # Open held: not a sequence
    add((L_, C_, O_), "off")
    add((L_, C_, O_), None)  # already off
    add((L_, O_), None)
    add((C_,), None)  # the Closed that would complete it comes after the timeout
    add((L_, O_, C_), "on")
    return Script((REST, REST), phases, events, "on-off")


def gripper_use_script(duration_s: float = 600.0, seed: int = 0) -> Script:
    """Both hands opening and closing at random (0.5-2 s per state), arms moving between rest and raised; no
    lasso, so no switching event."""
    rng = np.random.default_rng(seed)
    phases: list[Phase] = []
    t = 0.0
    while t < duration_s:
        d = float(rng.uniform(0.5, 2.0))
        hands = (int(rng.choice([O_, C_])), int(rng.choice([O_, C_])))
        arm = RAISED if rng.random() < 0.5 else REST
        phases.append(Phase(d, arm, REST, hands, "grip"))
        t += d
    return Script((REST, REST), phases, name="gripper-use")


def teleop_script() -> Script:
    """The demo's operator: rest, switch on, two push-downs with the left hand gripping, switch off, rest."""
    phases = [Phase(1.0, REST, REST, (O_, O_), "rest")]
    phases += _sequence((L_, O_, C_), O_, REST)
    events = [(sum(p.duration for p in phases) - 0.5, "on")]
    for _ in range(2):
        phases += [
            Phase(1.5, RAISED, REST, (O_, O_), "raise"),
            Phase(0.5, RAISED, REST, (C_, O_), "grip"),
            Phase(2.0, PUSHED, REST, (C_, O_), "push down"),
            Phase(0.5, PUSHED, REST, (O_, O_), "release"),
            Phase(1.5, REST, REST, (O_, O_), "return"),
        ]
    phases += _sequence((L_, C_, O_), O_, REST)
    events.append((sum(p.duration for p in phases) - 0.5, "off"))
    phases.append(Phase(2.0, REST, REST, (O_, O_), "rest"))
    return Script((REST, REST), phases, events, "teleop")


def teach_script() -> Script:
    """One demonstration of the push-down for learning (Kinect paper §6.2): rest, switch on, raise, push down,
    hold, switch off, rest; the engaged span is the demonstration."""
    phases = [Phase(1.0, REST, REST, (O_, O_), "rest")]
    phases += _sequence((L_, O_, C_), O_, REST)
    events = [(sum(p.duration for p in phases) - 0.5, "on")]
    phases += [
        Phase(1.5, RAISED, REST, (C_, O_), "raise"),
        Phase(2.0, PUSHED, REST, (C_, O_), "push down"),
        Phase(0.5, PUSHED, REST, (C_, O_), "hold"),
    ]
    phases += _sequence((L_, C_, O_), O_, PUSHED)
    events.append((sum(p.duration for p in phases) - 0.5, "off"))
    phases.append(Phase(1.5, REST, REST, (O_, O_), "rest"))
    return Script((REST, REST), phases, events, "teach")


SCRIPTS = {
    "teach": teach_script,
    "push-down": push_down_script,
    "on-off": on_off_script,
    "gripper-use": gripper_use_script,
    "teleop": teleop_script,
}

_ARM_ROWS = np.array([JOINT[n] for side in ("left", "right") for n in _ARM_JOINTS[side]])
_HAND_VALUES = np.array([int(s) for s in HandShape])


class SimSkeleton(SkeletonTracker):
    """A scripted operator in front of a simulated Kinect (see the module docstring)."""

    class Settings(DriverSettings):
        script: Literal["push-down", "on-off", "gripper-use", "teleop", "teach"] = Field(
            "teleop", description="the operator's script (hal_sim/skeleton.py)"
        )
        time_scale: float = Field(1.0, gt=0, description="trial time scaling: 2 = the script twice as slow")
        rate_hz: float = Field(30.0, gt=0, le=240, description="camera frame rate, Hz")
        noise_m: float = Field(0.005, ge=0, le=0.1, description="joint position noise σ per axis, m")
        dropout: float = Field(0.0, ge=0, le=1, description="probability per frame that an arm joint is not tracked")
        flicker: float = Field(0.05, ge=0, le=1, description="probability per frame and hand of a wrong hand state")
        distance_m: float = Field(2.0, gt=0.5, le=8, description="operator's distance from the camera, m")
        facing_rad: float = Field(0.0, ge=-1.0, le=1.0, description="operator turned about the vertical, rad")
        loop: bool = Field(False, description="start the script again at its end (else hold the last posture)")
        seed: int = Field(0, ge=0, description="noise, dropouts, flicker (and the gripper-use script)")
        strict: StrictSetting = False

    def __init__(self, settings: Settings | None = None, *, clock=None, operator_script: Script | None = None) -> None:
        """``operator_script``: an in-process :class:`Script` instead of the named one (tests, experiments)."""
        self.settings = s = accept_settings(self.Settings, settings, "SimSkeleton")
        super().__init__(rate_hz=s.rate_hz, strict=s.strict)
        self._now = now_function(clock)
        script = operator_script
        if script is None:
            make = SCRIPTS[s.script]
            script = make(seed=s.seed) if s.script == "gripper-use" else make()
        self.script = script.scaled(s.time_scale) if s.time_scale != 1.0 else script
        self.body = Body()
        self.t0_ns = 0
        self._frame: SkeletonFrame | None = None

    def _on_configure(self) -> None:
        self.t0_ns = int(self._now())
        self._frame = None

    def frame_time(self, k: int) -> float:
        """Script time (s) of camera frame ``k`` (0-based)."""
        t = k / self.rate_hz
        if self.settings.loop and self.script.duration > 0:
            t %= self.script.duration
        return t

    def truth(self, t: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """Ground truth at script time ``t``: (left arm angles, right arm angles, (left, right) hand states)."""
        left, right, hands, _ = self.script.sample(t)
        return left, right, hands

    def frame_number(self, now_ns: int | None = None) -> int:
        now = int(self._now()) if now_ns is None else now_ns
        return max(0, int((now - self.t0_ns) * self.rate_hz // 1_000_000_000))

    def _read_raw(self) -> SkeletonFrame:
        k = self.frame_number()
        if self._frame is not None and self._frame.seq == k + 1:
            return self._frame
        self._frame = self.make_frame(k)
        return self._frame

    def make_frame(self, k: int) -> SkeletonFrame:
        """Camera frame ``k`` (noise, dropouts and flicker from ``seed`` and ``k`` alone)."""
        s = self.settings
        left, right, hands = self.truth(self.frame_time(k))
        joints = body_points(left, right, self.body, distance_m=s.distance_m, facing_rad=s.facing_rad)
        tracking = np.full(N_JOINTS, TrackingState.TRACKED, np.int8)
        states = [int(hands[0]), int(hands[1])]
        if s.noise_m or s.dropout or s.flicker:
            rng = np.random.default_rng([s.seed, k])
            if s.noise_m:
                joints += rng.normal(0.0, s.noise_m, joints.shape)
            if s.dropout:
                dropped = _ARM_ROWS[rng.random(len(_ARM_ROWS)) < s.dropout]
                joints[dropped] = 0.0
                tracking[dropped] = TrackingState.NOT_TRACKED
            if s.flicker:
                for i in (0, 1):
                    if rng.random() < s.flicker:
                        others = _HAND_VALUES[_HAND_VALUES != states[i]]
                        states[i] = int(rng.choice(others))
        stamp = self.t0_ns + round(k * 1e9 / self.rate_hz)
        return SkeletonFrame(joints, tracking, (states[0], states[1]), stamp, k + 1)
