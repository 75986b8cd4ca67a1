"""The rig-file fuzzer (issue #11, item 1): what ``config check`` accepts starts; what it refuses, it refuses
with one line and exit status 2.

Hypothesis writes rig files: a loopback rig of memory devices with one to three keys of the schema (every
section the daemons read, every key; the catalog is the schema itself, so a new key is fuzzed too) set to a
hostile value of any type: NaN, ±inf, 0, negative, 1e300, huge integers, empty or garbage strings, lists of the
wrong length or with non-finite items, tables, booleans where numbers belong. For each file ``config check``
runs in process; if it accepts the file, every daemon it says the file starts is started with ``run_daemon``
(in process, 0.15 s, no RT setup) and must run and stop with status 0; if it refuses it, stderr is one line.
"""

from __future__ import annotations

import gc
import math
import signal
import types
import typing

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.config import RigConfig
from teleimpedance.runtime.apps.config.rig import startable_roles
from teleimpedance.runtime.apps.daemons.run import run_daemon

from .harness import record, seed_value

SECTIONS = ("scheduler", "rt", "transport", "follower", "master")
#: Keys a fuzzed value must not touch: they would make the daemons wait for the network or run far longer (the
#: endpoints are fuzzed as strings in ``listen``; a peer to connect to is not what is tested).
FIXED = {("follower", "connect"), ("master", "connect"), ("rig", "name")}
BASE = {
    "rig": {"name": "fuzz"},
    "follower": {"listen": ["tcp/127.0.0.1:0"]},
    "master": {"listen": ["tcp/127.0.0.1:0"], "connect": []},
    "devices": {
        "hand": {"kind": "hand", "driver": "memory"},
        "glove": {"kind": "glove", "driver": "memory"},
    },
}


def catalog() -> list[tuple[str, str, object, object]]:
    out = []
    for section in SECTIONS:
        model = RigConfig.model_fields[section].annotation
        assert isinstance(model, type) and issubclass(model, BaseModel)
        for key, field in model.model_fields.items():
            sub = field.annotation
            if isinstance(sub, type) and issubclass(sub, BaseModel):  # a nested table ([rt.follower]): its keys
                for k, f in sub.model_fields.items():
                    out.append((section, f"{key}.{k}", f.annotation, f.get_default(call_default_factory=True)))
            elif (section, key) not in FIXED:
                out.append((section, key, field.annotation, field.get_default(call_default_factory=True)))
    return out


KEYS = catalog()
HOSTILE_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e300, -1e300, 1e-300, 5e-324, 2.0**63, 0.5]
HOSTILE_INTS = [0, -1, 1, 2, 3, 7, 10**11, -(10**11), 2**63 - 1, 2**64, 99, 100, 101, 1000, 4096, 20001]
HOSTILE_STRINGS = [
    "",
    " ",
    "garbage",
    "a/**",
    "../../etc/passwd",
    "missing.json5",
    "tcp/",
    "tcp/127.0.0.1:0",
    "é\u0000",
]


def scalar(annotation) -> st.SearchStrategy:
    """A hostile value for ``annotation``, usually of its own type, sometimes of another."""
    origin = typing.get_origin(annotation)
    own: st.SearchStrategy
    if origin is typing.Union or origin is types.UnionType:
        return st.one_of(*(scalar(a) for a in typing.get_args(annotation)))
    if origin is typing.Literal:
        own = st.sampled_from(typing.get_args(annotation)) | st.sampled_from(HOSTILE_STRINGS)
    elif origin is typing.Annotated:
        return scalar(typing.get_args(annotation)[0])
    elif origin is list:
        (item,) = typing.get_args(annotation)
        own = st.lists(scalar(item), max_size=8)
    elif annotation is bool:
        own = st.booleans()
    elif annotation is int:
        own = st.sampled_from(HOSTILE_INTS) | st.integers(-(2**70), 2**70)
    elif annotation is float:
        own = st.sampled_from(HOSTILE_FLOATS) | st.floats(allow_nan=True, allow_infinity=True)
    elif annotation is str:
        own = st.sampled_from(HOSTILE_STRINGS) | st.text(max_size=12)
    else:  # dict (transport.overrides) and anything else
        own = st.dictionaries(st.sampled_from(["no/such/key", "transport/link/tx/lease", "mode"]), scalar(int))
    other = st.sampled_from([math.nan, -1, "x", True, [1.0, 2.0], {"a": 1}])
    return st.one_of(own, own, own, other)


def plausible(default) -> st.SearchStrategy:
    """A value near the key's default (scaled, or one list item changed): most of these must be accepted and
    start, so the fuzzer also explores the accepting side."""
    if isinstance(default, bool) or default is None:
        return st.just(default)
    if isinstance(default, int | float):
        factor = st.sampled_from([0.5, 1, 2, 4, 10])
        return factor.map(lambda f: type(default)(default * f))
    if isinstance(default, list) and default:
        return st.tuples(st.integers(0, len(default) - 1), st.sampled_from([0.5, 1.5, -1.0])).map(
            lambda c: [x * c[1] if i == c[0] and isinstance(x, float) else x for i, x in enumerate(default)]
        )
    return st.just(default)


@st.composite
def rig_files(draw) -> dict:
    data = {k: dict(v) for k, v in BASE.items()}
    chosen = draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3, unique_by=lambda k: (k[0], k[1])))
    for section, key, annotation, default in chosen:
        table = data.setdefault(section, {})
        *nested, name = key.split(".")
        for part in nested:  # [rt.follower] and the like
            table = table.setdefault(part, {})
        table[name] = draw(scalar(annotation) | plausible(default))
    return data


def toml(data: dict) -> str:
    """A TOML document of ``data`` (strings quoted as TOML basic strings; NaN and inf as TOML writes them)."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, str):
            return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in v) + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{" + ", ".join(f'"{k}" = {value(x)}' for k, x in v.items()) + "}"

    lines = []
    for section, table in data.items():
        if section == "devices":
            for name, dev in table.items():
                lines.append(f"[devices.{name}]")
                lines += [f"{k} = {value(v)}" for k, v in dev.items()]
        else:
            lines.append(f"[{section}]")
            lines += [f"{k} = {value(v)}" for k, v in table.items() if not _is_table(section, k, v)]
            for k, v in table.items():
                if _is_table(section, k, v):
                    lines.append(f"[{section}.{k}]")
                    lines += [f"{kk} = {value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def _is_table(section: str, key: str, v) -> bool:
    """A nested table of the schema (``[rt.follower]``), written as its own TOML table."""
    model = RigConfig.model_fields[section].annotation if section in RigConfig.model_fields else None
    field = getattr(model, "model_fields", {}).get(key)
    sub = field.annotation if field is not None else None
    return isinstance(v, dict) and isinstance(sub, type) and issubclass(sub, BaseModel)


@pytest.fixture
def restore_process_state():
    """run_daemon in process installs SIGINT/SIGTERM handlers (and the scheduler its GC policy): put them back."""
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in handlers.items():
        signal.signal(s, h)
    gc.enable()


OUTCOMES: dict[str, int] = {"refused": 0, "started": 0, "starts nothing": 0}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@seed(seed_value())
@given(data=rig_files())
def test_what_config_check_accepts_starts_and_what_it_refuses_is_one_line(tmp_path, capfd, restore_process_state, data):
    path = tmp_path / "rig.toml"
    path.write_text(toml(data))
    capfd.readouterr()
    status = main(["config", "check", str(path)])
    out, err = capfd.readouterr()
    if status != 0:
        assert status == 2 and len(err.strip().splitlines()) == 1 and not out, (toml(data), err)
        OUTCOMES["refused"] += 1
        return
    from teleimpedance.runtime.apps.config import load_rig

    roles = startable_roles(load_rig(path))
    OUTCOMES["started" if roles else "starts nothing"] += 1
    for role in roles:
        rc = run_daemon(role, str(path), duration_s=0.15, no_rt=True, json_status=True)
        out, err = capfd.readouterr()
        assert rc == 0, (role, toml(data), err[-2000:])
        assert '"event": "summary"' in out, (role, toml(data), err[-2000:])


def test_zz_report_rig_fuzz_outcomes():
    """The fuzzer's tally for the reliability table (runs after the fuzzer, by name)."""
    total = sum(OUTCOMES.values())
    record(
        "rig-file fuzzer (hypothesis, 1–3 hostile keys)",
        "accepted ⇒ starts and stops with 0; refused ⇒ one line, exit 2",
        f"{total} files: {OUTCOMES['refused']} refused, {OUTCOMES['started']} started, "
        f"{OUTCOMES['starts nothing']} valid but start no daemon; 0 failures",
        **OUTCOMES,
    )
