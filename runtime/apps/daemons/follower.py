"""The follower daemon: the 1 kHz hand loop behind the zenoh link.

Tasks, in tick order (rates from the rig file), and the ports between them:

``link`` (every tick, :class:`~.follower_link.FollowerLink`)
    pongs and presence (master gone → safe at once), then the command ring drained into the watchdog (the newest
    accepted command → ``target`` port as a :class:`~teleimpedance.tasks.hand_control.HandTarget`), then the
    watchdog's check: :class:`~.safety.FollowerSafety` sets the mode.
``hand`` (every tick, :class:`~teleimpedance.tasks.hand_control.HandControl`)
    read the hand; :class:`~teleimpedance.tasks.hand_pipeline.HandPipeline` (target filter, contact,
    identification, DCP, impedance) towards the target; write its command when active, the latched safe command
    when safe, nothing in error → ``state`` / ``result`` / ``sent`` / ``applied`` ports.
``contact_feedback`` (every tick, :class:`~teleimpedance.tasks.vibrotactile.ContactFeedback`)
    ``result`` → ``feedback`` port: a pulse on the tick of a contact onset, force levels every feedback period.
``state`` (``transport.state_rate_hz``) / ``feedback`` (every tick: each new ``feedback`` port value)
    the hand state and the feedback messages.
``ping`` / ``status``
    pings for RTT and clock offset; the status message and one status line (spread over several ticks).

The grasp experiment and HIL run the same ``hand`` and ``contact_feedback`` objects, fed by a scripted operator
instead of the link.

What must hold:
- Tick order: ``link`` before ``hand`` (the target and the mode are this tick's), ``hand`` before
  ``contact_feedback`` and ``state`` (they read its ports), ``contact_feedback`` before ``feedback`` (which sends
  what it wrote this tick). The slow groups (``state``, the periodic ``feedback`` write, ``ping``, the status job)
  sit on their own ticks (:meth:`~.base.Daemon.attach`); a phase only picks the tick, never the order in it.
- Only the loop thread runs Python; nothing here blocks; a bad payload is counted and dropped; a hand that
  fails puts the follower in mode ``error`` (its safe action runs) and the loop keeps publishing.
- The hand is in its safe state (``[follower] safe_mode``) within timeout + one tick of the newest command;
  control resumes only per the watchdog's rule.
- On stop (Ctrl-C, SIGTERM, duration) the hand goes safe, a last state with mode ``safe`` (reason
  ``stopping``) is published, and the timing table is printed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import StatusWriter, every, finite_or_none
from teleimpedance.runtime.apps.daemons.follower_link import FollowerLink
from teleimpedance.runtime.apps.daemons.intake import CommandIntake
from teleimpedance.runtime.apps.daemons.safety import FollowerSafety
from teleimpedance.runtime.apps.daemons.status import DaemonStatus, LatencyStatus, LoopStatus
from teleimpedance.runtime.hal import DexterousHand
from teleimpedance.runtime.ports import Mode
from teleimpedance.runtime.rate_groups import RateGroup
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.watchdog import CommandWatchdog
from teleimpedance.tasks.hand_control import HandControl, HandTarget
from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams
from teleimpedance.tasks.vibrotactile import ContactFeedback, HandFeedback, VibrotactileParams

PIPELINE_MODES = {
    wire.ControlMode.POSITION: "position",
    wire.ControlMode.FIXED_IMPEDANCE: "fixed",
    wire.ControlMode.ADAPTIVE_IMPEDANCE: "adaptive",
}
CONTROL_MODES = {name: mode for mode, name in PIPELINE_MODES.items()}


def hand_target(msg: wire.HandCommandMsg) -> HandTarget:
    """A master's hand command as the hand task's target."""
    return HandTarget(
        msg.positions,
        PIPELINE_MODES[wire.ControlMode(msg.mode)],
        msg.max_forces,
        msg.torques,
        msg.speeds,
        msg.source_ns,
    )


_ZEROS6 = (0.0,) * 6


def feedback_message(fb: HandFeedback) -> wire.FeedbackMsg:
    return wire.FeedbackMsg(
        force_feedback=fb.force_feedback,
        contact=fb.contact,
        vib_count=fb.vib_count,
        vib_amplitude=fb.vib_amplitude,
        vib_duration=fb.vib_duration,
        vib_onset_ns=fb.vib_onset_ns,
    )


@dataclass(slots=True)
class FollowerLatency(LatencyStatus):
    command_age_p50_ms: float | None = None
    command_age_p99_ms: float | None = None


@dataclass(slots=True)
class HandReport:
    forces_n: list[float]
    contact: list[bool]
    identified: bool
    F_r: float | None
    K_r: float | None
    contact_onsets: int
    errors: int
    error: str
    faults: dict[str, int]


@dataclass(slots=True)
class FollowerStatus(DaemonStatus):
    """The hand follower's status (the JSON ``status`` event, the status line and the status message)."""

    wire_role: ClassVar[wire.Role] = wire.Role.FOLLOWER

    rig: str
    mode: str
    reason: str
    control_mode: str
    master_present: bool
    t_ns: int
    mode_since_ns: int
    commands: dict[str, Any]
    watchdog: dict[str, Any]
    bad_payloads: dict[str, int]
    hand: HandReport
    vibration_pulses: int
    latency: FollowerLatency
    loop: LoopStatus
    published: dict[str, int]
    send_failures: int
    role: str = "follower"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0

    def as_dict(self) -> dict[str, Any]:
        d = DaemonStatus.as_dict(self)
        return {"role": d.pop("role"), **d}

    def wire_mode(self) -> int:
        return int(wire.FollowerMode[self.mode.upper()])

    def peer_present(self) -> bool:
        return self.master_present

    def loop_status(self) -> LoopStatus:
        return self.loop

    def latency_status(self) -> LatencyStatus:
        return self.latency

    def command_age_ms(self) -> tuple[float | None, float | None]:
        return self.latency.command_age_p50_ms, self.latency.command_age_p99_ms

    def line(self) -> str:
        c, lat, loop = self.commands, self.latency, self.loop
        rtt = "-" if lat.rtt_p50_ms is None else f"{lat.rtt_p50_ms:.2f}"
        age = "-" if lat.command_age_p50_ms is None else f"{lat.command_age_p50_ms:.2f}"
        forces = " ".join(f"{f:.2f}" for f in self.hand.forces_n[:5])
        return (
            f"follower {self.rig} {self.mode:>6} ({self.reason}) {self.control_mode} | master "
            f"{'up' if self.master_present else 'down'} | cmds {c['received']} bad {c['bad']} gaps {c['gaps']} "
            f"reord {c['reordered']} | trips {self.watchdog['trips']} | rtt p50 {rtt} ms, age p50 {age} ms | "
            f"F [{forces}] N | pulses {self.vibration_pulses} | overruns {loop.overruns}"
        )


class FollowerDaemon(Daemon):
    role, peer = "follower", "master"

    def __init__(
        self,
        rig,
        hand: DexterousHand,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.follower
        self.hand = self.devices.adopt(hand)
        hand.safe_mode = cfg.safe_mode
        self.cmd_in = transport.inlet("command", "master")
        self.state_out = transport.outlet("state")
        self.feedback_out = transport.outlet("feedback")
        link = self._open_link(self.cmd_in)
        self.wd = CommandWatchdog(cfg.command_timeout_ns(self.tc), cfg.resume_commands)
        self.safety = FollowerSafety(self.wd, self.devices, self.note, safe_on_master_gone=cfg.safe_on_master_gone)
        self.intake = CommandIntake(self.cmd_in, self.wd, link.pinger, hand_target)
        self.windows.add(self.intake.cmd_age, 50, 99)
        self.follower_link = FollowerLink(link, self.intake, self.safety, self.begin_tick)
        pipeline = HandPipeline(
            hand.limits.lower,
            hand.limits.upper,
            HandPipelineParams(mode="position", resume_rate_rad_s=cfg.resume_rate_rad_s),
            torque_capable="torque" in hand.capabilities,
        )
        self.hand_task = HandControl(hand, pipeline, target=self.intake.target, authority=self.safety, clock=clock)
        self.contact_feedback = ContactFeedback(
            self.hand_task.result,
            VibrotactileParams(
                amplitude=cfg.vibration_amplitude,
                duration_s=cfg.vibration_duration_s,
                feedback_full_scale_N=cfg.feedback_full_scale_n,
            ),
        )
        self._feedback = self.contact_feedback.feedback.reader()

    def _tasks(self, base_hz: float) -> list:
        self.contact_feedback.every = round(
            base_hz / every(base_hz, self.tc.feedback_rate_hz, "transport.feedback_rate_hz")
        )
        return [
            (self.follower_link, None),
            (self.control(self.hand_task), None),
            (self.contact_feedback, None),
            (FunctionTask("state", self.state_step), every(base_hz, self.tc.state_rate_hz, "transport.state_rate_hz")),
            (FunctionTask("feedback", self.feedback_step), None),
        ]

    def _counted_groups(self, base_hz: float) -> list[RateGroup]:
        every_ticks = self.contact_feedback.every
        return [RateGroup("feedback", every_ticks)] if every_ticks > 1 else []

    def _place_counted_groups(self, phases: dict[str, int], tick: Callable[[], int]) -> None:
        self.contact_feedback.phase = phases.get("feedback", 0)
        self.contact_feedback.tick = tick

    # ------------------------------------------------------------------ tasks
    def state_step(self, now: int, period_s: float) -> None:
        self.state_out.send(self.state_message())

    def feedback_step(self, now: int, period_s: float) -> None:
        fb = self._feedback.take()
        if fb is not None:
            self.feedback_out.send(feedback_message(fb))

    def state_message(self) -> wire.HandStateMsg:
        task = self.hand_task
        st, r, sent = task.state.value, task.result.value, task.sent.value
        control_mode = CONTROL_MODES[task.pipeline.mode]
        if st is None:
            positions, velocities, forces = self.hand.limits.lower, _ZEROS6, _ZEROS6
            stamp, flags = 0, 0
        else:
            positions, velocities, forces, stamp, flags = st.positions, st.velocities, st.forces, st.stamp_ns, st.flags
        contact = 0
        f_ref = k_ref = k_s = None
        if r is not None:
            for i, c in enumerate(r.contact.tolist()):
                if c:
                    contact |= 1 << i
            if r.identified:
                f_ref, k_ref = (float(r.F_r),) * 6, (float(r.K_r),) * 6  # tuples: packed as they are
            if control_mode != wire.ControlMode.POSITION:
                k_s = r.k_s
        torques = sent.torques if sent is not None and sent.torques is not None else None
        return wire.HandStateMsg(
            positions=positions,
            velocities=velocities,
            forces=forces,
            stamp_ns=stamp,
            control_mode=control_mode,
            contact=contact,
            hand_flags=flags,
            torques=torques,
            f_ref=f_ref,
            k_ref=k_ref,
            k_s=k_s,
            **self.follower_link.state_fields(task.applied.stamp_ns, self.scheduler),
        )

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> Mode:
        return self.safety.mode

    @property
    def error(self) -> str:
        return self.devices.error

    def status(self) -> FollowerStatus:
        task, link = self.hand_task, self.follower_link
        st, r = task.state.value, task.result.value
        forces = st.forces if st is not None else np.zeros(6)
        age_p50, age_p99 = self.windows.ms(self.intake.cmd_age, 50, 99)
        return FollowerStatus(
            rig=self.t.rig,
            mode=link.mode_name(),
            reason=link.reason_name(),
            control_mode=task.pipeline.mode,
            master_present=self.link.peer_present(),
            t_ns=self.clock(),
            mode_since_ns=self.safety.since_ns,
            commands=link.commands_status(
                sources=self.wd.seq.sources,
                newest_seq=self.intake.seq,
                newest_recv_ns=self.intake.recv_ns,
                newest_applied_ns=task.applied.stamp_ns,
            ),
            watchdog=link.watchdog_status(),
            bad_payloads=self.bad_payloads(),
            hand=HandReport(
                forces_n=[round(float(x), 4) for x in forces],
                contact=[bool(x) for x in r.contact] if r is not None else [False] * 5,
                identified=bool(r.identified) if r is not None else False,
                F_r=finite_or_none(r.F_r) if r is not None else None,
                K_r=finite_or_none(r.K_r) if r is not None else None,
                contact_onsets=task.pipeline.contact.onsets,
                errors=task.errors,
                error=self.devices.error,
                faults=dict(self.hand.faults),
            ),
            vibration_pulses=self.contact_feedback.pulses,
            latency=FollowerLatency(**self.link_latency(), command_age_p50_ms=age_p50, command_age_p99_ms=age_p99),
            loop=self.loop_status(),
            published=self.published(),
            send_failures=self.send_failures(),
        )

    def summary(self) -> dict:
        """Everything for the end-of-run report (histogram percentiles; call off the loop)."""
        s = super().summary()
        report = getattr(self.hand, "report", None)  # device-specific results, e.g. a sim's grasp episodes
        if callable(report):
            s["device_report"] = report()
        return s

    def _latency_histograms(self) -> dict:
        return {"command_age": self.cmd_in.age}

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """Safe state, one last state message (mode ``safe``, reason ``stopping``), the hand deactivated and
        finalized. Never raises."""
        now = self.clock()
        self.safety.stopping(now)
        if self.safety.mode != wire.FollowerMode.ERROR:
            try:
                self.hand_task.hold_safe(now)
            except Exception as exc:
                self.devices.problem(self.hand, "safe command at stop", exc)
        self.state_out.send(self.state_message())  # Outlet.send never raises
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> FollowerDaemon:
    """The hand follower of the daemon table (:mod:`.table`)."""
    return FollowerDaemon(rig, devices[0], transport, **kw)
