"""``teleimpedance view [FILE.mcap]``: the rig (or a recording) in 3D and time series, in Rerun's web viewer.

Live, the flags map one to one onto :func:`~teleimpedance.runtime.apps.viewer.live.run_viewer`'s keyword
arguments (the demo's ``--view`` starts the same function through the child launcher); with a file, onto
:func:`~teleimpedance.runtime.apps.viewer.playback.view_recording`.
"""

from __future__ import annotations

from teleimpedance.runtime.apps.commands._common import add_command
from teleimpedance.runtime.apps.commands.demo import DEFAULT_RIG


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "view",
        "see the rig live (or a recording) in 3D and time series, in a browser",
        "Subscribe to every stream of a rig over zenoh (like `teleimpedance record`, never inside a control loop) "
        "and show it in Rerun's web viewer, served on loopback: the follower hand (or arm) in 3D from the MuJoCo "
        "model and the reported joint positions, fingertip forces with the 0.15 N contact line, F_r, K_r and K_s, "
        "commanded vs measured positions, the EMG co-contraction in arm mode, latency and loop timing, and the "
        "watchdog, mode, contact, vibration and presence events. Open the printed address in any browser; the "
        "page works offline. With FILE.mcap it shows a recording the same way. The endpoints and rig name come "
        "from --rig (both daemons' listen endpoints; default deploy/demo.toml) unless --connect is given. It "
        "runs at nice 10 so it never competes with the daemons (docs/viewer.md).",
        [
            "teleimpedance view                                  # the demo rig (run `make demo` beside it)",
            "teleimpedance view --rig deploy/demo.toml --open    # and open the default browser",
            "teleimpedance view --connect tcp/192.168.10.2:7447 --rig-name lab",
            "teleimpedance view runs/20261219-101500/demo.mcap   # a recording",
            "teleimpedance view runs/20261219-101500/demo.mcap --save demo.rrd --no-serve",
        ],
    )
    p.add_argument("file", nargs="?", default=None, metavar="FILE.mcap", help="a recording to show instead of a rig")
    p.add_argument("--rig", default=str(DEFAULT_RIG), metavar="FILE", help="rig file (default deploy/demo.toml)")
    p.add_argument(
        "--connect", action="append", default=None, metavar="ENDPOINT", help="zenoh endpoint of a daemon (repeatable)"
    )
    p.add_argument("--rig-name", default=None, help="with --connect: show only this rig (default: every rig)")
    p.add_argument("--web-port", type=int, default=9090, metavar="PORT", help="web viewer port (default 9090)")
    p.add_argument("--grpc-port", type=int, default=9876, metavar="PORT", help="Rerun gRPC port (default 9876)")
    p.add_argument(
        "--bind", default="127.0.0.1", metavar="ADDR", help="address to serve on (default 127.0.0.1: this host only)"
    )
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--window", type=float, default=10.0, metavar="S", help="live plots show the last S s (default 10)")
    p.add_argument("--save", default=None, metavar="FILE.rrd", help="also write everything shown to a Rerun file")
    p.add_argument("--no-serve", action="store_true", help="with FILE.mcap and --save: write the file, serve nothing")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--nice", type=int, default=10, metavar="N", help="nice value of the viewer (default 10)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="zenoh JSON5 config (TLS certificates)")
    p.add_argument("--json", action="store_true", help="JSON lines: the page address, then the summary")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if args.file is not None:
        from teleimpedance.runtime.apps.viewer.playback import view_recording

        return view_recording(
            args.file,
            web_port=args.web_port,
            grpc_port=args.grpc_port,
            bind=args.bind,
            save=args.save,
            serve=not args.no_serve,
            duration_s=args.duration,
            open_browser=args.open,
        )
    from teleimpedance.runtime.apps.viewer.live import run_viewer

    connect, rig_name = args.connect, args.rig_name
    if not connect:
        from teleimpedance.runtime.apps.config import load_rig
        from teleimpedance.runtime.apps.demo.ports import reachable

        rig = load_rig(args.rig)  # ConfigError is a UsageError: status 2 with the file and key
        connect = [reachable(e) for e in [*rig.follower.listen, *rig.master.listen]]
        rig_name = rig_name if rig_name is not None else rig.rig.name  # an empty --rig-name is refused
    return run_viewer(
        connect,
        rig_name=rig_name,
        web_port=args.web_port,
        grpc_port=args.grpc_port,
        bind=args.bind,
        duration_s=args.duration,
        window_s=args.window,
        nice=args.nice,
        save=args.save,
        open_browser=args.open,
        zenoh_config=args.zenoh_config,
        json_events=args.json,
    )
