"""CLI subcommands. Each module in :data:`MODULES` defines ``add_parser(subparsers)``, which registers one
top-level subcommand (with ``--help`` text that includes an example) and sets ``func`` to a function taking the
parsed ``argparse.Namespace`` and returning the exit status."""

MODULES: tuple[str, ...] = (
    "teleimpedance.runtime.commands.bench",
    "teleimpedance.runtime.commands.config_cmd",
    "teleimpedance.runtime.commands.devices",
    "teleimpedance.runtime.commands.demo",
    "teleimpedance.runtime.commands.emulate",
    "teleimpedance.runtime.commands.experiment",
    "teleimpedance.runtime.commands.calibrate",
    "teleimpedance.runtime.commands.follower",
    "teleimpedance.runtime.commands.master",
    "teleimpedance.runtime.commands.latency",
    "teleimpedance.runtime.commands.record",
)
