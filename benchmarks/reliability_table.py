"""The reliability table of docs/reliability.md, from the figures the fault-injection suite measured.

    make reliability          # runs tests/faults and tests/runtime with TELEIMPEDANCE_RELIABILITY_OUT, then this
    .venv/bin/python benchmarks/reliability_table.py runs/reliability.jsonl

Each test of the suite appends one JSON line (``tests/faults/harness.record``): the test, what is promised, what
was measured. This prints them as a Markdown table with, beside each, what issue #11 measured before the fixes
(:data:`BEFORE`, by the start of the test's name), in the order of :data:`BEFORE`.
"""

from __future__ import annotations

import argparse
import json
import sys

#: What the hostile-user run of issue #11 measured, by the start of the test name that re-measures it.
BEFORE: dict[str, str] = {
    "config check of the issue's rig files": "`command_timeout_ms = 1e300` accepted (follower active 5 s after "
    "its master's SIGKILL), likewise `resume_commands = 1e11`, NaN and inf; 6 kinds of file accepted that "
    "failed at start",
    "rig-file fuzzer": "(no fuzzer)",
    "recorder SIGKILL": "0-byte file before the first chunk (~13 s); `make_reader` raised; 4 780 of ~8 081 "
    "messages recovered at 15 s",
    "sequence hijack": "the forged command applied; 552 real commands in 3 s counted reordered; safe until the "
    "master restarted; `gaps` 18446744073709551411",
    "pong forging": "offset pushed to 9.9996 s; 644 real commands judged stale",
    "junk flood": "16 watchdog trips; 347 real commands lost; 19 035 of 25 000 counted",
    "payload fuzzer": "28 of 10 205 fuzzed payloads counted nowhere",
    "argument fuzzer": "tracebacks for 13 bad arguments, 4 bad values accepted",
    "master status after its follower": '"follower down active"',
    "one Inspire link failure": "`device_error` 2",
    "resume after a 100 ms stall": "0.63 rad in one 5 ms sample",
    "liveliness spoofing": "(not in the issue)",
    "kill matrix: master × SIGKILL": "safe 20.5–20.9 ms after the last command (timeout 20 ms): held",
    "kill matrix: master × SIGSTOP": "held",
    "kill matrix: follower × SIGKILL": 'master showed "follower down active"',
    "kill matrix: follower × SIGSTOP": "held",
    "kill matrix: recorder × SIGKILL": "the recording lost (above)",
    "kill matrix: recorder × SIGSTOP": "held",
    "kill matrix: emulator × SIGKILL": "as documented, `device_error` 2",
    "kill matrix: emulator × SIGSTOP": "as documented, `device_error` 2",
}


def before(test: str) -> str:
    return next((v for k, v in BEFORE.items() if test.startswith(k)), "")


def order(test: str) -> int:
    return next((i for i, k in enumerate(BEFORE) if test.startswith(k)), len(BEFORE))


def render(rows: list[dict]) -> str:
    newest: dict[str, dict] = {}
    for row in rows:  # a test run twice keeps its last figures
        newest[row["test"]] = row
    out = ["| test | promised | before (issue #11) | measured |", "|---|---|---|---|"]
    for row in sorted(newest.values(), key=lambda r: order(r["test"])):
        cells = [row["test"], row["promise"], before(row["test"]), row["measured"]]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description="Render the reliability table from the fault-injection suite's JSON lines.",
        epilog="example: .venv/bin/python benchmarks/reliability_table.py runs/reliability.jsonl",
    )
    ap.add_argument("file", help="the JSON-lines file TELEIMPEDANCE_RELIABILITY_OUT named")
    args = ap.parse_args(argv)
    try:
        with open(args.file) as f:
            rows = [json.loads(line) for line in f if line.strip()]
    except (OSError, ValueError) as exc:
        print(f"reliability_table: {args.file}: {exc}", file=sys.stderr)
        return 2
    print(render(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
