"""The follower's ``link`` task: pongs and presence, then the tick's commands, then the watchdog's check.

:class:`FollowerLink` composes :class:`~.link.LinkService`, :class:`~.intake.CommandIntake` and
:class:`~.safety.FollowerSafety` in that order each tick (pongs first, so an offset measured this tick already
judges this tick's commands; the mode is decided before the device task runs), then, with an aligner
(:meth:`FollowerLink.align`), moves the grid towards the commands' arrivals, and reports the link's part of
the follower's state message and status.
"""

from __future__ import annotations

from collections.abc import Callable

from teleimpedance.runtime.apps.daemons.intake import CommandIntake
from teleimpedance.runtime.apps.daemons.link import LinkService
from teleimpedance.runtime.apps.daemons.safety import FollowerSafety
from teleimpedance.runtime.phase_align import PhaseAligner
from teleimpedance.runtime.ports import Mode
from teleimpedance.runtime.scheduler import Scheduler


class FollowerLink:
    name = "link"

    def __init__(
        self,
        link: LinkService,
        intake: CommandIntake,
        safety: FollowerSafety,
        begin_tick: Callable[[float], None],
    ) -> None:
        self.link = link
        self.intake = intake
        self.safety = safety
        self.begin_tick = begin_tick
        self.aligner: PhaseAligner | None = None

    def align(self, aligner: PhaseAligner) -> None:
        """Let ``aligner`` see every accepted command and move the grid once a tick after the safety check."""
        self.aligner = aligner
        self.intake.on_command = aligner.on_command

    def step(self, now: int, period_s: float) -> None:
        self.begin_tick(period_s)
        self.safety.on_presence(self.link.serve(now), now)
        self.intake.take(now)
        self.safety.update(now)
        if self.aligner is not None:  # never while the follower is not active (a safety action pending)
            self.aligner.on_tick(hold=self.safety.mode != Mode.ACTIVE)

    def state_fields(self, applied_ns: int, scheduler: Scheduler | None) -> dict:
        """The fields every follower state message carries: mode, the newest command, link counters."""
        wd, safety, intake, cin = self.safety.wd, self.safety, self.intake, self.intake.inlet
        return {
            "mode": int(safety.mode),
            "safe_reason": safety.reason,
            "cmd_seq": intake.seq,
            "cmd_source_ns": intake.source_ns,
            "cmd_recv_ns": intake.recv_ns,
            "cmd_applied_ns": applied_ns,
            "mode_since_ns": safety.since_ns,
            "commands_received": cin.decoder.decoded,
            "commands_bad": cin.dropped,
            "commands_gaps": wd.seq.gaps,
            "commands_reordered": wd.seq.old + wd.seq.foreign + wd.seq.jumps,
            "watchdog_trips": wd.counters.trips,
            "overruns": scheduler.counters.overruns if scheduler else 0,
        }

    def commands_status(self, **more) -> dict:
        """``commands`` of the status: decoder and watchdog counters, then the daemon's ``more``."""
        wd, cin = self.safety.wd, self.intake.inlet
        return {
            "received": cin.decoder.decoded,
            "accepted": wd.counters.accepted,
            "bad": cin.dropped,
            "bad_by_reason": dict(cin.decoder.dropped),
            "ring_full": cin.full,
            "gaps": wd.seq.gaps,
            "reordered": wd.seq.old,
            "foreign": wd.seq.foreign,
            "jumps": wd.seq.jumps,
            "resyncs": wd.seq.resyncs,
            "stale": wd.counters.stale,
            **more,
        }

    def watchdog_status(self) -> dict:
        wd = self.safety.wd
        return {"timeout_ms": wd.timeout_ns / 1e6, "trips": wd.counters.trips, "resumes": wd.counters.resumes}

    def mode_name(self) -> str:
        return self.safety.mode.name.lower()

    def reason_name(self) -> str:
        return self.safety.reason.name.lower()
