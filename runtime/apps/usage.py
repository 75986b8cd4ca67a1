"""Bad arguments to an entry point, and the checks the entry points share.

An entry point is a function that a CLI command and the child-process launcher (:mod:`.launch`) both call
with keyword arguments (``run_daemon``, ``run_recorder``, ``run_inspire_emulator``). It checks its own
arguments and raises :class:`UsageError`; both callers turn that into one line on stderr and exit status 2,
so the two paths reject the same values with the same message.
"""

from __future__ import annotations

import math


class UsageError(ValueError):
    """Bad arguments or an invalid input file; ``str()`` is the one-line message for the user (exit status 2):
    a control character in it (a newline in a fuzzed value or file name) is written as its escape."""

    def __str__(self) -> str:
        return one_line(super().__str__())


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newline, CR, NUL, ...) written as its Python escape."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


#: The longest time any command takes as an argument (31 years: its nanoseconds still fit an int64 clock).
MAX_SECONDS = 1e9


def check_seconds(label: str, value: float | None, *, optional: bool = False, zero: bool = False) -> None:
    """``value`` is a finite number of seconds, > 0 (``>= 0`` with ``zero``; ``None`` allowed with ``optional``),
    at most :data:`MAX_SECONDS`.

    ``label`` names the quantity in the message ("duration", "linger"), not a flag or a keyword: the same
    message serves ``--duration`` and ``duration_s=``.
    """
    if value is None and optional:
        return
    bound = ">= 0" if zero else "> 0"
    if value is None or isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise UsageError(f"{label} must be a finite number of seconds {bound}, got {value!r}")
    if value < 0 or (value == 0 and not zero):
        raise UsageError(f"{label} must be a finite number of seconds {bound}, got {value!r}")
    if value > MAX_SECONDS:
        raise UsageError(f"{label} must be at most {MAX_SECONDS:g} s, got {value!r}")


def check_endpoints(label: str, endpoints: object, *, required: bool = True) -> None:
    """``endpoints`` is a list of zenoh endpoints (at least one with ``required``); ``label`` names the argument."""
    from teleimpedance.runtime.transport.config import endpoint_problem

    if not isinstance(endpoints, list | tuple) or (required and not endpoints):
        raise UsageError(f"{label} needs at least one zenoh endpoint such as tcp/127.0.0.1:7447, got {endpoints!r}")
    for e in endpoints:
        problem = endpoint_problem(e)
        if problem is not None:
            raise UsageError(f"{label}: {problem}")


def check_input_file(label: str, path: object) -> None:
    """``path`` names a readable file (not a directory)."""
    from pathlib import Path

    if not isinstance(path, str | Path) or not str(path):
        raise UsageError(f"{label} must name a file, got {path!r}")
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{label} {path} is a directory; give the file in it")
    if not p.is_file():
        raise UsageError(f"{label} {path} not found")


def check_output_file(label: str, path: object) -> None:
    """``path`` names a file that can be created: not a directory, its folder not a file."""
    from pathlib import Path

    if not isinstance(path, str | Path) or not str(path):
        raise UsageError(f"{label} must name the file to write, got {path!r}")
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{label} {path} is a directory; give the name of a file in it")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{label} {path}: {parent} is not a directory")
            break


def check_number(label: str, value: object, low: float, high: float, *, low_open: bool = False, unit: str = "") -> None:
    """``value`` is a finite number in [``low``, ``high``] (``(low, high]`` with ``low_open``)."""
    import math

    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (low < value if low_open else low <= value) and value <= high  # type: ignore[operator]
    if not ok:
        span = f"{'>' if low_open else '>='} {low:g} and <= {high:g}"
        raise UsageError(f"{label} must be a finite number {span}{' ' + unit if unit else ''}, got {value!r}")


def check_count(label: str, value: object, low: int, high: int) -> None:
    """``value`` is an integer in [``low``, ``high``]: a number of trials, demos, nodes, workers. ``high`` is the
    documented bound beyond which the command would run for days or exhaust memory (say it in the option's help)."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise UsageError(f"{label} must be an integer from {low} to {high}, got {value!r}")


#: Bounds of options that several commands share (each command's --help says the one it uses).
#: Hidden nodes of an extreme learning machine (``--hidden``, ``--search``): its output weights solve an
#: (n × L) least-squares problem over n ≈ 10⁴ samples; Kinect §6.3 searched 1..100 and found 12 best.
MAX_HIDDEN_NODES = 2000
#: ELM seeds per node count (``--seeds``): each is a full fit and reproduction.
MAX_ELM_SEEDS = 100
#: LWR bandwidth ϑ (``--bandwidth``), s²: at 10⁴ s² the kernel's σ is 100 s, wider than any demonstration (the
#: sweep lasts about 10 s; Luo's ϑ is 2 s²), so the fit is one global line.
MAX_BANDWIDTH_S2 = 1e4
#: LLGMN components per motion (``--components``, M): the network has 6·M·H weights, and each component needs
#: teacher patterns of its own (the chapter uses M = 2).
MAX_LLGMN_COMPONENTS = 10


def check_node_counts(label: str, counts: object) -> None:
    """``counts`` is a non-empty list of ELM hidden-node counts, each 1..:data:`MAX_HIDDEN_NODES`."""
    if not isinstance(counts, list | tuple) or not counts:
        raise UsageError(f"{label} needs at least one node count, got {counts!r}")
    for n in counts:
        check_count(label, n, 1, MAX_HIDDEN_NODES)


def check_bind_address(label: str, address: object) -> None:
    """``address`` is an IPv4 or IPv6 address of this host to listen on, or ``localhost``."""
    import ipaddress

    if address == "localhost":
        return
    try:
        ipaddress.ip_address(address)  # type: ignore[arg-type]
    except ValueError:
        raise UsageError(
            f"{label} must be an IP address of this host to listen on (127.0.0.1: this host only; 0.0.0.0: every "
            f"interface), got {address!r}"
        ) from None


def check_output_dir(label: str, path: object) -> None:
    """``path`` names a folder that exists or can be created (not a file)."""
    from pathlib import Path

    if not isinstance(path, str | Path) or not str(path):
        raise UsageError(f"{label} must name a folder, got {path!r}")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{label} {path} is a file; give a folder")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{label} {path}: {parent} is not a folder")
            break
