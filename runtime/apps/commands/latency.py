"""``teleimpedance latency``: ping a running daemon and report RTT, clock offset and one-way latency."""

from __future__ import annotations

import json
import sys

from teleimpedance.runtime.apps.commands._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "latency",
        "measure latency against a running follower or master",
        "Ping a running daemon beside its control traffic (it answers from its control loop) and report RTT, "
        "the NTP-style clock offset from the minimum-RTT exchange, and one-way estimates: p50, p99, max and "
        "mean, compared with the paper's TCP/IP link (4.56 ms mean, 8.58 ms max).",
        [
            "teleimpedance latency --connect tcp/127.0.0.1:7447",
            "teleimpedance latency --connect tcp/127.0.0.1:7447 --count 2000 --rate 1000 --json",
            "teleimpedance latency --connect tls/follower.local:7447 --zenoh-config deploy/zenoh/observer.json5",
        ],
    )
    p.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="zenoh endpoint of the daemon (repeatable), e.g. tcp/127.0.0.1:7447",
    )
    p.add_argument("--count", type=int, default=1000, help="measured pings (default 1000)")
    p.add_argument("--rate", type=float, default=200.0, metavar="HZ", help="pings per second (default 200)")
    p.add_argument("--warmup", type=int, default=20, help="unmeasured pings first (default 20)")
    p.add_argument(
        "--target", choices=["follower", "master"], default="follower", help="which daemon answers (default follower)"
    )
    p.add_argument("--rig-name", default=None, help="rig name (default: the one rig announcing there)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="zenoh JSON5 config (TLS certificates)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the daemon (default 10)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=_run)


def _row(name: str, s: dict) -> list[str]:
    def f(v):
        return "-" if v is None else f"{v:.3f}"

    return [name, f(s["p50"]), f(s["p99"]), f(s["max"]), f(s["mean"]), str(s["count"])]


def check_latency_arguments(args) -> None:
    """:class:`UsageError` for a value the probe cannot use (before any session is opened)."""
    import math

    from teleimpedance.runtime.apps.usage import (
        UsageError,
        check_endpoints,
        check_input_file,
        check_seconds,
    )
    from teleimpedance.runtime.transport import keys

    check_endpoints("--connect", args.connect)
    if not 1 <= args.count <= 10_000_000:
        raise UsageError(f"--count must be 1..10000000 pings, got {args.count}")
    if not (math.isfinite(args.rate) and 0 < args.rate <= 10_000):
        raise UsageError(f"--rate must be a finite rate > 0 and <= 10000 Hz, got {args.rate}")
    if not 0 <= args.warmup <= 1_000_000:
        raise UsageError(f"--warmup must be 0..1000000 pings, got {args.warmup}")
    check_seconds("--timeout", args.timeout)
    if args.rig_name is not None:
        try:
            keys.check_name("rig name", args.rig_name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if args.zenoh_config:
        check_input_file("--zenoh-config", args.zenoh_config)


def _run(args) -> int:
    from teleimpedance.runtime.apps.usage import UsageError
    from teleimpedance.runtime.transport.config import TransportConfigError
    from teleimpedance.runtime.transport.probe import ProbeError, open_tool_transport, run_probe
    from teleimpedance.runtime.transport.session import TransportError

    check_latency_arguments(args)
    try:
        t = open_tool_transport("probe", args.connect, args.rig_name, args.zenoh_config, discover_s=args.timeout)
    except TransportConfigError as exc:
        raise UsageError(str(exc)) from None
    except (ProbeError, TransportError) as exc:
        print(f"teleimpedance latency: {exc}", file=sys.stderr)
        return 1
    try:
        progress = None
        if not args.json and sys.stderr.isatty():
            from rich.progress import Progress

            bar = Progress(transient=True)
            bar.start()
            task = bar.add_task(f"pinging the {args.target}", total=args.count)
            progress = lambda done, total: bar.update(task, completed=done)  # noqa: E731
        try:
            result = run_probe(
                t,
                args.target,
                count=args.count,
                rate_hz=args.rate,
                warmup=args.warmup,
                wait_s=args.timeout,
                progress=progress,
            )
        finally:
            if progress is not None:
                bar.stop()
    except ProbeError as exc:
        print(f"teleimpedance latency: {exc}", file=sys.stderr)
        return 1
    finally:
        t.close()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0 if result["received"] else 1
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"latency to the {result['target']} of rig {result['rig']} "
        f"({result['received']}/{result['sent']} pongs at {result['rate_hz']:g} Hz)",
        title_justify="left",
    )
    for c in ("ms", "p50", "p99", "max", "mean", "n"):
        table.add_column(c, justify="left" if c == "ms" else "right")
    table.add_row(*_row("round trip", result["rtt_ms"]))
    table.add_row(*_row("one way →", result["one_way_forward_ms"]))
    table.add_row(*_row("one way ←", result["one_way_backward_ms"]))
    table.add_row(*_row("daemon hold", result["responder_hold_ms"]))
    paper = result["paper"]
    table.add_row("paper (TCP/IP)", "", "", f"{paper['max_ms']:.2f}", f"{paper['mean_ms']:.2f}", "")
    bound = result["offset_error_bound_ns"]
    table.caption = (
        f"clock offset {result['clock_offset_ns'] / 1e3:+.1f} µs (±{(bound or 0) / 1e3:.1f} µs); "
        f"paper mean / ours: {paper.get('mean_ratio', float('nan')):.1f}×; "
        f"lost {result['lost']}. RTT includes the wait for the daemon's next control tick."
    )
    table.caption_justify = "left"
    Console(width=None if sys.stdout.isatty() else 110).print(table)
    return 0 if result["received"] else 1
