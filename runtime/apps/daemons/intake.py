"""The follower's command inlet: every command drained from the ring, judged by the watchdog, the newest one
handed to the device task through the ``target`` port.

What must hold each tick (first thing after the link's pongs, so an offset measured this tick already judges
this tick's commands):
- Every decoded command is offered to the :class:`~teleimpedance.runtime.transport.watchdog.CommandWatchdog`
  with its age on its own sender's clock offset (0 while unknown: right on one host; across two hosts nothing
  from a master is fresh before its first pong). Only measured ages (a known offset) enter :attr:`cmd_age`.
- The newest accepted command of the tick is converted (``to_target``) and written to :attr:`target`; its
  sequence number, the sender's ``source_ns`` and the tick's time become :attr:`seq`, :attr:`source_ns`,
  :attr:`recv_ns` (the state message's ``cmd_*`` fields).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from teleimpedance.runtime.apps.daemons.common import Recent
from teleimpedance.runtime.ports import Port
from teleimpedance.runtime.transport.latency import Pinger
from teleimpedance.runtime.transport.session import Inlet
from teleimpedance.runtime.transport.watchdog import CommandWatchdog

M = TypeVar("M")
T = TypeVar("T")


class CommandIntake(Generic[M, T]):
    def __init__(self, inlet: Inlet, watchdog: CommandWatchdog, pinger: Pinger, to_target: Callable[[M], T]) -> None:
        self.inlet = inlet
        self.wd = watchdog
        self.pinger = pinger
        self.to_target = to_target
        self.target: Port[T] = Port("target")
        self.command: M | None = None  # the newest accepted message
        self.seq = self.source_ns = self.recv_ns = 0
        self.cmd_age = Recent(512)
        #: Called with the header stamp of every accepted command (the phase aligner), on the tick it is taken.
        self.on_command: Callable[[int], None] | None = None

    def take(self, now: int) -> None:
        wd, pinger = self.wd, self.pinger
        newest = None
        for r in self.inlet.poll():
            offset = pinger.offset_for(r.header.source, now)
            age = r.recv_ns - (r.header.send_ns - (offset or 0))
            if offset is not None:
                self.cmd_age.add(age)
            if wd.offer(r.header.source, r.header.seq, now, age):
                newest = r
                if self.on_command is not None:
                    self.on_command(r.header.send_ns)
        pinger.set_peer(wd.seq.source)
        if newest is not None:
            msg = newest.msg
            self.command = msg
            self.seq, self.source_ns, self.recv_ns = newest.header.seq, msg.source_ns, now
            self.target.write(self.to_target(msg), now)
