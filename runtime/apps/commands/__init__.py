"""CLI subcommands. Each module in :data:`MODULES` defines ``add_parser(subparsers)``, which registers one
top-level subcommand (with ``--help`` text that includes an example) and sets ``func`` to a function taking the
parsed ``argparse.Namespace`` and returning the exit status."""

MODULES: tuple[str, ...] = (
    "teleimpedance.runtime.apps.commands.bench",
    "teleimpedance.runtime.apps.commands.config_cmd",
    "teleimpedance.runtime.apps.commands.devices",
    "teleimpedance.runtime.apps.commands.demo",
    "teleimpedance.runtime.apps.commands.emulate",
    "teleimpedance.runtime.apps.commands.experiment",
    "teleimpedance.runtime.apps.commands.calibrate",
    "teleimpedance.runtime.apps.commands.follower",
    "teleimpedance.runtime.apps.commands.master",
    "teleimpedance.runtime.apps.commands.latency",
    "teleimpedance.runtime.apps.commands.record",
    "teleimpedance.runtime.apps.commands.learn",
    "teleimpedance.runtime.apps.commands.view",
)
