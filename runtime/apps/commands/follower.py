"""``teleimpedance follower --rig FILE``: the follower daemon (1 kHz hand loop behind zenoh)."""

from __future__ import annotations

from teleimpedance.runtime.apps.commands._common import add_daemon_command


def add_parser(sub) -> None:
    p = add_daemon_command(
        sub,
        "follower",
        "run the follower daemon (hand loop, watchdog, state and feedback over zenoh)",
        "Run the 1 kHz hand loop of the rig file's [follower] hand: commands from the master (zenoh), the hand "
        "pipeline (contact, stiffness identification, DCP, impedance), state and feedback back, and a watchdog "
        "that puts the hand in its safe state when commands stop. Prints a status line at [scheduler] status_hz "
        "and the timing table on exit (Ctrl-C or SIGTERM stop it cleanly).",
        [
            "teleimpedance follower --rig deploy/demo.toml",
            "teleimpedance follower --rig deploy/follower-pc.toml --json     # JSON lines for a supervisor",
            "teleimpedance follower --rig deploy/demo.toml --duration 10",
            "teleimpedance follower --rig deploy/demo.toml --viewer   # MuJoCo's window on the simulated world",
        ],
    )
    p.add_argument(
        "--viewer",
        action="store_true",
        help="simulated device: show its live MuJoCo world in MuJoCo's viewer (needs a display; docs/viewer.md)",
    )
