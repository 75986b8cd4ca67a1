"""The rig as the viewer shows it: wire messages in, Rerun entities out (live from zenoh or from an MCAP file).

:class:`RigView` is a sink with the recorder's interface (``write_sample(key, payload, log_time_ns)``,
``write_presence(rig, role, present, log_time_ns)``), so the recorder's zenoh subscription
(:class:`~teleimpedance.runtime.apps.recorder.Recorder`) and an MCAP file feed it the same way. Every sample is
placed at its receive time (``log_time_ns``: the viewer's or the recorder's wall clock) on the ``time``
timeline.

What must hold:
- A payload that does not decode as the stream its key names is dropped and counted (``invalid`` per key),
  never raised; keys of other programs are counted as ``foreign``.
- The first follower ``state`` makes this a hand view, the first ``arm_state`` an arm view: its layout is sent
  then (:mod:`.layout`), and its 3D model is compiled then (:mod:`.geometry`).
- Time series are sent in batches (:meth:`flush`; the live viewer flushes every 50 ms); the 3D pose at most
  ``pose_hz`` times per second of stream time (always the newest state), so the cost does not grow with the
  follower's state rate. With ``series_hz`` (the live viewer: 50 Hz) the plots of the 200 Hz streams keep one
  sample per period of stream time (the first of each), and F_r, K_r, K_s (constant through a grasp) go out
  when they change and once a second: what a browser ingests and draws in time. A recording plots every
  sample.
- With ``lag_clock`` (the live viewer: ``time.monotonic_ns``, the clock of the daemons' ``send_ns`` on one
  host), every follower state's lag is measured from its send time to the flush that handed it (or, when
  plots are thinned, the newer sample that stands for it) to Rerun (:attr:`lag`, and the ``latency/viewer``
  series).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import rerun as rr

from teleimpedance.runtime.apps.viewer import layout, scene3d
from teleimpedance.runtime.apps.viewer.events import FINGERS, EventDetector
from teleimpedance.runtime.apps.viewer.geometry import (
    FINGERTIP_GEOMS,
    HAND_DOFS,
    ArmIk,
    DofMap,
    ModelGeometry,
    arm_model,
    hand_model,
)
from teleimpedance.runtime.apps.viewer.series import TIMELINE, SeriesSet, Spec
from teleimpedance.runtime.timing import TimingStat
from teleimpedance.runtime.transport import keys, wire

CONTACT_N = 0.15  # the contact detector's threshold (docs/algorithms.md)
#: One colour per hand DOF (little, ring, middle, index, thumb bend, thumb rotation): a screenshot test looks
#: for them in the plots.
DOF_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
XYZ_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))
CONTACT_COLOR = (230, 30, 30)
_HOT = np.array([235, 60, 40, 255])  # a fingertip at or above FORCE_FULL_N
FORCE_FULL_N = 2.0
_US_PER_MS = 1000.0


def _lighter(color, amount: float = 0.45) -> tuple[int, int, int]:
    r, g, b = (round(c + (255 - c) * amount) for c in color)
    return (r, g, b)


def _five(values) -> list[float]:
    """The five fingers' entries of a DOF vector, NaN for a missing one (identification before contact)."""
    values = list(values or ())[:5]
    return [float(v) if v is not None and math.isfinite(v) else math.nan for v in values] + [math.nan] * (
        5 - len(values)
    )


_LIGHT_DOF = tuple(_lighter(c) for c in DOF_COLORS)
_LIGHT_XYZ = tuple(_lighter(c) for c in XYZ_COLORS)
FORCES = Spec("forces/fingertip", FINGERS, DOF_COLORS[:5])
CONTACT_LINE = Spec("forces/contact", ("contact 0.15 N",), (CONTACT_COLOR,), 1.0)
MEASURED = Spec("positions/measured", tuple(f"{d} measured" for d in HAND_DOFS), DOF_COLORS)
COMMANDED = Spec("positions/commanded", tuple(f"{d} commanded" for d in HAND_DOFS), _LIGHT_DOF, 1.0)
F_R = Spec("identification/F_r", tuple(f"F_r {f}" for f in FINGERS), DOF_COLORS[:5])
K_R = Spec("identification/K_r", tuple(f"K_r {f}" for f in FINGERS), DOF_COLORS[:5])
K_S = Spec("identification/K_s", tuple(f"K_s {f}" for f in FINGERS), _LIGHT_DOF[:5], 1.0)
ARM_MEASURED = Spec("arm/position/measured", ("x", "y", "z"), XYZ_COLORS)
ARM_TARGET = Spec("arm/position/target", ("x target", "y target", "z target"), _LIGHT_XYZ, 1.0)
ARM_K = Spec("arm/stiffness/applied", ("kx", "ky", "kz"), XYZ_COLORS)
ARM_K_COMMANDED = Spec("arm/stiffness/commanded", ("kx commanded", "ky commanded", "kz commanded"), _LIGHT_XYZ, 1.0)
ARM_FORCE = Spec("arm/wrench/force", ("Fx", "Fy", "Fz"), XYZ_COLORS)
EMG = Spec("emg/activation", ("ā",), ((148, 103, 189),))
VIEWER_LAG = Spec("latency/viewer", ("state → viewer",), ((23, 190, 207),))


def _latency_spec(role: str) -> Spec:
    what = "command age" if role == "follower" else "feedback age"
    rtt, age = (DOF_COLORS[0], DOF_COLORS[2]) if role == "follower" else (DOF_COLORS[1], DOF_COLORS[3])
    names = (f"{role} rtt p50", f"{role} rtt p99", f"{role} {what} p50", f"{role} {what} p99")
    return Spec(f"latency/{role}", names, (rtt, _lighter(rtt, 0.3), age, _lighter(age, 0.3)))


def _timing_spec(role: str) -> Spec:
    base, work = (DOF_COLORS[0], DOF_COLORS[4]) if role == "follower" else (DOF_COLORS[1], DOF_COLORS[5])
    names = (f"{role} period p50", f"{role} period p99", f"{role} work p99")
    return Spec(f"timing/{role}", names, (_lighter(base, 0.5), base, work))


STATUS_SPECS = {role: (_latency_spec(role), _timing_spec(role)) for role in ("follower", "master")}
#: The contact line is a constant: a sample every half second draws it.
CONTACT_LINE_EVERY_NS = 500_000_000
#: Live, F_r, K_r and K_s are sent when they change and at least once a second.
HOLD_EVERY_NS = 1_000_000_000


@dataclass
class _Held:
    """The identification values last sent for one series, when, and the newest state that still had them."""

    key: tuple
    values: list[float]
    sent_ns: int
    seen_ns: int


class RigView:
    """Feeds one Rerun recording stream from wire messages (see the module docstring)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        live: bool = True,
        window_s: float | None = 10.0,
        pose_hz: float = 30.0,
        series_hz: float | None = None,
        lag_clock: Callable[[], int] | None = None,
    ) -> None:
        self.rec = rec
        self.live = live
        self.window_s = window_s if live else None
        self.pose_period_ns = round(1e9 / pose_hz)
        self.series_period_ns = None if series_hz is None else round(1e9 / series_hz)
        self._kept: dict[str, int] = {}
        self._held: dict[str, _Held] = {}
        self.lag_clock = lag_clock
        self.device: str | None = None
        self.series = SeriesSet()
        self.events = EventDetector()
        self.lag = TimingStat("state_to_viewer")
        self.counts: dict[str, dict[str, int]] = {}
        self.foreign = 0
        self.poses = 0
        self._decoders: dict[int, wire.Decoder] = {}
        self._geometry: ModelGeometry | None = None
        self._colors: np.ndarray | None = None
        self._dof_map: DofMap | None = None
        self._ik: ArmIk | None = None
        self._tips: list[int] = []
        self._last_pose_t = -(1 << 62)
        self._last_contact_line = -(1 << 62)
        self._pending_lag: list[tuple[int, int]] = []  # (t_ns, send_ns) of follower states not yet handed over
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # ------------------------------------------------------------------ sink interface
    def write_sample(self, key: str, payload: bytes, log_time_ns: int) -> bool:
        """One payload received on ``key`` at ``log_time_ns`` (wall clock, ns); ``False`` if it was dropped."""
        parsed = keys.parse(key)
        spec = keys.STREAMS.get(parsed[2]) if parsed else None
        if parsed is None or spec is None:
            self.foreign += 1
            return False
        count = self.counts.setdefault(key, {"messages": 0, "invalid": 0})
        decoder = self._decoders.get(spec.msg_type)
        if decoder is None:
            decoder = self._decoders[spec.msg_type] = wire.Decoder(spec.msg_type)
        got = decoder.decode(payload)
        if got is None:
            count["invalid"] += 1
            return False
        count["messages"] += 1
        self.write_message(parsed[1], parsed[2], got[0], got[1], log_time_ns)
        return True

    def write_presence(self, rig: str, role: str, present: bool, log_time_ns: int) -> None:
        self.events.presence(log_time_ns, role, present)

    # ------------------------------------------------------------------ messages
    def write_message(self, role: str, stream: str, header: wire.Header, msg: wire.Message, t_ns: int) -> None:
        """A decoded message of ``stream`` published by ``role``."""
        if isinstance(msg, wire.HandStateMsg):
            self._hand_state(t_ns, header, msg)
        elif isinstance(msg, wire.HandCommandMsg):
            self.events.command(t_ns, msg)
            if self._keep("command", t_ns):
                self.series.add(COMMANDED, t_ns, msg.positions)
        elif isinstance(msg, wire.FeedbackMsg):
            self.events.feedback(t_ns, msg)
        elif isinstance(msg, wire.StatusMsg):
            self._status(t_ns, role, msg)
        elif isinstance(msg, wire.ArmStateMsg):
            self._arm_state(t_ns, header, msg)
        elif isinstance(msg, wire.ArmCommandMsg):
            if self._keep("arm_command", t_ns):
                self.series.add(ARM_TARGET, t_ns, msg.position)
                self.series.add(ARM_K_COMMANDED, t_ns, msg.stiffness[:3])
            if self.device == "arm":
                self.rec.set_time(TIMELINE, timestamp=np.datetime64(t_ns, "ns"))
                self.rec.log("follower/target", rr.Points3D([msg.position], radii=0.012, colors=[(60, 200, 255)]))
        elif isinstance(msg, wire.EmgStiffnessMsg):
            self.series.add(EMG, t_ns, (msg.activation,))
        # pings and pongs: counted in write_sample only

    def _use(self, device: str) -> None:
        """First state of a follower: compile its model, send its layout."""
        if self.device is not None:
            return
        self.device = device
        if device == "hand":
            model = hand_model()
            self._geometry = ModelGeometry(model)
            self._dof_map = DofMap(model)
            self._tips = [self._geometry.index(g) for g in FINGERTIP_GEOMS]
            blueprint = layout.hand_blueprint(self.window_s, live=self.live)
        else:
            model = arm_model()
            self._geometry = ModelGeometry(model)
            self._ik = ArmIk(model)
            blueprint = layout.arm_blueprint(self.window_s, live=self.live)
        self._colors = scene3d.base_colors(self._geometry)
        for entity, archetype in scene3d.shapes(self._geometry).items():
            self.rec.log(f"follower/model/{entity}", archetype, static=True)
        self.rec.send_blueprint(blueprint, make_active=True, make_default=True)

    def _add_when_changed(self, spec: Spec, t_ns: int, values: list[float]) -> None:
        """Identification figures hold for a whole grasp: a sample when they change, and one a second (so the
        line goes on); on a change the held value is first repeated at the previous state's time, so a hold
        shorter than a second still draws as a step, not a lone point. With ``live=False`` every sample."""
        if not self.live:
            self.series.add(spec, t_ns, values)
            return
        key = tuple("nan" if math.isnan(v) else v for v in values)
        held = self._held.get(spec.entity)
        if held is None or held.key != key or t_ns - held.sent_ns >= HOLD_EVERY_NS:
            if held is not None and held.key != key and held.seen_ns > held.sent_ns:
                self.series.add(spec, held.seen_ns, held.values)
            self.series.add(spec, t_ns, values)
            self._held[spec.entity] = _Held(key, values, t_ns, t_ns)
        else:
            held.seen_ns = t_ns

    def _keep(self, stream: str, t_ns: int) -> bool:
        """Whether this sample of a high-rate stream goes into the plots (all of them without ``series_hz``)."""
        if self.series_period_ns is None:
            return True
        if t_ns - self._kept.get(stream, -(1 << 62)) < self.series_period_ns:
            return False
        self._kept[stream] = t_ns
        return True

    def _pose_due(self, t_ns: int) -> bool:
        if t_ns - self._last_pose_t < self.pose_period_ns:
            return False
        self._last_pose_t = t_ns
        return True

    def _log_model(self, t_ns: int, qpos: np.ndarray, colors: np.ndarray) -> None:
        assert self._geometry is not None
        poses = self._geometry.pose(qpos)
        self.rec.set_time(TIMELINE, timestamp=np.datetime64(t_ns, "ns"))
        for entity, archetype in scene3d.placements(self._geometry, poses, colors).items():
            self.rec.log(f"follower/model/{entity}", archetype)
        self.poses += 1

    def _hand_state(self, t_ns: int, header: wire.Header, msg: wire.HandStateMsg) -> None:
        self._use("hand")
        self.events.follower_state(t_ns, msg)
        forces = msg.forces[:5]
        if self._keep("state", t_ns):
            add = self.series.add
            add(FORCES, t_ns, forces)
            if t_ns - self._last_contact_line >= CONTACT_LINE_EVERY_NS:
                self._last_contact_line = t_ns
                add(CONTACT_LINE, t_ns, (CONTACT_N,))
            add(MEASURED, t_ns, msg.positions)
            for spec, values in ((F_R, msg.f_ref), (K_R, msg.k_ref), (K_S, msg.k_s)):
                self._add_when_changed(spec, t_ns, _five(values))
        if self.lag_clock is not None:
            self._pending_lag.append((t_ns, header.send_ns))
        if self._pose_due(t_ns):
            assert self._dof_map is not None and self._colors is not None
            colors = self._colors.copy()
            for tip, force in zip(self._tips, forces, strict=True):
                if force >= CONTACT_N:
                    heat = min(1.0, 0.4 + 0.6 * force / FORCE_FULL_N)  # a touch shows at once, then deepens
                    colors[tip] = np.round(colors[tip] * (1 - heat) + _HOT * heat).astype(np.uint8)
            self._log_model(t_ns, self._dof_map.qpos(msg.positions), colors)

    def _arm_state(self, t_ns: int, header: wire.Header, msg: wire.ArmStateMsg) -> None:
        self._use("arm")
        self.events.follower_state(t_ns, msg)
        if self._keep("arm_state", t_ns):
            self.series.add(ARM_MEASURED, t_ns, msg.position)
            self.series.add(ARM_K, t_ns, msg.stiffness[:3])
            self.series.add(ARM_FORCE, t_ns, msg.wrench[:3])
        if self.lag_clock is not None:
            self._pending_lag.append((t_ns, header.send_ns))
        if self._pose_due(t_ns):
            assert self._ik is not None and self._colors is not None
            qpos = self._ik.solve(msg.position, msg.rotation)
            self._log_model(t_ns, qpos, self._colors)
            force = np.asarray(msg.wrench[:3])
            self.rec.log(
                "follower/wrench", rr.Arrows3D(origins=[msg.position], vectors=[force * 0.01], colors=[(255, 190, 40)])
            )

    def _status(self, t_ns: int, role: str, msg: wire.StatusMsg) -> None:
        self.events.status(t_ns, role, msg)
        specs = STATUS_SPECS.get(role)
        if specs is None:
            return
        latency, timing = specs
        self.series.add(latency, t_ns, [v / _US_PER_MS for v in (msg.rtt_p50, msg.rtt_p99, msg.age_p50, msg.age_p99)])
        self.series.add(timing, t_ns, (msg.period_p50, msg.period_p99, msg.work_p99))

    # ------------------------------------------------------------------ output
    def flush(self) -> int:
        """Send every batched sample, event and mode change; returns how many samples were sent."""
        events, modes = self.events.take()
        for e in events:
            self.rec.set_time(TIMELINE, timestamp=np.datetime64(e.t_ns, "ns"))
            self.rec.log("events", rr.TextLog(e.text, level=e.level))
        for m in modes:
            self.rec.set_time(TIMELINE, timestamp=np.datetime64(m.t_ns, "ns"))
            self.rec.log(m.entity, rr.StateChange(state=m.state))
        sent = self.series.flush(self.rec)
        if self._pending_lag and self.lag_clock is not None:
            now = self.lag_clock()
            for t_ns, send_ns in self._pending_lag:
                lag = now - send_ns
                self.lag.record(lag)
                self.series.add(VIEWER_LAG, t_ns, (lag / 1e6,))
            self._pending_lag.clear()
        return sent

    def summary(self) -> dict:
        lag = self.lag.snapshot()
        return {
            "device": self.device,
            "messages": sum(c["messages"] for c in self.counts.values()),
            "invalid": sum(c["invalid"] for c in self.counts.values()),
            "foreign": self.foreign,
            "poses": self.poses,
            "keys": dict(sorted(self.counts.items())),
            "lag_ms": {
                "count": lag.count,
                "p50": lag.p50 / 1e6 if lag.count else None,
                "p99": lag.p99 / 1e6 if lag.count else None,
                "max": lag.max / 1e6 if lag.count else None,
            },
        }
