"""The follower daemon's arm mode (``[follower] device = "arm"``): the tele-impedance arm behind the zenoh link.

Tasks, in tick order (rates from the rig file, like the hand follower's):

``link`` (every tick)
    drain the ``arm_command`` ring (each decoded command offered to the :class:`CommandWatchdog`; the newest
    accepted one is handed to the :class:`~teleimpedance.tasks.cartesian_impedance.ArmFollower`), answer
    pings, take pongs of our own pings (clock offset), poll presence (master gone → safe at once), then
    ``watchdog.update(now)``.
``arm`` (every tick)
    :meth:`ArmFollower.step`: write the pending command, read the arm (a sim arm's physics catches up with the
    clock here). The arm runs its Cartesian impedance controller itself.
``state`` / ``ping`` / ``status``
    publish ``arm_state`` (pose, twist, external wrench, stiffness in force, mode), pings, the status message
    and one status line.

What must hold (as for the hand follower): nothing blocks; bad payloads are counted and dropped; the arm is in
its safe state (its measured pose held at ``safe_stiffness``: ``Arm.safe_command()`` latched on entering the
safe state and written once, the arm keeps holding it) within the watchdog timeout plus one tick of the
newest command; control resumes only per the watchdog's rule; an arm that fails puts the follower in mode
``error`` (its safe action runs) and the loop keeps publishing; on stop the arm goes safe and a last state
with mode ``safe`` (reason ``stopping``) is published.
"""
from __future__ import annotations

import math
import time

import numpy as np

from teleimpedance.tasks.cartesian_impedance import ArmFollower

from ..hal.arm import ArmCommand
from ..hal.errors import DeviceError
from ..task import FunctionTask as _Task
from ..transport import keys, wire
from ..transport.latency import Pinger, respond, summary_ms
from ..transport.watchdog import CommandWatchdog
from .common import Recent, StatusWriter, every, finite_or_none

_ZERO6 = np.zeros(6)


class ArmFollowerDaemon:
    def __init__(self, rig, arm, transport, *, clock=time.monotonic_ns, out: StatusWriter | None = None,
                 json_status: bool = False) -> None:
        self.rig = rig
        self.cfg = rig.follower
        self.tc = rig.transport
        self.arm = arm
        self.t = transport
        self.clock = clock
        self.out = out
        self.json_status = json_status
        self.wd = CommandWatchdog(self.cfg.command_timeout_ns(self.tc), self.cfg.resume_commands)
        self.follower = ArmFollower(arm)
        t = transport
        self.cmd_in = t.inlet("arm_command", "master")
        self.ping_in = t.inlet("ping", "*", key=f"{keys.PREFIX}/{t.rig}/*/ping")
        self.pong_in = t.inlet("pong", "master")
        self.state_out = t.outlet("arm_state")
        self.pong_out = t.outlet("pong")
        self.ping_out = t.outlet("ping")
        self.status_out = t.outlet("status")
        t.announce()
        self.presence = t.presence()
        self.pinger = Pinger(t.source)
        self.mode = wire.FollowerMode.SAFE
        self.mode_since_ns = 0
        self.command: wire.ArmCommandMsg | None = None
        self.cmd_seq = self.cmd_source_ns = self.cmd_recv_ns = self.cmd_applied_ns = 0
        self._pending_applied = False
        self.error = ""
        self.arm_errors = 0
        self.cmd_age = Recent(512)
        self.rtt_recent = Recent(256)
        self.scheduler = None
        self.periods = Recent(1000)
        self.work = Recent(1000)
        self._tick_start = 0

    # ------------------------------------------------------------------ build
    def attach(self, scheduler) -> None:
        self.scheduler = scheduler
        base = scheduler.rate_hz
        scheduler.add_task(_Task("link", self.link_step))
        scheduler.add_task(_Task("arm", self.arm_step))
        scheduler.add_task(_Task("state", self.state_step), every(base, self.tc.state_rate_hz, "transport.state_rate_hz"))
        if self.tc.ping_rate_hz > 0:
            scheduler.add_task(_Task("ping", self.ping_step), every(base, self.tc.ping_rate_hz, "transport.ping_rate_hz"))
        scheduler.add_task(_Task("status", self.status_step),
                           every(base, self.rig.scheduler.status_hz, "scheduler.status_hz"))
        scheduler.attach_devices([self.arm])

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
            if self.out is not None:
                self.out.event("presence", role=ev.role, present=ev.present, t_ns=now)
            if ev.role == "master" and not ev.present and self.cfg.safe_on_master_gone:
                wd.force_safe(wire.SafeReason.MASTER_GONE, now)
        if newest is not None:
            msg = newest.msg
            self.command = msg
            self.follower.submit(ArmCommand(msg.position, msg.rotation, msg.stiffness, msg.damping))
            self.cmd_seq, self.cmd_source_ns, self.cmd_recv_ns = newest.header.seq, msg.source_ns, now
            self._pending_applied = True
        mode = wd.update(now) if self.mode != wire.FollowerMode.ERROR else wire.FollowerMode.ERROR
        if mode != self.mode:
            self._set_mode(mode, now)

    def _set_mode(self, mode, now: int) -> None:
        self.mode = mode
        self.mode_since_ns = now
        if mode == wire.FollowerMode.SAFE:
            try:
                self.follower.submit(self.arm.safe_command())  # hold the measured pose at safe stiffness
            except DeviceError as exc:
                self._arm_failed(str(exc), now)
                return
            self._pending_applied = False
        if self.out is not None:
            self.out.event("mode", mode=wire.FollowerMode(mode).name.lower(),
                           reason=wire.SafeReason(self.wd.reason).name.lower(), t_ns=now,
                           last_command_ns=self.wd.last_recv_ns, timeout_ns=self.wd.timeout_ns,
                           command_source=self.wd.seq.source)

    def arm_step(self, now: int, period_s: float) -> None:
        if self.mode == wire.FollowerMode.ERROR:
            return
        try:
            self.follower.step(now, period_s)
        except DeviceError as exc:
            self._arm_failed(str(exc), now)
            return
        if self.mode == wire.FollowerMode.ACTIVE and self._pending_applied:
            self.cmd_applied_ns = self.clock()
            self._pending_applied = False
        self.work.add(self.clock() - self._tick_start)

    def _arm_failed(self, reason: str, now: int) -> None:
        self.arm_errors += 1
        self.error = reason
        try:
            self.arm.fail(reason)  # runs the arm's safe action
        except Exception:
            pass
        self.wd.force_safe(wire.SafeReason.DEVICE_ERROR, now)
        self.mode = wire.FollowerMode.ERROR
        self.mode_since_ns = now
        if self.out is not None:
            self.out.event("mode", mode="error", reason="device_error", t_ns=now, error=reason)

    def _stiffness(self) -> np.ndarray:
        last = self.arm.last_command
        return last.stiffness if last is not None and last.stiffness is not None else self.arm.safe_stiffness

    def state_step(self, now: int, period_s: float) -> None:
        self.state_out.send(self.state_message())

    def state_message(self) -> wire.ArmStateMsg:
        st, wd, sched = self.follower.state, self.wd, self.scheduler
        if st is None:
            position, rotation, velocity, wrench, stamp, flags = np.zeros(3), np.eye(3), _ZERO6, _ZERO6, 0, 0
        else:
            position, rotation, velocity, wrench = st.position, st.rotation, st.velocity, st.wrench
            stamp, flags = st.stamp_ns, st.flags
        return wire.ArmStateMsg(
            position=position, rotation=rotation, velocity=velocity, wrench=wrench, stiffness=self._stiffness(),
            stamp_ns=stamp, mode=self.mode,
            safe_reason=wd.reason if self.mode != wire.FollowerMode.ACTIVE else wire.SafeReason.NONE,
            arm_flags=flags, cmd_seq=self.cmd_seq, cmd_source_ns=self.cmd_source_ns, cmd_recv_ns=self.cmd_recv_ns,
            cmd_applied_ns=self.cmd_applied_ns, mode_since_ns=self.mode_since_ns,
            saturated_steps=int(getattr(self.arm, "saturated_steps", 0)),
            commands_received=self.cmd_in.decoder.decoded, commands_bad=self.cmd_in.dropped,
            commands_gaps=wd.seq.gaps, commands_reordered=wd.seq.old + wd.seq.foreign,
            watchdog_trips=wd.counters.trips, overruns=sched.counters.overruns if sched else 0)

    def ping_step(self, now: int, period_s: float) -> None:
        self.ping_out.send(wire.PingMsg())

    def status_step(self, now: int, period_s: float) -> None:
        s = self.status()
        lat = s["latency"]
        self.status_out.send(wire.StatusMsg(
            role=wire.Role.FOLLOWER, mode=self.mode, peer_present=self.presence.present("master"),
            rate_hz=self.scheduler.rate_hz, ticks=self.scheduler.counters.ticks,
            overruns=self.scheduler.counters.overruns, bad_payloads=self.t.bad_payloads(),
            period_p50=s["loop"]["period_p50_us"], period_p99=s["loop"]["period_p99_us"],
            period_max=s["loop"]["period_max_us"], work_p99=s["loop"]["work_p99_us"],
            rtt_p50=(lat["rtt_p50_ms"] or math.nan) * 1e3, rtt_p99=(lat["rtt_p99_ms"] or math.nan) * 1e3,
            offset_ns=self.pinger.sync.offset_ns, age_p50=(lat["command_age_p50_ms"] or math.nan) * 1e3,
            age_p99=(lat["command_age_p99_ms"] or math.nan) * 1e3))
        if self.out is not None:
            if self.json_status:
                self.out.event("status", **s)
            else:
                self.out.line(self.status_line(s))

    # ------------------------------------------------------------------ reading
    def status(self) -> dict:
        sched = self.scheduler
        c, tick = sched.counters, sched.tick_timing
        p50, p99 = self.periods.percentiles_ns(50, 99)
        wd, st = self.wd, self.follower.state
        return {
            "role": "follower", "device": "arm", "rig": self.t.rig, "mode": wire.FollowerMode(self.mode).name.lower(),
            "reason": wire.SafeReason(wd.reason).name.lower() if self.mode != wire.FollowerMode.ACTIVE else "none",
            "master_present": self.presence.present("master"), "t_ns": self.clock(),
            "mode_since_ns": self.mode_since_ns,
            "commands": {"received": self.cmd_in.decoder.decoded, "accepted": wd.counters.accepted,
                         "bad": self.cmd_in.dropped, "bad_by_reason": dict(self.cmd_in.decoder.dropped),
                         "gaps": wd.seq.gaps, "reordered": wd.seq.old, "foreign": wd.seq.foreign,
                         "written": self.follower.commands_written, "newest_seq": self.cmd_seq},
            "watchdog": {"timeout_ms": wd.timeout_ns / 1e6, "trips": wd.counters.trips,
                         "resumes": wd.counters.resumes},
            "arm": {"position_m": [round(float(x), 5) for x in st.position] if st is not None else None,
                    "wrench": [round(float(x), 4) for x in st.wrench] if st is not None else None,
                    "stiffness": [round(float(x), 3) for x in self._stiffness()],
                    "activation": finite_or_none(self.command.activation) if self.command is not None else None,
                    "saturated_steps": int(getattr(self.arm, "saturated_steps", 0)),
                    "errors": self.arm_errors, "error": self.error, "faults": dict(self.arm.faults)},
            "bad_payloads": {i.key: i.dropped for i in self.t.inlets},
            "latency": {"rtt_p50_ms": finite_or_none(self.rtt_recent.ms(50)),
                        "rtt_p99_ms": finite_or_none(self.rtt_recent.ms(99)), "pongs": self.pinger.pongs,
                        "offset_ns": self.pinger.sync.offset_ns,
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
        s = self.status()
        p = self.pinger
        s["latency_ms"] = {"rtt": summary_ms(p.rtt), "one_way_forward": summary_ms(p.forward),
                           "one_way_backward": summary_ms(p.backward), "command_age": summary_ms(self.cmd_in.age),
                           "offset_ns": p.sync.offset_ns}
        return s

    @staticmethod
    def status_line(s: dict) -> str:
        c, lat, arm = s["commands"], s["latency"], s["arm"]
        rtt = "-" if lat["rtt_p50_ms"] is None else f"{lat['rtt_p50_ms']:.2f}"
        pos = " ".join(f"{x:.3f}" for x in arm["position_m"]) if arm["position_m"] else "-"
        force = " ".join(f"{x:.1f}" for x in arm["wrench"][:3]) if arm["wrench"] else "-"
        return (f"follower {s['rig']} arm {s['mode']:>6} ({s['reason']}) | master "
                f"{'up' if s['master_present'] else 'down'} | cmds {c['received']} bad {c['bad']} gaps {c['gaps']} | "
                f"trips {s['watchdog']['trips']} | x [{pos}] m K {arm['stiffness'][0]:.0f} N/m F [{force}] N | "
                f"rtt p50 {rtt} ms | overruns {s['loop']['overruns']}")

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """Safe state (hold the pose at safe stiffness), one last state message, arm deactivated. Never raises."""
        now = self.clock()
        self.wd.force_safe(wire.SafeReason.STOPPING, now)
        if self.mode != wire.FollowerMode.ERROR:
            self.mode = wire.FollowerMode.SAFE
            self.mode_since_ns = now
            try:
                self.arm.write(self.arm.safe_command())
            except Exception:
                pass
        try:
            self.state_out.send(self.state_message())
        except Exception:
            pass
        try:
            if self.arm.state == "active":
                self.arm.deactivate()
        except Exception:
            pass
        try:
            self.arm.finalize()
        except Exception:
            pass
