"""What the fault-injection suite shares: rig files on free loopback ports, the daemons as processes, an attacker's
session on plain TCP, paced publishing, seeded randomness and the reliability table's rows.

Process tests judge outcomes (counters, modes, file contents), never wall-clock delivery: the machine can stall
50–100 ms at any time (``benchmarks/freeze_suite.py``), so a bound on time is only asserted on the daemons' own
tick times, and every wait is for an event with a generous timeout.

Randomness (kill times, fuzzed payloads) comes from :func:`rng`: seeded by ``TELEIMPEDANCE_FAULT_SEED`` when it is
set, else from the clock; the seed is in every assertion message that depends on it, so a failure can be re-run.

The reliability table (docs/benchmarks.md): with ``TELEIMPEDANCE_RELIABILITY_OUT=FILE`` each test appends its
measured figures to FILE as one JSON line (:func:`record`); ``benchmarks/reliability_table.py FILE`` renders
them. Without it :func:`record` does nothing.
"""

from __future__ import annotations

import json
import os
import random
import socket
import textwrap
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from teleimpedance.runtime.transport.config import TransportConfig
from teleimpedance.runtime.transport.session import Transport

MS = 1_000_000
U64_MAX = (1 << 64) - 1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass(frozen=True)
class Rig:
    path: str
    name: str
    fport: int
    mport: int

    def key(self, role: str, stream: str) -> str:
        return f"teleimpedance/{self.name}/{role}/{stream}"

    @property
    def endpoints(self) -> list[str]:
        return [f"tcp/127.0.0.1:{self.fport}", f"tcp/127.0.0.1:{self.mport}"]


def write_rig(
    tmp_path: Path, *, follower: str = "", master: str = "", transport: str = "", name: str = "", linked: bool = True
) -> Rig:
    """A loopback rig of memory devices on free ports; ``follower``/``master``/``transport``: extra TOML lines;
    ``linked`` false: the master does not connect to the follower (each runs alone)."""
    fport, mport = free_port(), free_port()
    name = name or f"f{fport}"
    path = tmp_path / f"{name}.toml"
    path.write_text(
        textwrap.dedent(f"""
        [rig]
        name = "{name}"
        [scheduler]
        status_hz = 5.0
        [transport]
        {transport}
        [follower]
        listen = ["tcp/127.0.0.1:{fport}"]
        {follower}
        [master]
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = [{f'"tcp/127.0.0.1:{fport}"' if linked else ""}]
        {master}
        [devices.hand]
        kind = "hand"
        driver = "memory"
        [devices.glove]
        kind = "glove"
        driver = "memory"
        """)
    )
    return Rig(str(path), name, fport, mport)


def attacker(rig: Rig, role: str = "probe") -> Transport:
    """A zenoh session on plain TCP connected to both daemons (peers do not forward each other's samples)."""
    return Transport(TransportConfig(), rig.name, role, listen=[], connect=rig.endpoints).open()


def lossless_publisher(t: Transport, key: str, timeout_s: float = 10.0):
    """A publisher that blocks instead of dropping, once a subscriber matches: what the test sends arrives."""
    import zenoh

    pub = t.require_session().declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    end = time.monotonic() + timeout_s
    while not pub.matching_status.matching:
        if time.monotonic() > end:
            raise TimeoutError(f"no subscriber of {key} within {timeout_s} s")
        time.sleep(0.01)
    return pub


def paced(pub, payloads: Iterable[bytes], rate_hz: float) -> int:
    """Publish ``payloads`` at ``rate_hz`` (by the clock: after a stall of this process the backlog is sent at
    once, as a flooding attacker would); returns how many were sent."""
    start = time.monotonic()
    n = 0
    for n, payload in enumerate(payloads, start=1):
        due = start + n / rate_hz
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.put(payload)
    return n


def seed_value() -> int:
    env = os.environ.get("TELEIMPEDANCE_FAULT_SEED")
    return int(env) if env else time.time_ns() % 1_000_000


def rng(salt: str = "") -> tuple[random.Random, int]:
    """A random generator and the seed it was made from (put the seed in assertion messages)."""
    seed = seed_value()
    return random.Random(f"{seed}:{salt}"), seed


def status(e: dict) -> bool:
    return e.get("event") == "status"


def is_mode(mode: str, reason: str | None = None):
    return lambda e: e.get("event") == "mode" and e["mode"] == mode and (reason is None or e["reason"] == reason)


def settled(proc, value, *, start: int = 0, quiet_s: float = 1.0, timeout: float = 30.0) -> dict:
    """The first status (from event ``start``) after which ``value(status)`` stayed the same for ``quiet_s`` of
    the daemon's own clock: the daemon has taken everything that was sent (or lost it for good)."""
    end = time.monotonic() + timeout
    since: dict | None = None
    while True:
        e = proc.wait_for(status, timeout=max(0.1, end - time.monotonic()), start=start)
        start = proc.events.index(e) + 1
        if since is None or value(e) != value(since):
            since = e
        elif e["t_ns"] - since["t_ns"] >= quiet_s * 1e9:
            return e


def record(test: str, promise: str, measured: str, **figures: object) -> None:
    """Append one row of the reliability table (see the module docstring)."""
    out = os.environ.get("TELEIMPEDANCE_RELIABILITY_OUT")
    if not out:
        return
    with open(out, "a") as f:
        f.write(json.dumps({"test": test, "promise": promise, "measured": measured, **figures}) + "\n")
