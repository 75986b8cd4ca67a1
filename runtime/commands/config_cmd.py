"""``teleimpedance config check FILE`` and ``teleimpedance config defaults``."""
from __future__ import annotations

from ._common import add_command


def add_parser(sub) -> None:
    p = add_command(sub, "config", "check rig files, print every key with its default",
                    "Validate a rig file against the schema, or print every key with its default.",
                    ["teleimpedance config check deploy/demo.toml", "teleimpedance config defaults > my-rig.toml"])
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    c = csub.add_parser("check", help="validate a rig file (exit 2 with file and key on error)",
                        description="Validate a rig file; prints 'ok' and the devices it declares.",
                        epilog="example:\n  teleimpedance config check deploy/demo.toml")
    c.add_argument("file")
    c.set_defaults(func=_check)
    d = csub.add_parser("defaults", help="print every key with its default and description as TOML",
                        epilog="example:\n  teleimpedance config defaults")
    d.set_defaults(func=_defaults)


def _check(args) -> int:
    from ..config import load_rig

    rig = load_rig(args.file)
    devs = ", ".join(f"{n}={d.kind}/{d.driver}" for n, d in rig.devices.items()) or "no devices"
    print(f"{args.file}: ok (rig {rig.rig.name!r}, {rig.scheduler.rate_hz} Hz, {devs})")
    return 0


def _defaults(args) -> int:
    from ..config import defaults_toml

    print(defaults_toml())
    return 0
