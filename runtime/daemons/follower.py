"""The follower daemon: the 1 kHz hand loop behind the zenoh link.

Tasks, in tick order (each timed by the scheduler; rates from the rig file):

``link`` (every tick)
    drain the command ring (each decoded command offered to the :class:`CommandWatchdog`; the newest accepted
    one becomes the target), answer pings, take pongs of our own pings (clock offset to the master), poll
    presence (master gone → safe at once), then ``watchdog.update(now)``.
``hand`` (every tick)
    read the hand; run :class:`~teleimpedance.tasks.hand_pipeline.HandPipeline` (contact, identification, DCP,
    impedance) towards the target; write its command when active, the latched safe command when safe, nothing
    in error. Contact onsets become vibration events.
``state`` / ``feedback`` / ``ping`` / ``status``
    publish hand state, feedback, pings and the status message; the status task also writes one status line.

What must hold:
- Only the loop thread runs Python; nothing here blocks (zenoh puts use DROP, status lines use
  :class:`~.common.StatusWriter`); a bad payload is counted and dropped; a hand that fails puts the follower in
  mode ``error`` (its safe action runs) and the loop keeps publishing.
- The hand is in its safe state (``[follower] safe_mode``) within timeout + one tick of the newest command;
  control resumes only per the watchdog's rule. Entering the safe state latches one safe command (the hand's
  ``safe_command()`` at that moment) and writes it every tick.
- On stop (Ctrl-C, SIGTERM, duration) the hand goes safe, a last state with mode ``safe`` (reason
  ``stopping``) is published, and the timing table is printed.
"""
from __future__ import annotations

import math
import time

import numpy as np

from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams
from teleimpedance.tasks.vibrotactile import HAND_FINGER_LOCATION, HAND_TO_GLOVE_FINGER, VibrotactileParams, VibrotactileTrigger

from ..hal.errors import DeviceError
from ..hal.glove import VIBRATION_LOCATIONS
from ..hal.hand import HandCommand
from ..transport import keys, wire
from ..transport.latency import Pinger, respond
from ..transport.watchdog import CommandWatchdog
from .common import EventOut, Recent, StatusWriter, every, finite_or_none

PIPELINE_MODES = {wire.ControlMode.POSITION: "position", wire.ControlMode.FIXED_IMPEDANCE: "fixed",
                  wire.ControlMode.ADAPTIVE_IMPEDANCE: "adaptive"}
_LOCATION_INDEX = {loc: i for i, loc in enumerate(VIBRATION_LOCATIONS)}
_NAN6 = np.full(6, math.nan)


class _Task:
    __slots__ = ("name", "step")

    def __init__(self, name, fn) -> None:
        self.name = name
        self.step = fn


class FollowerDaemon:
    def __init__(self, rig, hand, transport, *, clock=time.monotonic_ns, out: StatusWriter | None = None,
                 json_status: bool = False) -> None:
        self.rig = rig
        self.cfg = rig.follower
        self.tc = rig.transport
        self.hand = hand
        self.t = transport
        self.clock = clock
        self.out = out
        self.json_status = json_status
        self.note = EventOut(out, json_status, "follower")
        hand.safe_mode = self.cfg.safe_mode
        self.wd = CommandWatchdog(self.cfg.command_timeout_ns(self.tc), self.cfg.resume_commands)
        self.pipeline = HandPipeline(hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="position"),
                                     torque_capable="torque" in hand.capabilities)
        self.trigger = VibrotactileTrigger(VibrotactileParams(
            amplitude=self.cfg.vibration_amplitude, duration_s=self.cfg.vibration_duration_s,
            feedback_full_scale_N=self.cfg.feedback_full_scale_n))
        # transport entities
        t = transport
        self.cmd_in = t.inlet("command", "master")
        self.ping_in = t.inlet("ping", "*", key=f"{keys.PREFIX}/{t.rig}/*/ping")
        self.pong_in = t.inlet("pong", "master")
        self.state_out = t.outlet("state")
        self.feedback_out = t.outlet("feedback")
        self.pong_out = t.outlet("pong")
        self.ping_out = t.outlet("ping")
        self.status_out = t.outlet("status")
        t.announce()
        self.presence = t.presence()
        self.pinger = Pinger(t.source)
        # control state
        self.mode = wire.FollowerMode.SAFE
        self.mode_since_ns = 0
        self.control_mode = wire.ControlMode.POSITION
        self.target: np.ndarray | None = None
        self.command: wire.HandCommandMsg | None = None
        self.cmd_seq = self.cmd_source_ns = self.cmd_recv_ns = self.cmd_applied_ns = 0
        self._pending_applied = False
        self.safe_command: HandCommand | None = None
        self.state = None
        self.sent: HandCommand | None = None
        self.result = None
        self.error = ""
        self.pulses = 0
        self.vib_count = [0] * len(VIBRATION_LOCATIONS)
        self.vib_amp = np.zeros(len(VIBRATION_LOCATIONS))
        self.vib_dur = np.zeros(len(VIBRATION_LOCATIONS))
        self.vib_onset = [0] * len(VIBRATION_LOCATIONS)
        self.presence_events: list[tuple[str, bool]] = []
        self.hand_errors = 0
        self.cmd_age = Recent(512)
        self.rtt_recent = Recent(256)
        self.scheduler = None
        self.periods = Recent(1000)  # link task's measured period, ns
        self.work = Recent(1000)  # link start → end of the control task, ns
        self._tick_start = 0

    # ------------------------------------------------------------------ build
    def attach(self, scheduler) -> None:
        """Add this daemon's tasks to ``scheduler`` (rates must divide its base rate)."""
        self.scheduler = scheduler
        base = scheduler.rate_hz
        scheduler.add_task(_Task("link", self.link_step))
        scheduler.add_task(_Task("hand", self.hand_step))
        scheduler.add_task(_Task("state", self.state_step), every(base, self.tc.state_rate_hz, "transport.state_rate_hz"))
        scheduler.add_task(_Task("feedback", self.feedback_step),
                           every(base, self.tc.feedback_rate_hz, "transport.feedback_rate_hz"))
        if self.tc.ping_rate_hz > 0:
            scheduler.add_task(_Task("ping", self.ping_step), every(base, self.tc.ping_rate_hz, "transport.ping_rate_hz"))
        scheduler.add_task(_Task("status", self.status_step),
                           every(base, self.rig.scheduler.status_hz, "scheduler.status_hz"))
        scheduler.attach_devices([self.hand])

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self._tick_start = self.clock()
        self.periods.add(int(period_s * 1e9))
        wd = self.wd
        newest = None
        for r in self.cmd_in.poll():
            self.cmd_age.add(r.recv_ns - (r.header.send_ns - self.cmd_in.offset_ns))
            if wd.offer(r.header.source, r.header.seq, now):
                newest = r
        for r in self.ping_in.poll():
            if r.header.source != self.t.source:
                self.pong_out.send(respond(r.header, r.recv_ns))
        for r in self.pong_in.poll():
            rtt = self.pinger.on_pong(r.header, r.msg, r.recv_ns)
            if rtt is not None:
                self.rtt_recent.add(rtt)
                self.cmd_in.offset_ns = self.pinger.sync.offset_ns
        for ev in self.presence.poll():
            self.presence_events.append((ev.role, ev.present))
            self.note("presence", f"{ev.role} {'appeared' if ev.present else 'disappeared'}", role=ev.role,
                      present=ev.present, t_ns=now)
            if ev.role == "master" and not ev.present and self.cfg.safe_on_master_gone:
                wd.force_safe(wire.SafeReason.MASTER_GONE, now)
        if newest is not None:
            msg = newest.msg
            self.command = msg
            self.target = msg.positions
            if msg.mode != self.control_mode:
                self.control_mode = wire.ControlMode(msg.mode)
                self.pipeline.set_mode(PIPELINE_MODES[self.control_mode])
            self.cmd_seq, self.cmd_source_ns, self.cmd_recv_ns = newest.header.seq, msg.source_ns, now
            self._pending_applied = True
        mode = wd.update(now) if self.mode != wire.FollowerMode.ERROR else wire.FollowerMode.ERROR
        if mode != self.mode:
            self._set_mode(mode, now)

    def _set_mode(self, mode, now: int) -> None:
        self.mode = mode
        self.mode_since_ns = now
        if mode == wire.FollowerMode.SAFE:
            self.safe_command = self.hand.safe_command()  # latched: the hold pose of this moment
        name = wire.FollowerMode(mode).name.lower()
        reason = wire.SafeReason(self.wd.reason).name.lower() if mode != wire.FollowerMode.ACTIVE else "none"
        self.note("mode", f"mode {name}" + (f" ({reason})" if mode != wire.FollowerMode.ACTIVE else ""),
                  mode=name, reason=reason, t_ns=now, last_command_ns=self.wd.last_recv_ns,
                  timeout_ns=self.wd.timeout_ns, command_source=self.wd.seq.source)

    def hand_step(self, now: int, period_s: float) -> None:
        if self.mode == wire.FollowerMode.ERROR:
            return
        hand = self.hand
        try:
            state = hand.read()
            self.state = state
            active = self.mode == wire.FollowerMode.ACTIVE
            if self.safe_command is None:
                self.safe_command = hand.safe_command()
            target = self.target if active and self.target is not None else self.safe_command.positions
            result = self.pipeline.update(state, target, now, period_s)
            self.result = result
            if active:
                if self.control_mode == wire.ControlMode.POSITION:
                    c = self.command
                    cmd = HandCommand(c.positions, c.max_forces, c.torques, c.speeds)
                else:
                    cmd = result.command
            else:
                cmd = self.safe_command
            self.sent = hand.write(cmd)
        except DeviceError as exc:
            self._hand_failed(str(exc), now)
            return
        if active and self._pending_applied:
            self.cmd_applied_ns = self.clock()
            self._pending_applied = False
        if result.events:
            self._vibration_events(self.trigger.update(result.events, result.forces))
        self.work.add(self.clock() - self._tick_start)

    def _hand_failed(self, reason: str, now: int) -> None:
        self.hand_errors += 1
        self.error = reason
        try:
            self.hand.fail(reason)  # runs the hand's safe action
        except Exception:
            pass
        self.wd.force_safe(wire.SafeReason.DEVICE_ERROR, now)
        self._set_mode(wire.FollowerMode.ERROR, now)

    def _vibration_events(self, glove_cmd) -> None:
        onset = self.pipeline.contact.onset_ns
        for location, vib in glove_cmd.vibration.items():
            i = _LOCATION_INDEX[location]
            finger = HAND_FINGER_LOCATION.index(location)
            self.vib_count[i] = (self.vib_count[i] + 1) & 0xFFFF
            self.vib_amp[i] = vib.amplitude
            self.vib_dur[i] = vib.duration_s
            self.vib_onset[i] = int(onset[finger])
            self.pulses += 1

    def state_step(self, now: int, period_s: float) -> None:
        self.state_out.send(self.state_message())

    def state_message(self) -> wire.HandStateMsg:
        st, r, wd = self.state, self.result, self.wd
        if st is None:
            lower = self.hand.limits.lower
            positions, velocities, forces, stamp, flags = lower, np.zeros(6), np.zeros(6), 0, 0
        else:
            positions, velocities, forces, stamp, flags = st.positions, st.velocities, st.forces, st.stamp_ns, st.flags
        contact = 0
        f_ref = k_ref = k_s = None
        if r is not None:
            for i, c in enumerate(r.contact):
                if c:
                    contact |= 1 << i
            if r.identified:
                f_ref, k_ref = np.full(6, r.F_r), np.full(6, r.K_r)
            if self.control_mode != wire.ControlMode.POSITION:
                k_s = r.k_s
        torques = self.sent.torques if self.sent is not None and self.sent.torques is not None else None
        sched = self.scheduler
        return wire.HandStateMsg(
            positions=positions, velocities=velocities, forces=forces, stamp_ns=stamp, mode=self.mode,
            safe_reason=wd.reason if self.mode != wire.FollowerMode.ACTIVE else wire.SafeReason.NONE,
            control_mode=self.control_mode, contact=contact, hand_flags=flags, torques=torques, f_ref=f_ref,
            k_ref=k_ref, k_s=k_s, cmd_seq=self.cmd_seq, cmd_source_ns=self.cmd_source_ns,
            cmd_recv_ns=self.cmd_recv_ns, cmd_applied_ns=self.cmd_applied_ns, mode_since_ns=self.mode_since_ns,
            commands_received=self.cmd_in.decoder.decoded, commands_bad=self.cmd_in.dropped,
            commands_gaps=wd.seq.gaps, commands_reordered=wd.seq.old + wd.seq.foreign,
            watchdog_trips=wd.counters.trips, overruns=sched.counters.overruns if sched else 0,
        )

    def feedback_step(self, now: int, period_s: float) -> None:
        r = self.result
        if r is None:
            levels, contact = np.zeros(5), 0
        else:
            levels = self.trigger.feedback(r.forces)
            contact = 0
            for hand_finger, c in enumerate(r.contact):
                if c:
                    contact |= 1 << HAND_TO_GLOVE_FINGER[hand_finger]
        self.feedback_out.send(wire.FeedbackMsg(
            force_feedback=levels, contact=contact, vib_count=tuple(self.vib_count), vib_amplitude=self.vib_amp,
            vib_duration=self.vib_dur, vib_onset_ns=tuple(self.vib_onset)))

    def ping_step(self, now: int, period_s: float) -> None:
        self.ping_out.send(wire.PingMsg())

    def status_step(self, now: int, period_s: float) -> None:
        s = self.status()
        self.status_out.send(wire.StatusMsg(
            role=wire.Role.FOLLOWER, mode=self.mode, peer_present=self.presence.present("master"),
            rate_hz=self.scheduler.rate_hz, ticks=self.scheduler.counters.ticks,
            overruns=self.scheduler.counters.overruns, bad_payloads=self.t.bad_payloads(),
            period_p50=s["loop"]["period_p50_us"], period_p99=s["loop"]["period_p99_us"],
            period_max=s["loop"]["period_max_us"], work_p99=s["loop"]["work_p99_us"],
            rtt_p50=s["latency"]["rtt_p50_ms"] * 1e3 if s["latency"]["rtt_p50_ms"] else math.nan,
            rtt_p99=s["latency"]["rtt_p99_ms"] * 1e3 if s["latency"]["rtt_p99_ms"] else math.nan,
            offset_ns=self.pinger.sync.offset_ns,
            age_p50=(s["latency"]["command_age_p50_ms"] or math.nan) * 1e3,
            age_p99=(s["latency"]["command_age_p99_ms"] or math.nan) * 1e3))
        if self.out is not None:
            if self.json_status:
                self.out.event("status", **s)
            else:
                self.out.line(self.status_line(s))

    # ------------------------------------------------------------------ reading
    def status(self) -> dict:
        sched = self.scheduler
        c = sched.counters
        tick = sched.tick_timing
        p50, p99 = self.periods.percentiles_ns(50, 99)
        wd = self.wd
        forces = self.state.forces if self.state is not None else np.zeros(6)
        r = self.result
        return {
            "role": "follower", "rig": self.t.rig, "mode": wire.FollowerMode(self.mode).name.lower(),
            "reason": wire.SafeReason(wd.reason).name.lower() if self.mode != wire.FollowerMode.ACTIVE else "none",
            "control_mode": PIPELINE_MODES[self.control_mode], "master_present": self.presence.present("master"),
            "t_ns": self.clock(), "mode_since_ns": self.mode_since_ns,
            "commands": {"received": self.cmd_in.decoder.decoded, "accepted": wd.counters.accepted,
                         "bad": self.cmd_in.dropped, "bad_by_reason": dict(self.cmd_in.decoder.dropped),
                         "gaps": wd.seq.gaps, "reordered": wd.seq.old, "foreign": wd.seq.foreign,
                         "sources": wd.seq.sources, "newest_seq": self.cmd_seq,
                         "newest_recv_ns": self.cmd_recv_ns, "newest_applied_ns": self.cmd_applied_ns},
            "watchdog": {"timeout_ms": wd.timeout_ns / 1e6, "trips": wd.counters.trips,
                         "resumes": wd.counters.resumes},
            "bad_payloads": {i.key: i.dropped for i in self.t.inlets},
            "hand": {"forces_n": [round(float(x), 4) for x in forces], "contact": [bool(x) for x in r.contact]
                     if r is not None else [False] * 5, "identified": bool(r.identified) if r is not None else False,
                     "F_r": finite_or_none(r.F_r) if r is not None else None,
                     "K_r": finite_or_none(r.K_r) if r is not None else None,
                     "errors": self.hand_errors, "error": self.error, "faults": dict(self.hand.faults)},
            "vibration_pulses": self.pulses,
            "latency": {"rtt_p50_ms": finite_or_none(self.rtt_recent.ms(50)),
                        "rtt_p99_ms": finite_or_none(self.rtt_recent.ms(99)),
                        "pongs": self.pinger.pongs, "offset_ns": self.pinger.sync.offset_ns,
                        "command_age_p50_ms": finite_or_none(self.cmd_age.ms(50)),
                        "command_age_p99_ms": finite_or_none(self.cmd_age.ms(99))},
            "loop": {"ticks": c.ticks, "overruns": c.overruns, "missed_deadlines": c.missed_deadlines,
                     "period_p50_us": p50 * 1e-3, "period_p99_us": p99 * 1e-3,
                     "period_max_us": tick.period.max * 1e-3, "lateness_max_us": tick.lateness.max * 1e-3,
                     "work_p99_us": self.work.us(99)},
            "published": {o.stream: o.sent for o in self.t.outlets},
            "send_failures": sum(o.failed for o in self.t.outlets),
        }

    def summary(self) -> dict:
        """Everything for the end-of-run report (histogram percentiles; call off the loop)."""
        from ..transport.latency import summary_ms

        s = self.status()
        p = self.pinger
        s["latency_ms"] = {"rtt": summary_ms(p.rtt), "one_way_forward": summary_ms(p.forward),
                           "one_way_backward": summary_ms(p.backward), "command_age": summary_ms(self.cmd_in.age),
                           "offset_ns": p.sync.offset_ns}
        report = getattr(self.hand, "report", None)  # device-specific results, e.g. a sim's grasp episodes
        if callable(report):
            s["device_report"] = report()
        return s

    @staticmethod
    def status_line(s: dict) -> str:
        c, lat, loop = s["commands"], s["latency"], s["loop"]
        rtt = "-" if lat["rtt_p50_ms"] is None else f"{lat['rtt_p50_ms']:.2f}"
        age = "-" if lat["command_age_p50_ms"] is None else f"{lat['command_age_p50_ms']:.2f}"
        forces = " ".join(f"{f:.2f}" for f in s["hand"]["forces_n"][:5])
        return (f"follower {s['rig']} {s['mode']:>6} ({s['reason']}) {s['control_mode']} | master "
                f"{'up' if s['master_present'] else 'down'} | cmds {c['received']} bad {c['bad']} gaps {c['gaps']} "
                f"reord {c['reordered']} | trips {s['watchdog']['trips']} | rtt p50 {rtt} ms, age p50 {age} ms | "
                f"F [{forces}] N | pulses {s['vibration_pulses']} | overruns {loop['overruns']}")

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """Safe state, one last state message, hand deactivated and finalized. Never raises."""
        now = self.clock()
        self.wd.force_safe(wire.SafeReason.STOPPING, now)
        if self.mode != wire.FollowerMode.ERROR:
            self._set_mode(wire.FollowerMode.SAFE, now)
            try:
                self.sent = self.hand.write(self.safe_command)
            except Exception:
                pass
        try:
            self.state_out.send(self.state_message())
        except Exception:
            pass
        for step in (self.hand.deactivate, self.hand.finalize):
            try:
                if step == self.hand.deactivate and self.hand.state != "active":
                    continue
                step()
            except Exception:
                pass
