"""What every daemon shares: non-blocking status output, cheap recent-window statistics, rates, signals.

What must hold on the loop thread:
- :class:`StatusWriter` never blocks: a line is written only if ``select`` says stdout can take it (a pipe
  with room for ``PIPE_BUF`` bytes, so one short write cannot block); otherwise it is dropped and counted.
  It never changes the file descriptor's flags (a terminal shared with a shell stays blocking).
- :class:`Recent` keeps the last ``n`` values; its percentiles select from at most ``n`` numbers with
  ``numpy.partition`` (about 40 µs for 1 000 values on the 2-core CI machine, where ``sorted`` took 100 µs).
  Status figures come from such windows, never from the scheduler's histograms, whose percentiles cost a
  scan of 8 704 buckets (hundreds of µs): those are read once, for the report at exit.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import sys
from collections import deque
from collections.abc import Callable

import numpy as np

from teleimpedance.runtime.apps.config.rates import rate_problem

PIPE_BUF = 4096


class StatusWriter:
    """Writes whole lines to a file descriptor without ever blocking the caller.

    A line is written in one ``write`` of at most ``PIPE_BUF`` bytes (atomic on a pipe). A longer plain line is
    cut and ends in ``~``; a longer JSON event is replaced by a valid ``{"event": ..., "truncated_bytes": N}``
    so a reader never gets broken JSON. Both are counted in ``truncated``; lines a full pipe refused in
    ``dropped``.
    """

    def __init__(self, fd: int | None = None) -> None:
        self.fd = sys.stdout.fileno() if fd is None else fd
        self.written = 0
        self.dropped = 0
        self.truncated = 0

    def line(self, text: str) -> bool:
        data = (text.rstrip("\n") + "\n").encode()
        if len(data) > PIPE_BUF:
            self.truncated += 1
            data = data[: PIPE_BUF - 2] + b"~\n"
        try:
            _, writable, _ = select.select([], [self.fd], [], 0)
            if not writable:
                self.dropped += 1
                return False
            os.write(self.fd, data)
        except (OSError, ValueError):
            self.dropped += 1
            return False
        self.written += 1
        return True

    def event(self, kind: str, **fields) -> bool:
        return self.line(self.event_text(kind, fields))

    def event_text(self, kind: str, fields: dict) -> str:
        """The JSON line of an event (the truncated form if it would not fit in one write)."""
        text = json.dumps({"event": kind, **fields}, default=_json_default)
        if len(text.encode()) + 1 > PIPE_BUF:
            self.truncated += 1
            text = json.dumps({"event": kind, "truncated_bytes": len(text.encode()), "t_ns": fields.get("t_ns")})
        return text


class EventOut:
    """A daemon's event output: JSON lines with ``json_status``, short readable lines otherwise."""

    def __init__(self, writer: StatusWriter | None, json_status: bool, role: str) -> None:
        self.writer = writer
        self.json_status = json_status
        self.role = role

    def __call__(self, kind: str, text: str, **fields) -> None:
        if self.writer is None:
            return
        if self.json_status:
            self.writer.event(kind, **fields)
        else:
            self.writer.line(f"{self.role}: {text}")


def _json_default(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


INT64_MIN, INT64_MAX = -(1 << 63), (1 << 63) - 1


class Recent:
    """The last ``n`` values (ns) and their nearest-rank percentiles; appending costs one deque append.

    A value outside int64 (a difference of two forged u64 stamps) is clamped to the int64 range, so the
    percentiles never overflow.
    """

    __slots__ = ("values",)

    def __init__(self, n: int = 256) -> None:
        self.values: deque[int] = deque(maxlen=n)

    def add(self, v: int) -> None:
        self.values.append(v if INT64_MIN <= v <= INT64_MAX else max(INT64_MIN, min(INT64_MAX, v)))

    def percentiles_ns(self, *qs: float) -> list[float]:
        """Nearest-rank percentiles (``qs`` in 0..100) of the window; NaN when empty."""
        n = len(self.values)
        if not n:
            return [math.nan] * len(qs)
        ranks = [min(n - 1, max(0, math.ceil(q / 100 * n) - 1)) for q in qs]
        # a partial sort puts each rank's value where a full sort would (the values are integer ns)
        ordered = np.partition(np.fromiter(self.values, dtype=np.int64, count=n), ranks)
        return [float(ordered[k]) for k in ranks]

    def ms(self, q: float) -> float:
        return self.percentiles_ns(q)[0] * 1e-6

    def us(self, q: float) -> float:
        return self.percentiles_ns(q)[0] * 1e-3


class DaemonError(RuntimeError):
    """A daemon could not start: the message says which rig-file key or device to fix."""


def lockstep_hooks(devices) -> list[Callable[[int], None]]:
    """Scheduler hooks of simulated devices whose world is stepped once per tick (not real-time)."""
    hooks, seen = [], set()
    for dev in devices:
        world = getattr(dev, "world", None)
        hook = getattr(world, "on_tick", None)
        if hook is not None and not getattr(world, "realtime", True) and id(world) not in seen:
            seen.add(id(world))
            hooks.append(hook)
    return hooks


def install_stop_signals(scheduler) -> None:
    """SIGINT and SIGTERM ask the loop to stop after the current tick (it then shuts down in order)."""

    def _stop(signum, _frame):
        scheduler.request_stop(f"{signal.Signals(signum).name} received")

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)


def every(base_hz: float, rate_hz: float, what: str) -> float:
    """``rate_hz`` if it divides ``base_hz`` by an integer, else :class:`DaemonError` naming the key."""
    problem = rate_problem(base_hz, rate_hz)
    if problem is not None:
        raise DaemonError(f"{what} = {problem}")
    return rate_hz
