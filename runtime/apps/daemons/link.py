"""A daemon's side of the link that is not its data: pings and pongs, clock offsets, presence.

What must hold (all on the loop thread, never blocking: inlets are polled rings, outlets put with DROP):
- Every ping from another node is answered with a pong on our ``pong`` key (its header ``source`` is ours), at
  most :data:`PONGS_PER_TICK` a tick: a ping flood cannot make the loop publish without bound; the pings left
  unanswered are counted (``pings_unanswered``).
- A pong that answers one of our own pings (once) gives an RTT (into :attr:`LinkService.rtt_recent`) and a
  clock-offset sample for its responder (:class:`~teleimpedance.runtime.transport.latency.Pinger`, which
  holds an offset that disagrees with the responder's history and counts forged, duplicate and stray pongs:
  ``pongs_*`` in the status); the
  ``synced`` inlets (the peer's streams whose age is measured on its clock) get the offset of the peer in
  control (:meth:`Pinger.peer_offset`), and drop messages whose age is beyond
  :data:`~teleimpedance.runtime.transport.latency.PLAUSIBLE_AGE_NS` either way (counted as ``age``).
- Presence changes are reported as ``presence`` events and returned to the caller (a follower goes safe when
  the master disappears).
- The ``ping`` task sends one ping per period; only pongs answering it count.
"""

from __future__ import annotations

from teleimpedance.runtime.apps.daemons.common import EventOut, Recent
from teleimpedance.runtime.transport import keys, wire
from teleimpedance.runtime.transport.clock_domain import clock_domain
from teleimpedance.runtime.transport.latency import PLAUSIBLE_AGE_NS, Pinger, respond
from teleimpedance.runtime.transport.presence import PresenceEvent
from teleimpedance.runtime.transport.session import Inlet, Transport

#: Pongs a daemon sends per tick at most (its peer pings at 10 Hz, a latency probe at up to 1 kHz).
PONGS_PER_TICK = 8


class LinkService:
    """Declares pings, pongs and presence on ``transport`` (after the daemon's own streams: the declaration
    order is the order of ``bad_payloads`` and ``published`` in the status) and serves them."""

    def __init__(self, transport: Transport, peer: str, note: EventOut, *, synced: tuple[Inlet, ...] = ()) -> None:
        for inlet in synced:
            inlet.max_age_ns = PLAUSIBLE_AGE_NS
        t = self.t = transport
        self.peer = peer
        self.note = note
        self.ping_in = t.inlet("ping", "*", key=f"{keys.PREFIX}/{t.rig}/*/ping")
        self.pong_in = t.inlet("pong", peer)
        self.pong_out = t.outlet("pong")
        self.ping_out = t.outlet("ping")
        self.status_out = t.outlet("status")
        t.announce()
        self.presence = t.presence()
        self.clock_domain = clock_domain()
        self.pinger = Pinger(t.source, clock_domain=self.clock_domain)
        self.rtt_recent = Recent(256)
        self.pings_unanswered = 0  # pings of others beyond PONGS_PER_TICK in one tick
        self._synced = synced

    def serve(self, now: int) -> list[PresenceEvent]:
        """Answer the others' pings, take the pongs of ours (RTT, clock offset), poll presence: the changes."""
        source = self.t.source
        budget = PONGS_PER_TICK
        for r in self.ping_in.poll():
            if r.header.source != source:
                if budget:
                    budget -= 1
                    self.pong_out.send(respond(r.header, r.recv_ns, self.clock_domain))
                else:
                    self.pings_unanswered += 1
        pinger = self.pinger
        for r in self.pong_in.poll():
            rtt = pinger.on_pong(r.header, r.msg, r.recv_ns)
            if rtt is not None:
                self.rtt_recent.add(rtt)
        offset = pinger.peer_offset(now)  # a follower's current master, else the newest responder
        for inlet in self._synced:
            if offset is None:
                inlet.clear_offset()
            else:
                inlet.set_offset(offset)
        events = self.presence.poll()
        for ev in events:
            self.note(
                "presence",
                f"{ev.role} {'appeared' if ev.present else 'disappeared'}",
                role=ev.role,
                present=ev.present,
                t_ns=now,
            )
        return events

    def peer_present(self) -> bool:
        return self.presence.present(self.peer)

    def ping_step(self, now: int, period_s: float) -> None:
        seq = self.ping_out.send(wire.PingMsg())
        self.pinger.sent(seq, self.ping_out.last_send_ns)  # only pongs answering this ping will count

    def latency_status(self, rtt_ms: list[float | None]) -> dict:
        """The link's part of the status's ``latency``: RTT percentiles (given), pongs, clock offset."""
        p = self.pinger
        return {
            "rtt_p50_ms": rtt_ms[0],
            "rtt_p99_ms": rtt_ms[1],
            "pongs": p.pongs,
            "pings_unanswered": self.pings_unanswered,
            "pongs_implausible": p.implausible,
            "pongs_unsolicited": p.unsolicited,
            "pongs_foreign": p.foreign,
            "pongs_duplicate": p.duplicate,
            "pongs_inconsistent": p.inconsistent,
            "offset_steps": p.steps,
            "offset_expired": p.expired,
            "offset_ns": p.sync.offset_ns,
        }
