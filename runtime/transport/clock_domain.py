"""Which processes read one CLOCK_MONOTONIC: the clock domain a pong names, so a pinger on the same host knows
the offset is exactly zero instead of estimating it.

Why: the NTP estimate θ = ((t1 − t0) + (t2 − t3)) / 2 assumes the two directions take equally long. Two loops
that poll their rings once a tick break that: a ping waits for the responder's next tick, its pong for the
pinger's, and the two waits add up to about one period whatever the loops' phase. So on a 1 kHz pair the
estimate splits that period in half, and every one-way figure computed with it (ping one-way, command age, the
follower's phase alignment) reads about half a period however close the follower's tick follows the command.
On one host the true offset is 0 and the bias is the whole error.

What must hold:
- :func:`clock_domain` is one nonzero u32 for every process that reads the same CLOCK_MONOTONIC: it is derived
  from the kernel's boot id (the monotonic clock counts from boot) and the process's time-namespace offsets
  (``/proc/self/timens_offsets``: a namespace shifts CLOCK_MONOTONIC). 0 means unknown (not Linux, or the boot
  id unreadable) and never matches.
- A claim only narrows the estimate, never widens it: :class:`~.latency.ClockSync` takes 0 for a peer that
  names our domain only while 0 lies inside the best exchange's error bound (|θ| ≤ δ/2), which a genuine
  same-host peer always satisfies. A forged pong naming our domain moves the offset by no more than the
  estimate's own error bound, as before.
"""

from __future__ import annotations

import zlib
from functools import cache

BOOT_ID = "/proc/sys/kernel/random/boot_id"
TIMENS_OFFSETS = "/proc/self/timens_offsets"


def _read(path: str) -> str | None:
    try:
        with open(path) as fh:
            return fh.read()
    except OSError:
        return None


def domain_of(boot_id: str | None, timens_offsets: str | None) -> int:
    """The domain id for a boot id and time-namespace offsets (``None``: no namespace support, no shift)."""
    if not boot_id or not boot_id.strip():
        return 0
    ident = boot_id.strip() + "\n" + " ".join((timens_offsets or "").split())
    return zlib.crc32(ident.encode()) or 1  # 0 is "unknown"


@cache
def clock_domain() -> int:
    """This process's clock domain (cached: neither the boot nor the namespace changes while it runs)."""
    return domain_of(_read(BOOT_ID), _read(TIMENS_OFFSETS))
