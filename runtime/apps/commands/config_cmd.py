"""``teleimpedance config check FILE`` and ``teleimpedance config defaults``."""

from __future__ import annotations

import argparse

from teleimpedance.runtime.apps.commands._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "config",
        "check rig files, print every key with its default",
        "Validate a rig file against the schema, or print every key with its default.",
        ["teleimpedance config check deploy/demo.toml", "teleimpedance config defaults > my-rig.toml"],
    )
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    c = csub.add_parser(
        "check",
        help="validate a rig file (exit 2 with file and key on error)",
        description="Validate a rig file: the schema and its bounds, the rates against the loop rate, the devices "
        "each daemon names, the zenoh configuration and the files it refers to. Prints 'ok', the devices it "
        "declares and the daemons it can start. What it accepts starts (given free ports and plugged-in devices).",
        epilog="examples:\n  teleimpedance config check deploy/demo.toml\n"
        "  teleimpedance config check deploy/follower-pc.toml --role follower",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("file")
    c.add_argument(
        "--role", choices=["follower", "master"], default=None, help="also require that it can start this daemon"
    )
    c.set_defaults(func=_check)
    d = csub.add_parser(
        "defaults",
        help="print every key with its default and description as TOML",
        epilog="example:\n  teleimpedance config defaults",
    )
    d.set_defaults(func=_defaults)
    m = csub.add_parser(
        "docs",
        help="print docs/config.md (the schema as a Markdown reference)",
        epilog="example:\n  teleimpedance config docs > docs/config.md",
    )
    m.set_defaults(func=_docs)


def _check(args) -> int:
    from teleimpedance.runtime.apps.config import load_rig
    from teleimpedance.runtime.apps.config.rig import check_role, startable_roles

    rig = load_rig(args.file)
    roles = startable_roles(rig, args.file)  # a daemon naming a device the file lacks is refused here
    if args.role:
        check_role(rig, args.role, args.file)
    devs = ", ".join(f"{n}={d.kind}/{d.driver}" for n, d in rig.devices.items()) or "no devices"
    print(
        f"{args.file}: ok (rig {rig.rig.name!r}, {rig.scheduler.rate_hz} Hz, {devs}; "
        f"starts {', '.join(roles) or 'no daemon'})"
    )
    for role in roles:
        print(f"  {role} RT: {_rt_summary(rig.rt.for_role(role), role)}")
    return 0


def _rt_summary(rt, role: str) -> str:
    """What the ``role`` daemon's RT setup asks for on this machine (docs/rt.md), on one line."""
    from teleimpedance.runtime.apps.rt_placement import available_cpus, loop_cpus

    if rt.cpu_affinity == "auto":
        cpus = loop_cpus(role, available_cpus())
        where = f"CPU {cpus[0]} (auto, {len(available_cpus())} CPUs here)" if cpus else "not pinned (auto, 1 CPU)"
    else:
        where = f"CPUs {rt.cpu_affinity}" if rt.cpu_affinity else "any CPU"
    loop = f"SCHED_FIFO {rt.sched_fifo_priority}" if rt.sched_fifo_priority else "SCHED_OTHER"
    zenoh = f"zenoh threads FIFO {rt.zenoh_fifo_priority}" if rt.zenoh_fifo_priority else "zenoh threads untouched"
    latency = f"CPU latency {rt.cpu_latency_us} µs" if rt.cpu_latency_us >= 0 else "no CPU latency request"
    return f"loop {loop} on {where}, {zenoh}, mlockall {'on' if rt.mlockall else 'off'}, {latency}"


def _defaults(args) -> int:
    from teleimpedance.runtime.apps.config import defaults_toml

    print(defaults_toml())
    return 0


def render_markdown() -> str:
    """docs/config.md: every section, key, type, default and description, generated from the schema."""
    from pydantic import BaseModel

    from teleimpedance.runtime.apps.config import RigConfig, toml_value
    from teleimpedance.runtime.hal.catalog import settings_reference_markdown

    out = [
        "# Rig file reference",
        "",
        "Generated from `runtime/apps/config/` by `teleimpedance config docs > docs/config.md`; "
        "a test keeps it in sync.",
        "Rig files are TOML. Unknown keys and wrong types are errors (exit status 2, one line naming file and key).",
        "No number may be NaN or infinite; *bounds* are inclusive unless written `>`/`<`. `config check` also",
        "refuses a file whose task rates do not divide `[scheduler] rate_hz`, whose watchdog timeout is not between",
        "one command period and 1000 ms, whose daemons name devices it lacks, or whose `zenoh_config` files are",
        "missing: what it accepts starts.",
        "`teleimpedance config defaults` prints the same defaults as a TOML file to start from.",
        "",
    ]
    for name, field in RigConfig.model_fields.items():
        sub = field.annotation
        if not (isinstance(sub, type) and issubclass(sub, BaseModel)):
            continue
        out += [f"## `[{name}]`", "", "| key | type | bounds | default | meaning |", "|---|---|---|---|---|"]
        nested = []
        for key, f in sub.model_fields.items():
            if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
                nested.append(f"`[{name}.{key}]`: {f.description or ''}")
                continue
            ann = _type_label(f.annotation)
            default = toml_value(f.get_default(call_default_factory=True))
            out.append(f"| `{key}` | `{ann}` | {_bounds(f)} | `{default}` | {f.description or ''} |")
        out.append("")
        if nested:
            rule = (sub.__doc__ or "").split("Rule:", 1)
            out += [*(f"- {n}" for n in nested), ""]
            if len(rule) == 2:
                out += ["Rule: " + " ".join(rule[1].split()).replace("``", "`"), ""]
    out += [
        "## `[devices.<name>]`",
        "",
        "| key | type | meaning |",
        "|---|---|---|",
        "| `kind` | `hand \\| emg \\| stylus \\| glove \\| arm` | HAL contract the device implements |",
        "| `driver` | `str` | driver type name; `teleimpedance devices` lists them |",
        "| `settings` | table | driver settings, validated by the driver's `Settings` model (below) |",
        "",
        *settings_reference_markdown(),
    ]
    return "\n".join(out)


def _type_label(annotation) -> str:
    import types
    import typing

    origin = typing.get_origin(annotation)
    if origin is typing.Union or origin is types.UnionType:
        return " \\| ".join(_type_label(a) for a in typing.get_args(annotation))
    if origin is typing.Literal:
        return " \\| ".join(f'"{a}"' for a in typing.get_args(annotation))
    if origin is typing.Annotated:
        return _type_label(typing.get_args(annotation)[0])
    if origin is list:
        return f"list[{_type_label(typing.get_args(annotation)[0])}]"
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def _limits(metadata) -> list[str]:
    import annotated_types as at

    out = []
    for m in metadata:
        for cls, sign, attr in ((at.Gt, ">", "gt"), (at.Ge, "≥", "ge"), (at.Lt, "<", "lt"), (at.Le, "≤", "le")):
            if isinstance(m, cls):
                v = getattr(m, attr)
                out.append(f"{sign} {v}" if isinstance(v, int) else f"{sign} {v:g}")
    return out


def _bounds(field) -> str:
    """A field's bounds as written in its declaration (value range, list length, the items' range)."""
    import typing

    import annotated_types as at

    parts = _limits(field.metadata)
    lengths = {type(m): m for m in field.metadata if isinstance(m, at.MinLen | at.MaxLen)}
    low, high = lengths.get(at.MinLen), lengths.get(at.MaxLen)
    if low is not None and high is not None and low.min_length == high.max_length:
        parts.append(f"{low.min_length} values")
    elif low is not None or high is not None:
        parts.append(f"{low.min_length if low else 0}–{high.max_length if high else '…'} values")
    import types

    members = (
        typing.get_args(field.annotation)
        if typing.get_origin(field.annotation) in (typing.Union, types.UnionType)
        else (field.annotation,)
    )
    for member in members:
        if typing.get_origin(member) is not list:
            continue
        (item,) = typing.get_args(member)
        if typing.get_origin(item) is typing.Annotated:
            limits = [x for meta in typing.get_args(item)[1:] for x in _limits(getattr(meta, "metadata", [meta]))]
            if limits:
                parts.append("each " + ", ".join(limits))
    return ", ".join(parts)


def _docs(args) -> int:
    print(render_markdown(), end="")
    return 0
