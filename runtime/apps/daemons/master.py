"""The master daemon: glove → hand commands out, feedback → force feedback and vibration on the glove.

Tasks, in tick order, and the ports between them:

``link`` (every tick)
    take the follower's state (its mode; end-to-end glove → applied) and its newest feedback (→ ``feedback``
    port as a :class:`~teleimpedance.tasks.vibrotactile.HandFeedback`), answer pings, take pongs of our own
    pings (clock offset to the follower), poll presence.
``haptics`` (every tick, :class:`~teleimpedance.tasks.vibrotactile.GloveHaptics`)
    each new ``feedback`` value written to the glove: force feedback, a pulse per new vibration event (the first
    feedback only sets the baseline); end-to-end contact → vibration.
``glove`` (``transport.command_rate_hz``, :class:`~teleimpedance.tasks.glove_mapping.GloveOperator`)
    read the glove, sliding mean + scale transform → ``target`` port; the hand command published, stamped with
    the glove reading's time (``source_ns``).
``ping`` / ``status``
    pings for RTT and offset; the status message and one status line.

The grasp experiment runs the same ``glove`` and ``haptics`` objects, wired to the follower's tasks by ports.

What must hold: nothing blocks the loop; a glove that fails stops the commands (the follower's watchdog then
makes the hand safe) and the master reports mode ``error`` (:class:`~.master_authority.MasterAuthority`); on
stop the glove gets its safe command (brakes released, no vibration). Tick order: ``link`` before ``haptics``
(it writes the feedback port ``haptics`` takes); ``glove`` (the command group, phase 0) sends from what it read
itself. ``ping`` and the status job sit on ticks of their own (:meth:`~.base.Daemon.attach`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import Recent, StatusWriter, every, finite_or_none
from teleimpedance.runtime.apps.daemons.follower import CONTROL_MODES
from teleimpedance.runtime.apps.daemons.master_authority import MasterAuthority
from teleimpedance.runtime.apps.daemons.peer_mode import FollowerModeView
from teleimpedance.runtime.apps.daemons.status import LatencyStatus, LoopStatus, MasterDaemonStatus
from teleimpedance.runtime.hal import DataGlove
from teleimpedance.runtime.ports import Port
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.timing import TimingStat
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.latency import EndToEnd
from teleimpedance.tasks.glove_mapping import GloveMapper, GloveMappingParams, GloveOperator
from teleimpedance.tasks.vibrotactile import GloveHaptics, HandFeedback


def hand_feedback(msg: wire.FeedbackMsg) -> HandFeedback:
    """A follower's feedback message as the haptics task's input."""
    return HandFeedback(
        tuple(float(x) for x in msg.force_feedback),
        msg.contact,
        tuple(msg.vib_count),
        tuple(float(x) for x in msg.vib_amplitude),
        tuple(float(x) for x in msg.vib_duration),
        tuple(msg.vib_onset_ns),
    )


@dataclass(slots=True)
class MasterLatency(LatencyStatus):
    glove_to_applied_p50_ms: float | None = None
    glove_to_applied_p99_ms: float | None = None
    contact_to_vibration_p50_ms: float | None = None


@dataclass(slots=True)
class MasterStatus(MasterDaemonStatus):
    """The hand master's status (the JSON ``status`` event, the status line and the status message)."""

    wire_role: ClassVar[wire.Role] = wire.Role.MASTER

    rig: str
    mode: str
    error: str
    control_mode: str
    follower_present: bool
    follower_mode: str | None
    follower_reason: str
    t_ns: int
    commands_sent: int
    send_failures: int
    follower_applied_seq: int
    follower_forces_n: list[float] | None
    force_feedback: list[float] | None
    feedback_received: int
    glove_writes: int
    vibration_pulses: int
    glove_errors: int
    bad_payloads: dict[str, int]
    latency: MasterLatency
    loop: LoopStatus
    role: str = "master"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0

    def line(self) -> str:
        lat = self.latency

        def ms(v):
            return "-" if v is None else f"{v:.2f}"

        ffb = " ".join(f"{x:.2f}" for x in self.force_feedback) if self.force_feedback else "-"
        return (
            f"master {self.rig} {self.mode} {self.control_mode} | follower "
            f"{'up' if self.follower_present else 'down'} {self.follower_mode or '-'} | sent "
            f"{self.commands_sent} applied #{self.follower_applied_seq} | ffb [{ffb}] | pulses "
            f"{self.vibration_pulses} | rtt p50 {ms(lat.rtt_p50_ms)} ms, glove→applied p50 "
            f"{ms(lat.glove_to_applied_p50_ms)} ms, contact→vib {ms(lat.contact_to_vibration_p50_ms)} ms"
            f" | overruns {self.loop.overruns}"
        )


class MasterDaemon(Daemon):
    role, peer = "master", "follower"

    def __init__(
        self,
        rig,
        glove: DataGlove,
        hand_limits,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.master
        self.glove = self.devices.adopt(glove)
        self.cmd_out = transport.outlet("command")
        self.state_in = transport.inlet("state", "follower")
        self.feedback_in = transport.inlet("feedback", "follower")
        self._open_link(self.state_in, self.feedback_in)
        self.authority = MasterAuthority(self.devices, self.note, clock)
        lower, upper = hand_limits
        mapper = GloveMapper(
            lower,
            upper,
            GloveMappingParams(
                window=cfg.glove_window,
                glove_open_rad=tuple(cfg.glove_open_rad),
                glove_closed_rad=tuple(cfg.glove_closed_rad),
            ),
        )
        self.glove_task = GloveOperator(glove, mapper, authority=self.authority, mode=cfg.control_mode)
        self._target = self.glove_task.target.reader()
        self.feedback: Port[HandFeedback] = Port("feedback")
        self.haptics = GloveHaptics(glove, self.feedback, authority=self.authority, clock=clock)
        self._pulse = self.haptics.pulse.reader()
        self.e2e = EndToEnd()
        self.start_ns = clock()
        self.follower = FollowerModeView(self.note)
        self.follower_state: wire.HandStateMsg | None = None
        self.glove_to_applied = self.windows.add(Recent(256), 50, 99)
        self.contact_to_vibration = self.windows.add(Recent(64), 50)
        self.state_age = TimingStat("state_age")

    def _tasks(self, base_hz: float) -> list:
        return [
            (FunctionTask("link", self.link_step), None),
            (FunctionTask("haptics", self.haptics_step), None),
            (
                FunctionTask("glove", self.glove_step),
                every(base_hz, self.tc.command_rate_hz, "transport.command_rate_hz"),
            ),
        ]

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self.begin_tick(period_s)
        offset = self.link.pinger.sync.offset_ns  # follower clock − master clock
        for r in self.state_in.poll():
            msg = r.msg
            if r.order.accepted:  # the follower's clock offset is that of the source of its states, once it pongs
                self.link.pinger.adopt_peer(r.header.source, now)
            self.state_age.record(r.age_ns)
            self.follower_state = msg
            if msg.cmd_source_ns >= self.start_ns:  # one of our commands (not a previous master's)
                v = self.e2e.on_state(msg.cmd_seq, msg.cmd_source_ns, msg.cmd_applied_ns, offset)
                if v is not None:
                    self.glove_to_applied.add(v)
            self.follower.on_state(msg.mode, msg.safe_reason, now)
        newest = None
        for r in self.feedback_in.poll():
            newest = r
        if newest is not None:
            self.feedback.write(hand_feedback(newest.msg), now)
        self.follower.on_presence(self.link.serve(now), now)
        self.follower.check(now)

    def haptics_step(self, now: int, period_s: float) -> None:
        self.haptics.step(now, period_s)
        onsets = self._pulse.take()
        if onsets is not None:
            offset = self.link.pinger.sync.offset_ns
            for onset in onsets:
                value = self.e2e.on_vibration(onset, self.haptics.pulse.stamp_ns, offset) if onset else None
                if value is not None:
                    self.contact_to_vibration.add(value)

    def glove_step(self, now: int, period_s: float) -> None:
        self.glove_task.step(now, period_s)
        target = self._target.take()
        if target is not None:
            self.cmd_out.send(
                wire.HandCommandMsg(
                    positions=target.positions, mode=CONTROL_MODES[target.mode], source_ns=target.source_ns
                )
            )
            self.work_done()

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> str:
        return self.authority.name

    @property
    def error(self) -> str:
        return self.devices.error

    def status(self) -> MasterStatus:
        fs = self.follower_state
        fb = self.haptics.newest
        g2a_p50, g2a_p99 = self.windows.ms(self.glove_to_applied, 50, 99)
        return MasterStatus(
            rig=self.t.rig,
            mode=self.mode,
            error=self.error,
            control_mode=self.cfg.control_mode,
            follower_present=self.link.peer_present(),
            follower_mode=self.follower.mode_name,
            follower_reason=self.follower.reason_name,
            t_ns=self.clock(),
            commands_sent=self.cmd_out.sent,
            send_failures=self.send_failures(),
            follower_applied_seq=fs.cmd_seq if fs else 0,
            follower_forces_n=[round(float(x), 4) for x in fs.forces] if fs else None,
            force_feedback=[round(float(x), 4) for x in fb.force_feedback] if fb else None,
            feedback_received=self.feedback_in.decoder.decoded,
            glove_writes=self.haptics.writes,
            vibration_pulses=self.haptics.pulses,
            glove_errors=self.authority.errors(self.glove),
            bad_payloads=self.bad_payloads(),
            latency=MasterLatency(
                **self.link_latency(),
                glove_to_applied_p50_ms=g2a_p50,
                glove_to_applied_p99_ms=g2a_p99,
                contact_to_vibration_p50_ms=self.windows.ms(self.contact_to_vibration, 50)[0],
            ),
            loop=self.loop_status(),
        )

    def _latency_histograms(self) -> dict:
        return {
            "state_age": self.state_age,
            "glove_to_applied": self.e2e.glove_to_applied,
            "contact_to_vibration": self.e2e.contact_to_vibration,
        }

    def summary(self) -> dict:
        """Everything for the end-of-run report (histogram percentiles; call off the loop)."""
        s = super().summary()
        s["latency_ms"]["offset_error_bound_ns"] = finite_or_none(self.link.pinger.sync.error_bound_ns())
        return s

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """The glove deactivated (its safe command: no force, no vibration) and finalized. Never raises."""
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> MasterDaemon:
    """The hand master of the daemon table (:mod:`.table`)."""
    return MasterDaemon(rig, devices[0], (rig.master.hand_lower_rad, rig.master.hand_upper_rad), transport, **kw)
