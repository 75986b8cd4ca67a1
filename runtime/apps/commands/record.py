"""``teleimpedance record``: write every teleimpedance stream into an MCAP file, as its own process.

The flags map one to one onto :func:`~teleimpedance.runtime.apps.recorder.run_recorder`'s keyword arguments,
which checks them (the demo supervisor starts the same function through the child launcher).
"""

from __future__ import annotations

from teleimpedance.runtime.apps.commands._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "record",
        "record every stream into an MCAP file",
        "Subscribe to every key of a rig and write each stream with its schema into an MCAP file (readable by "
        "the mcap CLI, Foxglove, mcap.reader). Zenoh peers do not forward each other's samples, so connect to "
        "both daemons to get both sides (the demo's master listens on tcp/127.0.0.1:7448). Stops on Ctrl-C, "
        "SIGTERM or --duration and always finishes the file. With --linger S it keeps recording after the stop "
        "until every daemon it connected to has closed its link (at most S seconds), so a shutdown the daemons "
        "publish last (the follower's final safe/stopping state) is in the file: stop the daemons, then it.",
        [
            "teleimpedance record --connect tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448 --out run.mcap",
            "teleimpedance record --connect tcp/127.0.0.1:7447 --out run.mcap --duration 10 --encoding json",
            "teleimpedance record --connect tcp/127.0.0.1:7447 --out run.mcap --linger 10   # then stop the daemons",
            "mcap info run.mcap   # standard tools read the result",
            "teleimpedance record --recover run.mcap   # after a kill or a power loss: a valid file again",
        ],
    )
    p.description += (
        " A kill or a power loss loses at most the last second: the file is flushed and fsynced each second; "
        "--recover FILE then rewrites such a file (which has no index) into a valid one, in place or into --out."
    )
    p.add_argument(
        "--connect", action="append", default=None, metavar="ENDPOINT", help="zenoh endpoint of a daemon (repeatable)"
    )
    p.add_argument("--out", default=None, metavar="FILE.mcap", help="output file (with --recover: where to write)")
    p.add_argument(
        "--recover",
        default=None,
        metavar="FILE.mcap",
        help="rewrite a recording cut by a kill into a valid file (every message of its flushed chunks), then exit",
    )
    p.add_argument("--rig-name", default=None, help="record only this rig (default: every rig)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--linger",
        type=float,
        default=0.0,
        metavar="S",
        help="after the stop, record until the daemons' links have closed, at most S s (default 0)",
    )
    p.add_argument(
        "--encoding",
        choices=["wire", "json"],  # recorder.ENCODINGS (the recorder is imported only when the command runs)
        default="wire",
        help="wire = exact payloads with a struct-layout schema (default); json = decoded, jsonschema",
    )
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="zenoh JSON5 config (TLS certificates)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON when done")
    p.add_argument("--nice", type=int, default=10, metavar="N", help="nice value, below the daemons (default 10)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from teleimpedance.runtime.apps.recorder import recover_in_place, run_recorder
    from teleimpedance.runtime.apps.usage import UsageError

    if args.recover is not None:
        if args.connect:
            raise UsageError("--recover rewrites a file and records nothing: give it without --connect")
        found = recover_in_place(args.recover, args.out)
        target = args.out or args.recover
        if found.complete and args.out is None:
            print(f"{args.recover} is complete ({found.messages} messages): nothing to recover")
        else:
            lost = found.size - found.read_bytes
            print(
                f"recovered {found.messages} messages on {found.channels} channels into {target}"
                + (f"; the last {lost} bytes were unreadable ({found.stopped_by})" if lost > 0 else "")
            )
        return 0
    if not args.connect or args.out is None:
        raise UsageError("record needs --connect ENDPOINT and --out FILE.mcap (or --recover FILE.mcap)")
    return run_recorder(
        args.connect,
        args.out,
        rig_name=args.rig_name,
        duration_s=args.duration,
        linger_s=args.linger,
        encoding=args.encoding,
        zenoh_config=args.zenoh_config,
        json_summary=args.json,
        nice=args.nice,
    )
