"""One-way latency of hand commands over zenoh between two processes on loopback, beside raw UDP, same run.

    .venv/bin/python benchmarks/bench_transport.py [--count-200 600] [--count-1k 1500] [--json out.json]

Two processes (this one sends, a spawned child receives), one host, so both read the same CLOCK_MONOTONIC and
a one-way latency is exact: receive time − the send time in the payload. The payload is a real 132-byte hand
command (``wire.encode``), paced on an absolute schedule at 200 Hz and 1 kHz. For each rate, in this order:

- ``udp``: a raw UDP datagram of the same bytes (the floor: one kernel socket hop);
- ``zenoh``: the daemons' configuration — peer, explicit tcp endpoint, express, DROP, REAL_TIME priority,
  RingChannel subscriber.

each with two receivers: ``spin`` (busy-polls ``try_recv`` / a non-blocking socket: the transport alone) and
``block`` (a blocking ``recv``: adds the OS wake-up of a sleeping thread, what a non-spinning reader pays).
Then ``loop``: the child runs the real 1 kHz :class:`Scheduler` with a task that drains the ring each tick, as
the follower does, once with zenoh traffic at 1 kHz and once without; it reports the loop's wake-up lateness
both ways (does traffic disturb the loop?) and the command age at the tick that takes it. Last, ``follower``:
the child runs the real :class:`~teleimpedance.runtime.apps.daemons.follower.FollowerDaemon` (a memory hand, the
hand pipeline, watchdog, state, feedback, pings and status on its own session) while this process commands it
at 1 kHz through a master :class:`~teleimpedance.runtime.transport.session.Transport`: the whole follower loop
under traffic, beside the bare idle loop of the foundation issue. Also, hot and cold per call
(:mod:`teleimpedance.runtime.apps.hot_cold`: each call after a 1 ms sleep, what a 1 kHz loop sees): encoding a
hand command, and encoding + ``put``.

Targets (issue 4): zenoh one-way p50 ≤ 200 µs and p99 ≤ 1 ms. The machine is small and shared: read the
ratios to UDP, measured in the same run, more than the absolute numbers.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import socket
import struct
import sys
import time

import numpy as np

TARGET_P50_US = 200.0
TARGET_P99_US = 1000.0
SEND_NS = struct.Struct("<Q")  # header send_ns at offset 16


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _zenoh_config(listen=None, connect=None):
    from teleimpedance.runtime.transport.config import EndpointConfig, TransportConfig, zenoh_config

    return zenoh_config(TransportConfig(), EndpointConfig(listen=listen or [], connect=connect or []))


# ------------------------------------------------------------------------------------------------ child
def child(conn, zport: int, uport: int) -> None:
    import zenoh

    session = zenoh.open(_zenoh_config(listen=[f"tcp/127.0.0.1:{zport}"]))
    sub = session.declare_subscriber("bench/command", zenoh.handlers.RingChannel(64))
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", uport))
    conn.send("ready")
    while True:
        job = conn.recv()
        if job is None:
            break
        kind, mode, n = job["kind"], job.get("mode"), job["n"]
        if kind == "loop":
            conn.send(("armed", None))
            conn.send(_loop_phase(sub, job["seconds"]))
            continue
        if kind == "follower":
            conn.send(_follower_phase(conn, job["port"], job["seconds"]))
            continue
        conn.send(("armed", None))
        if kind == "udp":
            conn.send(_udp_phase(udp, mode, n))
        else:
            conn.send(_zenoh_phase(sub, mode, n))
    session.close()


def _drain(sub) -> None:
    while sub.try_recv() is not None:
        pass


def _zenoh_phase(sub, mode: str, n: int) -> list[int]:
    _drain(sub)
    out: list[int] = []
    now = time.monotonic_ns
    deadline = now() + 30_000_000_000
    while len(out) < n and now() < deadline:
        if mode == "spin":
            s = sub.try_recv()
            if s is None:
                continue
        else:
            s = sub.recv()
        t = now()
        payload = s.payload.to_bytes()
        if payload == b"end":
            break
        out.append(t - SEND_NS.unpack_from(payload, 16)[0])
    return out


def _udp_phase(sock, mode: str, n: int) -> list[int]:
    buf = bytearray(256)
    sock.setblocking(mode == "block")
    if mode == "block":
        sock.settimeout(5.0)
    try:  # drain
        sock.setblocking(False)
        while True:
            sock.recv_into(buf)
    except BlockingIOError:
        pass
    sock.setblocking(mode == "block")
    if mode == "block":
        sock.settimeout(5.0)
    out: list[int] = []
    now = time.monotonic_ns
    while len(out) < n:
        try:
            k = sock.recv_into(buf)
        except BlockingIOError:
            continue
        except TimeoutError:
            break
        t = now()
        if k == 3:
            break
        out.append(t - SEND_NS.unpack_from(buf, 16)[0])
    return out


def _loop_phase(sub, seconds: float) -> dict:
    from teleimpedance.runtime.clock import RealClock
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.runtime.transport import wire

    dec = wire.Decoder(wire.MsgType.HAND_COMMAND)
    ages: list[int] = []

    def poll(now: int, period_s: float) -> None:
        while (s := sub.try_recv()) is not None:
            got = dec.decode(s.payload.to_bytes())
            if got is not None:
                ages.append(now - got[0].send_ns)

    _drain(sub)
    sched = Scheduler(1000, RealClock(), gc_policy="slack", name="loop")
    sched.add_task(poll, name="poll")
    sched.run(duration_s=seconds)
    lat = sched.tick_timing.lateness.snapshot()
    return {
        "lateness_us": {"p50": lat.p50 / 1e3, "p99": lat.p99 / 1e3, "max": lat.max / 1e3},
        "overruns": sched.counters.overruns,
        "missed": sched.counters.missed_deadlines,
        "ages": ages,
    }


def bench_rig(port: int):
    from teleimpedance.runtime.apps.config import parse_rig

    return parse_rig(
        {
            "rig": {"name": f"bench{port}"},
            "transport": {"command_rate_hz": 1000.0},
            "follower": {"listen": [f"tcp/127.0.0.1:{port}"]},
            "master": {"listen": [], "connect": [f"tcp/127.0.0.1:{port}"]},
        }
    )


def _follower_phase(conn, port: int, seconds: float) -> dict:
    from teleimpedance.hal_sim.memory import MemoryHand
    from teleimpedance.runtime.apps.daemons.follower import FollowerDaemon
    from teleimpedance.runtime.clock import RealClock
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.runtime.transport import wire
    from teleimpedance.runtime.transport.session import Transport

    rig = bench_rig(port)
    hand = MemoryHand()
    hand.configure()
    hand.activate()
    t = Transport(rig.transport, rig.rig.name, "follower", rig.follower).open()
    daemon = FollowerDaemon(rig, hand, t)  # no status writer: the status line's stdout cost is not measured
    sched = Scheduler(1000, RealClock(), gc_policy="slack", name="follower")
    daemon.attach(sched)
    conn.send(("armed", None))
    end = time.monotonic() + 20
    while not t.peers() and time.monotonic() < end:  # zenoh links in the background
        time.sleep(0.01)
    time.sleep(0.3)  # the master's commands are flowing before the measured loop starts
    try:
        sched.run(duration_s=seconds)
        mode = daemon.mode  # before shutdown makes it safe
    finally:
        daemon.shutdown()
        t.close()
    snap = sched.snapshot()
    return {
        "lateness_us": snap["tick"]["lateness_us"],
        "execution_us": snap["tick"]["execution_us"],
        "overruns": snap["overruns"],
        "missed": snap["missed_deadlines"],
        "tasks": {x["name"]: x["execution_us"]["p99"] for x in snap["tasks"]},
        "accepted": daemon.wd.counters.accepted,
        "mode": wire.FollowerMode(mode).name.lower(),
    }


# ----------------------------------------------------------------------------------------------- parent
def _payload():
    from teleimpedance.runtime.transport import wire

    msg = wire.HandCommandMsg(np.full(6, 0.4), mode=wire.ControlMode.ADAPTIVE_IMPEDANCE)
    seq = [0]

    def make(send_ns: int) -> bytes:
        seq[0] += 1
        return wire.encode(msg, source=1, seq=seq[0], send_ns=send_ns)

    return make


def _paced(send, rate_hz: float, n: int, warmup: int = 20) -> None:
    from teleimpedance.runtime.clock import RealClock

    clock = RealClock()
    period = int(1e9 / rate_hz)
    start = clock.now_ns() + period
    for i in range(warmup + n):
        clock.sleep_until(start + i * period)
        send(i >= warmup)


def stats_us(values) -> dict:
    a = np.asarray(values, dtype=np.float64) / 1e3
    if a.size == 0:
        return {"n": 0, "p50": None, "p99": None, "max": None, "mean": None}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count-200", type=int, default=600, help="messages measured at 200 Hz (default 600)")
    ap.add_argument("--count-1k", type=int, default=1500, help="messages measured at 1 kHz (default 1500)")
    ap.add_argument("--loop-seconds", type=float, default=3.0, help="each 1 kHz loop phase (default 3)")
    ap.add_argument("--json", default=None, metavar="FILE", help="write the results as JSON")
    args = ap.parse_args()

    import zenoh

    zport, uport = _free_port(), _free_port()
    ctx = mp.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe()
    proc = ctx.Process(target=child, args=(child_conn, zport, uport), daemon=True)
    proc.start()
    assert parent_conn.recv() == "ready"
    session = zenoh.open(_zenoh_config(connect=[f"tcp/127.0.0.1:{zport}"]))
    pub = session.declare_publisher(
        "bench/command",
        express=True,
        congestion_control=zenoh.CongestionControl.DROP,
        priority=zenoh.Priority.REAL_TIME,
    )
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    time.sleep(1.0)  # let the subscriber declaration arrive
    make = _payload()
    results: dict = {"rates": {}, "loop": {}}

    def run_phase(kind: str, mode: str, rate: float, n: int) -> list[int]:
        parent_conn.send({"kind": kind, "mode": mode, "n": n + 20})  # + the warm-up
        parent_conn.recv()  # armed
        time.sleep(0.05)
        if kind == "udp":
            _paced(lambda measured: udp.sendto(make(time.monotonic_ns()), ("127.0.0.1", uport)), rate, n)
            for _ in range(3):
                udp.sendto(b"end", ("127.0.0.1", uport))
        else:
            _paced(lambda measured: pub.put(make(time.monotonic_ns())), rate, n)
            for _ in range(3):
                pub.put(b"end")
                time.sleep(0.01)
        if not parent_conn.poll(30):
            raise SystemExit(f"bench_transport: the receiver did not finish the {kind}/{mode} phase")
        values = parent_conn.recv()
        return values[-n:] if len(values) > n else values  # keep the measured ones (after the warm-up)

    for rate, n in ((200.0, args.count_200), (1000.0, args.count_1k)):
        r = results["rates"][f"{rate:g}"] = {}
        for mode in ("spin", "block"):
            for kind in ("udp", "zenoh"):
                r[f"{kind}_{mode}"] = stats_us(run_phase(kind, mode, rate, n))
                print(f"  {rate:>6g} Hz {kind:>5} {mode:>5}: {r[f'{kind}_{mode}']}", file=sys.stderr, flush=True)

    for traffic in (False, True):
        parent_conn.send({"kind": "loop", "n": 0, "seconds": args.loop_seconds})
        parent_conn.recv()
        if traffic:
            _paced(lambda measured: pub.put(make(time.monotonic_ns())), 1000.0, int(args.loop_seconds * 1000) - 100)
        res = parent_conn.recv()
        res["age_us"] = stats_us(res.pop("ages"))
        results["loop"]["with_traffic" if traffic else "idle"] = res
    fport = _free_port()
    parent_conn.send({"kind": "follower", "n": 0, "port": fport, "seconds": args.loop_seconds})
    parent_conn.recv()  # armed: the follower's session listens
    from teleimpedance.runtime.transport import wire
    from teleimpedance.runtime.transport.session import Transport

    rig = bench_rig(fport)
    master = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    out = master.outlet("command")
    cmd = wire.HandCommandMsg(np.full(6, 0.4), mode=wire.ControlMode.ADAPTIVE_IMPEDANCE)
    _paced(lambda measured: out.send(cmd), 1000.0, int((args.loop_seconds + 1.5) * 1000))
    res = parent_conn.recv()
    master.close()
    results["loop"]["follower_daemon"] = res
    # per call, as the loop pays it: the receiver's subscriber is still declared (it ignores these)
    from teleimpedance.runtime.apps.hot_cold import hot_cold

    results["hot_cold"] = hot_cold(
        {
            "wire.encode (hand command)": lambda: make(time.monotonic_ns()),
            "wire.encode + zenoh put (132 B)": lambda: pub.put(make(time.monotonic_ns())),
        },
        hot_calls=1000,
        cold_calls=300,
    )
    parent_conn.send(None)
    proc.join(5)
    session.close()
    _report(results)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return 0


def _report(results: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=None if sys.stdout.isatty() else 120)
    t = Table(title="one-way latency, two processes on loopback (µs)", title_justify="left")
    for c in (
        "rate",
        "receiver",
        "udp p50",
        "udp p99",
        "zenoh p50",
        "zenoh p99",
        "zenoh max",
        "p50 ratio",
        "p99 ratio",
        "target",
    ):
        t.add_column(c, justify="right")
    for rate, r in results["rates"].items():
        for mode in ("spin", "block"):
            u, z = r[f"udp_{mode}"], r[f"zenoh_{mode}"]
            ok = z["p50"] <= TARGET_P50_US and z["p99"] <= TARGET_P99_US
            t.add_row(
                f"{rate} Hz",
                mode,
                f"{u['p50']:.0f}",
                f"{u['p99']:.0f}",
                f"{z['p50']:.0f}",
                f"{z['p99']:.0f}",
                f"{z['max']:.0f}",
                f"{z['p50'] / u['p50']:.1f}×",
                f"{z['p99'] / u['p99']:.1f}×",
                "met" if ok else "missed",
            )
    t.caption = (
        f"target: zenoh p50 ≤ {TARGET_P50_US:.0f} µs and p99 ≤ {TARGET_P99_US:.0f} µs. spin = busy-polling "
        "receiver (the transport alone); block = blocking recv (adds the OS wake-up)."
    )
    t.caption_justify = "left"
    console.print(t)
    lt = Table(title="1 kHz scheduler in the receiving process, draining the ring each tick (µs)", title_justify="left")
    for c in (
        "zenoh traffic",
        "lateness p50",
        "lateness p99",
        "lateness max",
        "overruns",
        "missed",
        "age at tick p50",
        "age at tick p99",
    ):
        lt.add_column(c, justify="right")
    for name, r in results["loop"].items():
        if name == "follower_daemon":
            continue
        la, ag = r["lateness_us"], r["age_us"]
        lt.add_row(
            name,
            f"{la['p50']:.0f}",
            f"{la['p99']:.0f}",
            f"{la['max']:.0f}",
            str(r["overruns"]),
            str(r["missed"]),
            "-" if not ag["n"] else f"{ag['p50']:.0f}",
            "-" if not ag["n"] else f"{ag['p99']:.0f}",
        )
    idle, busy = results["loop"]["idle"]["lateness_us"], results["loop"]["with_traffic"]["lateness_us"]
    lt.caption = (
        f"lateness p99 with traffic / idle: {busy['p99'] / idle['p99']:.2f}×. Age at tick includes the wait "
        "for the next 1 ms tick (mean ~500 µs), as for the follower's commands."
    )
    lt.caption_justify = "left"
    console.print(lt)
    fd = results["loop"]["follower_daemon"]
    ft = Table(
        title="the follower daemon's 1 kHz loop, commanded at 1 kHz by a master session (µs)", title_justify="left"
    )
    for c in ("loop", "lateness p50", "lateness p99", "lateness max", "tick exec p99", "overruns", "missed"):
        ft.add_column(c, justify="right")
    for name, r in (("bare scheduler, idle", results["loop"]["idle"]), ("follower daemon, traffic", fd)):
        la = r["lateness_us"]
        ex = r.get("execution_us", {}).get("p99")
        ft.add_row(
            name,
            f"{la['p50']:.0f}",
            f"{la['p99']:.0f}",
            f"{la['max']:.0f}",
            "-" if ex is None else f"{ex:.0f}",
            str(r["overruns"]),
            str(r["missed"]),
        )
    ft.caption = (
        f"lateness p99 follower daemon / bare idle loop: {fd['lateness_us']['p99'] / idle['p99']:.2f}×; "
        f"commands accepted {fd['accepted']}, follower mode when the loop ended: {fd['mode']}. "
        "Slowest tasks (exec p99, µs): "
        + ", ".join(f"{k} {v:.0f}" for k, v in sorted(fd["tasks"].items(), key=lambda kv: -kv[1])[:3])
    )
    ft.caption_justify = "left"
    console.print(ft)
    from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report

    if "hot_cold" in results:
        print(
            hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", results["hot_cold"])
        )


if __name__ == "__main__":
    sys.exit(main())
