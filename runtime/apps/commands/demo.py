"""``teleimpedance demo``: the main job — both daemons on loopback with simulated devices, recorded and reported."""

from __future__ import annotations

from pathlib import Path

from teleimpedance.runtime.apps.commands._common import add_command

DEPLOY = Path(__file__).resolve().parents[3] / "deploy"  # runtime/apps/commands/ → the tree
DEFAULT_RIG = DEPLOY / "demo.toml"
#: The rig of each ``--mode`` when ``--rig`` is not given.
MODE_RIGS = {"hand": DEFAULT_RIG, "skeleton": DEPLOY / "demo-skeleton.toml"}


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "demo",
        "run both daemons on loopback with simulated devices and report",
        "Start the follower (simulated Inspire-like hand in MuJoCo) and the master (scripted SenseGlove operator)\n"
        "as two processes on loopback over zenoh, plus the MCAP recorder. The operator grasps the sponge, a soft\n"
        "bottle and a hard bottle in turn; the follower runs contact detection, fuzzy stiffness identification,\n"
        "DCP and adaptive impedance at 1 kHz and sends force feedback and vibration back. A live view shows\n"
        "rates, latency, per-finger force, contact and vibration events (plain lines when not on a terminal).\n"
        "At the end: latency figures, timing per task on both sides, grasp forces per object, and a run folder\n"
        "runs/<time>/ with demo.mcap, latency_histogram.png, force_profiles.png and summary.json.\n"
        "Ctrl-C stops both daemons cleanly and still writes the report. The rig's listen ports ([follower] listen,\n"
        "[master] listen; 7447 and 7448 in deploy/demo.toml) must be free: if one is taken, the demo says which key\n"
        "to change in a copy of the rig (pass it with --rig). With --view the viewer runs beside them (`teleimpedance\n"
        "view`: 3D hand, forces, positions, identification, latency, timing and events in a browser page served on\n"
        "loopback, port 9090); afterwards `teleimpedance view runs/<time>/demo.mcap` shows the recording the same way.",
        [
            "teleimpedance demo",
            "teleimpedance demo --duration 30 --json demo.json",
            "teleimpedance demo --headless --duration 8 --out runs/ci-demo",
            "teleimpedance demo --view --duration 60     # and open the printed address in a browser",
            "teleimpedance demo --mode skeleton --duration 20",
            "teleimpedance demo --headless --no-rt --duration 20   # without the rig's [rt] setup",
        ],
    )
    p.add_argument(
        "--mode",
        choices=sorted(MODE_RIGS),
        default=None,
        help="hand: the grasp demo (the default); skeleton: teleoperation by posture, a simulated Kinect operator "
        "driving a simulated arm pair (deploy/demo-skeleton.toml, docs/skeleton.md); with --rig, the rig's "
        "[master] device decides unless --mode is given",
    )
    p.add_argument("--duration", type=float, default=15.0, metavar="S", help="run for S seconds (default 15)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the summary to FILE")
    p.add_argument("--headless", action="store_true", help="plain status lines instead of the live table")
    p.add_argument(
        "--rig",
        default=None,
        metavar="FILE",
        help="rig file (default deploy/demo.toml; deploy/demo-skeleton.toml with --mode skeleton)",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default runs/<time>)")
    p.add_argument(
        "--no-rt",
        action="store_true",
        help="run both daemons without the rig's [rt] setup (SCHED_FIFO, CPUs, mlockall, CPU latency, zenoh "
        "threads; docs/rt.md); the report still lists every step",
    )
    p.add_argument(
        "--view", action="store_true", help="also run `teleimpedance view`: the rig live in a browser (docs/viewer.md)"
    )
    p.add_argument("--web-port", type=int, default=9090, metavar="PORT", help="with --view: web viewer port (9090)")
    p.add_argument("--grpc-port", type=int, default=9876, metavar="PORT", help="with --view: Rerun gRPC port (9876)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json
    import sys
    import time

    from teleimpedance.runtime.apps.demo.supervisor import run_demo
    from teleimpedance.runtime.apps.usage import check_output_dir, check_output_file, check_seconds

    check_seconds("--duration", args.duration)
    from teleimpedance.runtime.apps.viewer.live import check_port

    check_port("--web-port", args.web_port)
    check_port("--grpc-port", args.grpc_port)
    if args.out is not None:
        check_output_dir("--out", args.out)
    if args.json is not None:
        check_output_file("--json", args.json)
    run_dir = Path(args.out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}")
    rig = args.rig or str(MODE_RIGS[args.mode or "hand"])
    summary = run_demo(
        rig,
        run_dir,
        args.duration,
        headless=args.headless,
        view=args.view,
        view_ports=(args.web_port, args.grpc_port),
        mode=args.mode,
        no_rt=args.no_rt,
    )
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2, default=str))
    if summary["error"]:
        print(f"teleimpedance demo: {summary['error']}", file=sys.stderr)
    return 0 if summary["ok"] else 1
