"""The master daemon: glove → hand commands out, feedback → force feedback and vibration on the glove.

Tasks, in tick order:

``link`` (every tick)
    take the follower's state (its mode; end-to-end glove → applied), feedback (force-feedback levels written
    to the glove at once, a vibration pulse per new event; end-to-end contact → vibration), answer pings, take
    pongs of our own pings (clock offset to the follower), poll presence.
``glove`` (``transport.command_rate_hz``)
    read the glove, :class:`~teleimpedance.tasks.glove_mapping.GloveMapper` (sliding mean + scale transform),
    publish the hand command stamped with the glove reading's time (``source_ns``).
``ping`` / ``status``
    pings for RTT and offset; the status message and one status line.

What must hold: nothing blocks the loop; the first feedback message only sets the vibration baseline (no
pulse for events that happened before we listened); a glove that fails stops the commands (the follower's
watchdog then makes the hand safe) and the master reports mode ``error``; on stop the glove gets its safe
command (brakes released, no vibration).
"""
from __future__ import annotations

import math
import time

import numpy as np

from teleimpedance.tasks.glove_mapping import GloveMapper, GloveMappingParams

from ..hal.errors import DeviceError
from ..hal.glove import VIBRATION_LOCATIONS, GloveCommand, Vibration
from ..timing import TimingStat
from ..transport import keys, wire
from ..transport.latency import EndToEnd, Pinger, respond, summary_ms
from .common import EventOut, Recent, StatusWriter, every, finite_or_none
from .follower import _Task

CONTROL_MODES = {"position": wire.ControlMode.POSITION, "fixed": wire.ControlMode.FIXED_IMPEDANCE,
                 "adaptive": wire.ControlMode.ADAPTIVE_IMPEDANCE}


class MasterDaemon:
    def __init__(self, rig, glove, hand_limits, transport, *, clock=time.monotonic_ns,
                 out: StatusWriter | None = None, json_status: bool = False) -> None:
        self.rig = rig
        self.cfg = rig.master
        self.tc = rig.transport
        self.glove = glove
        self.t = transport
        self.clock = clock
        self.out = out
        self.json_status = json_status
        self.note = EventOut(out, json_status, "master")
        self.control_mode = CONTROL_MODES[self.cfg.control_mode]
        lower, upper = hand_limits
        self.mapper = GloveMapper(lower, upper, GloveMappingParams(
            window=self.cfg.glove_window, glove_open_rad=tuple(self.cfg.glove_open_rad),
            glove_closed_rad=tuple(self.cfg.glove_closed_rad)))
        t = transport
        self.cmd_out = t.outlet("command")
        self.ping_out = t.outlet("ping")
        self.pong_out = t.outlet("pong")
        self.status_out = t.outlet("status")
        self.state_in = t.inlet("state", "follower")
        self.feedback_in = t.inlet("feedback", "follower")
        self.ping_in = t.inlet("ping", "*", key=f"{keys.PREFIX}/{t.rig}/*/ping")
        self.pong_in = t.inlet("pong", "follower")
        t.announce()
        self.presence = t.presence()
        self.pinger = Pinger(t.source)
        self.e2e = EndToEnd()
        self.start_ns = clock()
        self.mode = "running"
        self.error = ""
        self.follower_mode: int | None = None
        self.follower_reason = 0
        self.follower_state: wire.HandStateMsg | None = None
        self.feedback: wire.FeedbackMsg | None = None
        self._vib_seen: tuple[int, ...] | None = None
        self.pulses = 0
        self.glove_writes = 0
        self.glove_errors = 0
        self.rtt_recent = Recent(256)
        self.glove_to_applied = Recent(256)
        self.contact_to_vibration = Recent(64)
        self.state_age = TimingStat("state_age")
        self.scheduler = None
        self.periods = Recent(1000)  # link task's measured period, ns
        self.work = Recent(1000)  # link start → end of the control task, ns
        self._tick_start = 0

    def attach(self, scheduler) -> None:
        self.scheduler = scheduler
        base = scheduler.rate_hz
        scheduler.add_task(_Task("link", self.link_step))
        scheduler.add_task(_Task("glove", self.glove_step), every(base, self.tc.command_rate_hz, "transport.command_rate_hz"))
        if self.tc.ping_rate_hz > 0:
            scheduler.add_task(_Task("ping", self.ping_step), every(base, self.tc.ping_rate_hz, "transport.ping_rate_hz"))
        scheduler.add_task(_Task("status", self.status_step),
                           every(base, self.rig.scheduler.status_hz, "scheduler.status_hz"))
        scheduler.attach_devices([self.glove])

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self._tick_start = self.clock()
        self.periods.add(int(period_s * 1e9))
        offset = self.pinger.sync.offset_ns  # follower clock − master clock
        for r in self.state_in.poll():
            msg = r.msg
            self.state_age.record(r.recv_ns - (r.header.send_ns - offset))
            self.follower_state = msg
            if msg.cmd_source_ns >= self.start_ns:  # one of our commands (not a previous master's)
                v = self.e2e.on_state(msg.cmd_seq, msg.cmd_source_ns, msg.cmd_applied_ns, offset)
                if v is not None:
                    self.glove_to_applied.add(v)
            if msg.mode != self.follower_mode or msg.safe_reason != self.follower_reason:
                self.follower_mode, self.follower_reason = msg.mode, msg.safe_reason
                mode, reason = wire.FollowerMode(msg.mode).name.lower(), wire.SafeReason(msg.safe_reason).name.lower()
                self.note("follower_mode", f"follower is {mode} ({reason})", mode=mode, reason=reason, t_ns=now)
        newest = None
        for r in self.feedback_in.poll():
            newest = r
        if newest is not None:
            self._apply_feedback(newest.msg, offset)
        for r in self.ping_in.poll():
            if r.header.source != self.t.source:
                self.pong_out.send(respond(r.header, r.recv_ns))
        for r in self.pong_in.poll():
            rtt = self.pinger.on_pong(r.header, r.msg, r.recv_ns)
            if rtt is not None:
                self.rtt_recent.add(rtt)
                self.state_in.offset_ns = self.feedback_in.offset_ns = self.pinger.sync.offset_ns
        for ev in self.presence.poll():
            self.note("presence", f"{ev.role} {'appeared' if ev.present else 'disappeared'}", role=ev.role,
                      present=ev.present, t_ns=now)

    def _apply_feedback(self, fb: wire.FeedbackMsg, offset: int) -> None:
        self.feedback = fb
        if self.mode == "error":
            return
        vibration = {}
        new_events = []
        if self._vib_seen is not None:
            for i, (count, seen) in enumerate(zip(fb.vib_count, self._vib_seen)):
                if count != seen:
                    vibration[VIBRATION_LOCATIONS[i]] = Vibration(float(fb.vib_amplitude[i]), float(fb.vib_duration[i]))
                    new_events.append(fb.vib_onset_ns[i])
        self._vib_seen = fb.vib_count
        try:
            self.glove.write(GloveCommand(fb.force_feedback, vibration))
        except DeviceError as exc:
            self._glove_failed(str(exc))
            return
        applied = self.clock()
        self.glove_writes += 1
        for onset in new_events:
            self.pulses += 1
            if onset:
                self.contact_to_vibration.add(self.e2e.on_vibration(onset, applied, offset))

    def _glove_failed(self, reason: str) -> None:
        self.glove_errors += 1
        self.error = reason
        try:
            self.glove.fail(reason)
        except Exception:
            pass
        self.mode = "error"
        self.note("mode", f"glove failed, commands stopped: {reason}", mode="error", reason=reason,
                  t_ns=self.clock())

    def glove_step(self, now: int, period_s: float) -> None:
        if self.mode == "error":
            return  # no commands: the follower's watchdog makes the hand safe
        try:
            g = self.glove.read()
        except DeviceError as exc:
            self._glove_failed(str(exc))
            return
        target = self.mapper.update(g.flexion)
        self.cmd_out.send(wire.HandCommandMsg(positions=target, mode=self.control_mode, source_ns=g.stamp_ns))
        self.work.add(self.clock() - self._tick_start)

    def ping_step(self, now: int, period_s: float) -> None:
        self.ping_out.send(wire.PingMsg())

    def status_step(self, now: int, period_s: float) -> None:
        s = self.status()
        lat = s["latency"]
        self.status_out.send(wire.StatusMsg(
            role=wire.Role.MASTER, mode=0 if self.mode == "running" else 1,
            peer_present=self.presence.present("follower"), rate_hz=self.scheduler.rate_hz,
            ticks=self.scheduler.counters.ticks, overruns=self.scheduler.counters.overruns,
            bad_payloads=self.t.bad_payloads(), period_p50=s["loop"]["period_p50_us"],
            period_p99=s["loop"]["period_p99_us"], period_max=s["loop"]["period_max_us"],
            work_p99=s["loop"]["work_p99_us"],
            rtt_p50=(lat["rtt_p50_ms"] or math.nan) * 1e3, rtt_p99=(lat["rtt_p99_ms"] or math.nan) * 1e3,
            offset_ns=self.pinger.sync.offset_ns))
        if self.out is not None:
            if self.json_status:
                self.out.event("status", **s)
            else:
                self.out.line(self.status_line(s))

    # ------------------------------------------------------------------ reading
    def status(self) -> dict:
        c = self.scheduler.counters
        tick = self.scheduler.tick_timing
        p50, p99 = self.periods.percentiles_ns(50, 99)
        fs = self.follower_state
        fb = self.feedback
        return {
            "role": "master", "rig": self.t.rig, "mode": self.mode, "error": self.error,
            "control_mode": self.cfg.control_mode, "follower_present": self.presence.present("follower"),
            "follower_mode": None if self.follower_mode is None else wire.FollowerMode(self.follower_mode).name.lower(),
            "follower_reason": wire.SafeReason(self.follower_reason).name.lower(),
            "t_ns": self.clock(),
            "commands_sent": self.cmd_out.sent, "send_failures": sum(o.failed for o in self.t.outlets),
            "follower_applied_seq": fs.cmd_seq if fs else 0,
            "follower_forces_n": [round(float(x), 4) for x in fs.forces] if fs else None,
            "force_feedback": [round(float(x), 4) for x in fb.force_feedback] if fb else None,
            "feedback_received": self.feedback_in.decoder.decoded, "glove_writes": self.glove_writes,
            "vibration_pulses": self.pulses, "glove_errors": self.glove_errors,
            "bad_payloads": {i.key: i.dropped for i in self.t.inlets},
            "latency": {
                "rtt_p50_ms": finite_or_none(self.rtt_recent.ms(50)), "rtt_p99_ms": finite_or_none(self.rtt_recent.ms(99)),
                "pongs": self.pinger.pongs, "offset_ns": self.pinger.sync.offset_ns,
                "glove_to_applied_p50_ms": finite_or_none(self.glove_to_applied.ms(50)),
                "glove_to_applied_p99_ms": finite_or_none(self.glove_to_applied.ms(99)),
                "contact_to_vibration_p50_ms": finite_or_none(self.contact_to_vibration.ms(50)),
            },
            "loop": {"ticks": c.ticks, "overruns": c.overruns, "missed_deadlines": c.missed_deadlines,
                     "period_p50_us": p50 * 1e-3, "period_p99_us": p99 * 1e-3,
                     "period_max_us": tick.period.max * 1e-3, "lateness_max_us": tick.lateness.max * 1e-3,
                     "work_p99_us": self.work.us(99)},
        }

    def summary(self) -> dict:
        """Everything for the end-of-run report (histogram percentiles; call off the loop)."""
        s = self.status()
        p = self.pinger
        s["latency_ms"] = {
            "rtt": summary_ms(p.rtt), "one_way_forward": summary_ms(p.forward),
            "one_way_backward": summary_ms(p.backward), "state_age": summary_ms(self.state_age),
            "glove_to_applied": summary_ms(self.e2e.glove_to_applied),
            "contact_to_vibration": summary_ms(self.e2e.contact_to_vibration),
            "offset_ns": p.sync.offset_ns, "offset_error_bound_ns": finite_or_none(p.sync.error_bound_ns()),
        }
        return s

    @staticmethod
    def status_line(s: dict) -> str:
        lat = s["latency"]

        def ms(v):
            return "-" if v is None else f"{v:.2f}"

        ffb = " ".join(f"{x:.2f}" for x in s["force_feedback"]) if s["force_feedback"] else "-"
        return (f"master {s['rig']} {s['mode']} {s['control_mode']} | follower "
                f"{'up' if s['follower_present'] else 'down'} {s['follower_mode'] or '-'} | sent "
                f"{s['commands_sent']} applied #{s['follower_applied_seq']} | ffb [{ffb}] | pulses "
                f"{s['vibration_pulses']} | rtt p50 {ms(lat['rtt_p50_ms'])} ms, glove→applied p50 "
                f"{ms(lat['glove_to_applied_p50_ms'])} ms, contact→vib {ms(lat['contact_to_vibration_p50_ms'])} ms"
                f" | overruns {s['loop']['overruns']}")

    def shutdown(self) -> None:
        """Glove to its safe command (brakes off, no vibration), deactivated and finalized. Never raises."""
        try:
            if self.glove.state == "active":
                self.glove.deactivate()
        except Exception:
            pass
        try:
            self.glove.finalize()
        except Exception:
            pass
