"""Demonstrations as arrays: tele-impedance demos from MCAP recordings, joint-space demos from plain files.

**Cartesian skill demos** (``teleimpedance learn skill``). A demonstration is an MCAP file written by
``teleimpedance record`` while the operator teleoperated the arm, or a marked span of one
(``FILE.mcap@START:END``, seconds since the file's first message; either end may be left out). From it:

- the slave's end-effector position from ``…/follower/arm_state`` (the paper learns from the slave's motion,
  Luo §3.2.1), only while the follower was ``active``;
- the operator's stiffness ā from ``…/master/arm_command`` (``activation``: the ā the command's stiffness
  was mapped from);

on the recorder's receive clock (MCAP ``log_time``), both streams interpolated linearly onto one uniform grid
of ``rate_hz`` (200 Hz) over the time both cover. Rows ``[P_x, P_y, P_z, ā]``. Both the ``wire`` and the
``json`` recorder encodings are read. A folder stands for every ``*.mcap`` in it, sorted by name.

**Joint-space demos** (``teleimpedance learn motion``, ``experiment elm``): plain arrays ``(t, joints)``,
stored as ``.npz`` (``t`` (n,), ``joints`` (n, d), optional ``names`` (d,)) or ``.csv`` (a header
``t,<name>,...``, one row per sample), or **skeleton recordings**: MCAP files of teleoperation by posture
(``teleimpedance record`` of the two ``device = "skeleton"`` daemons, or ``experiments/posture.py``). From those,
every span in which control was on (``…/follower/joint_state`` of an active follower with ``engaged`` set, no
gap over 0.5 s) of at least 1 s is one demonstration: the robot arm's measured joints (the paper records the
robot's joint angles, §6.2; ``joints = "right"``, ``"left"`` or ``"both"``) or the operator's space-vector angles
of the commands in that span (``"angles"``: ``…/master/joint_command``), at their recorded times.

What must hold: a file that is not readable, has no usable samples in the span, or mixes widths raises
:class:`DemoError` naming the file and what to do; nothing is guessed.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleimpedance.runtime.apps.usage import UsageError
from teleimpedance.runtime.transport import keys, wire

DEFAULT_RATE_HZ = 200.0


class DemoError(UsageError):
    """A demonstration that cannot be used (the CLI exits 2 with its one line)."""


@dataclass(frozen=True)
class DemoSource:
    path: Path
    start_s: float | None = None
    end_s: float | None = None

    @property
    def label(self) -> str:
        if self.start_s is None and self.end_s is None:
            return self.path.name
        lo = "" if self.start_s is None else f"{self.start_s:g}"
        hi = "" if self.end_s is None else f"{self.end_s:g}"
        return f"{self.path.name}@{lo}:{hi}"


@dataclass(frozen=True)
class Demo:
    source: str  # file (and span) it came from
    t: np.ndarray  # (n,) s since the start of the demo, uniform
    rows: np.ndarray  # (n, k)
    names: tuple[str, ...]

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0


def parse_sources(args: Iterable[str], suffix: str = ".mcap") -> list[DemoSource]:
    """``FILE``, ``FILE@START:END`` or a folder (every ``*suffix`` in it) → sources, in order."""
    out: list[DemoSource] = []
    for arg in args:
        path_text, _, span = str(arg).partition("@")
        path = Path(path_text)
        if path.is_dir():
            if span:
                raise DemoError(f"{arg}: a span applies to one file, not a folder")
            found = sorted(path.glob(f"*{suffix}"))
            if not found:
                raise DemoError(f"{path}: no *{suffix} files in this folder")
            out.extend(DemoSource(p) for p in found)
            continue
        start = end = None
        if span:
            lo, sep, hi = span.partition(":")
            try:
                start = float(lo) if lo else None
                end = float(hi) if hi else None
            except ValueError:
                sep = ""
            if not sep or (start is not None and end is not None and end <= start):
                raise DemoError(f"{arg}: a span is FILE@START:END in seconds with END > START, e.g. demo.mcap@2:12.5")
        out.append(DemoSource(path, start, end))
    return out


# ------------------------------------------------------------------------------------------- MCAP (Cartesian)
def _messages(
    path: Path, streams: tuple[str, ...] = ("arm_state", "arm_command")
) -> tuple[dict[str, list[tuple[int, dict]]], int | None]:
    """Per stream name (``arm_state``, ``arm_command``): ``(log_time_ns, fields)`` in file order; first log time."""
    from mcap.reader import make_reader

    decoders = {s: wire.Decoder(keys.STREAMS[s].msg_type) for s in streams}
    out: dict[str, list[tuple[int, dict]]] = {s: [] for s in decoders}
    first: int | None = None
    try:
        with path.open("rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                first = message.log_time if first is None else min(first, message.log_time)
                parsed = keys.parse(channel.topic)
                if parsed is None or parsed[2] not in decoders:
                    continue
                if channel.message_encoding == "json":
                    fields = json.loads(message.data)
                else:
                    got = decoders[parsed[2]].decode(message.data)
                    if got is None:
                        continue
                    fields = wire.message_dict(*got)
                out[parsed[2]].append((message.log_time, fields))
    except OSError as exc:
        raise DemoError(
            f"{path}: cannot read ({exc.strerror or exc}); give an MCAP file from 'teleimpedance record'"
        ) from exc
    except Exception as exc:  # the mcap reader's own errors: not an MCAP file, truncated
        raise DemoError(
            f"{path}: not a readable MCAP file ({exc}); give one written by 'teleimpedance record'"
        ) from exc
    return out, first


def load_skill_demo(source: DemoSource, rate_hz: float = DEFAULT_RATE_HZ) -> Demo:
    """One Cartesian demonstration: rows ``[P_x, P_y, P_z, ā]`` on a uniform ``rate_hz`` grid (module docstring)."""
    streams, first = _messages(source.path)
    active = int(wire.FollowerMode.ACTIVE)
    states = [(t, f["position"]) for t, f in streams["arm_state"] if f.get("mode") == active]
    commands = [(t, f["activation"]) for t, f in streams["arm_command"] if f.get("activation") is not None]
    if not states or not commands or first is None:
        raise DemoError(
            f"{source.label}: needs arm_state messages of an active follower and arm_command messages (got "
            f"{len(states)} and {len(commands)}); record both daemons: teleimpedance record --connect <follower> "
            "--connect <master>"
        )
    ts = (np.array([t for t, _ in states], dtype=np.int64) - first) / 1e9
    pos = np.array([p for _, p in states], dtype=np.float64)
    tc = (np.array([t for t, _ in commands], dtype=np.int64) - first) / 1e9
    act = np.array([a for _, a in commands], dtype=np.float64)
    lo = max(ts[0], tc[0], source.start_s if source.start_s is not None else -np.inf)
    hi = min(ts[-1], tc[-1], source.end_s if source.end_s is not None else np.inf)
    step = 1.0 / rate_hz
    if not hi - lo >= 2 * step:
        raise DemoError(
            f"{source.label}: the span {lo:.3f}..{hi:.3f} s holds no demonstration (the file's arm states and "
            f"commands cover {max(ts[0], tc[0]):.3f}..{min(ts[-1], tc[-1]):.3f} s); check the @START:END span"
        )
    grid = lo + np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1) * step  # (0.7 − 0.2)/0.005 is 99.99…
    ts, order = np.unique(ts, return_index=True)
    pos = pos[order]
    tc, order = np.unique(tc, return_index=True)
    act = act[order]
    rows = np.column_stack([np.interp(grid, ts, pos[:, k]) for k in range(3)] + [np.interp(grid, tc, act)])
    return Demo(source.label, grid - grid[0], rows, ("x_m", "y_m", "z_m", "a"))


def load_skill_demos(args: Sequence[str], rate_hz: float = DEFAULT_RATE_HZ) -> list[Demo]:
    return [load_skill_demo(s, rate_hz) for s in parse_sources(args, ".mcap")]


def write_skill_demo_mcap(
    path: str | Path,
    t_ns: np.ndarray,
    position: np.ndarray,
    activation: np.ndarray,
    stiffness: np.ndarray,
    *,
    rig: str = "sim",
) -> Path:
    """Write what ``teleimpedance record`` writes for a teleoperated demo (the ``arm_state`` of an active
    follower and the master's ``arm_command``, wire encoding, log time = ``t_ns``): how a lockstep experiment
    hands its demonstrations to the same loader as a real recording."""
    from teleimpedance.runtime.apps.recorder import McapSink

    sink = McapSink(path, "wire")
    state_key = keys.key(rig, "follower", "arm_state")
    command_key = keys.key(rig, "master", "arm_command")
    eye = np.eye(3)
    zero6 = np.zeros(6)
    try:
        for k in range(len(t_ns)):
            stamp = int(t_ns[k])
            cmd = wire.ArmCommandMsg(
                position=position[k], stiffness=stiffness[k], activation=float(activation[k]), source_ns=stamp
            )
            sink.write_sample(command_key, wire.encode(cmd, source=1, seq=k + 1, send_ns=stamp), stamp)
            state = wire.ArmStateMsg(
                position=position[k],
                rotation=eye,
                velocity=zero6,
                wrench=zero6,
                stiffness=stiffness[k],
                stamp_ns=stamp,
                cmd_seq=k + 1,
                mode=wire.FollowerMode.ACTIVE,
            )
            sink.write_sample(state_key, wire.encode(state, source=2, seq=k + 1, send_ns=stamp), stamp)
    finally:
        sink.close()
    return Path(path)


# ------------------------------------------------------------------------------------------- joint demos
def save_joint_demo(path: str | Path, t: np.ndarray, joints: np.ndarray, names: Sequence[str] | None = None) -> Path:
    """``.npz`` or ``.csv`` by the suffix (module docstring)."""
    p = Path(path)
    t = np.asarray(t, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64).reshape(t.size, -1)
    names = tuple(names) if names is not None else tuple(f"q{k}" for k in range(joints.shape[1]))
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix == ".csv":
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", *names])
            w.writerows([[repr(float(a)) for a in (ti, *row)] for ti, row in zip(t, joints, strict=True)])
    else:
        np.savez(p, t=t, joints=joints, names=np.array(names))
    return p


def load_joint_demo(source: DemoSource) -> Demo:
    """One joint-space demonstration from ``.npz`` or ``.csv``, resampled uniformly at its median step."""
    p = source.path
    try:
        if p.suffix == ".csv":
            with p.open(newline="") as fh:
                rows = list(csv.reader(fh))
            header, body = rows[0], np.array(rows[1:], dtype=np.float64)
            if header[0] != "t":
                raise ValueError("the first column must be t")
            t, joints, names = body[:, 0], body[:, 1:], tuple(header[1:])
        else:
            with np.load(p, allow_pickle=False) as z:
                t, joints = np.array(z["t"], dtype=np.float64), np.array(z["joints"], dtype=np.float64)
                names = (
                    tuple(str(n) for n in z["names"])
                    if "names" in z
                    else tuple(f"q{k}" for k in range(joints.shape[1]))
                )
    except (OSError, KeyError, ValueError, IndexError) as exc:
        raise DemoError(
            f"{p}: not a joint demo ({exc}); write .npz with t and joints, or .csv with a t,... header"
        ) from exc
    if joints.ndim != 2 or joints.shape[0] != t.size or t.size < 3 or not np.isfinite(joints).all():
        raise DemoError(f"{p}: needs t (n >= 3,) and finite joints (n, d), got {t.shape} and {joints.shape}")
    keep = np.ones(t.size, dtype=bool)
    if source.start_s is not None:
        keep &= t >= t[0] + source.start_s
    if source.end_s is not None:
        keep &= t <= t[0] + source.end_s
    t, joints = t[keep], joints[keep]
    if t.size < 3 or not (np.diff(t) > 0).all():
        raise DemoError(f"{source.label}: needs at least 3 samples in strictly increasing time")
    step = float(np.median(np.diff(t)))
    grid = np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1) * step
    rows = np.column_stack([np.interp(grid, t - t[0], joints[:, k]) for k in range(joints.shape[1])])
    return Demo(source.label, grid, rows, names)


SKELETON_JOINTS = ("right", "left", "both", "angles")
_ARM_JOINT_NAMES = ("base_yaw", "shoulder_pitch", "elbow_pitch", "wrist_roll", "wrist_pitch", "tool_roll")
_ANGLE_NAMES = ("shoulder_pitch", "shoulder_yaw", "shoulder_roll", "elbow_pitch", "elbow_roll", "hand_yaw")
MAX_GAP_S = 0.5
MIN_SPAN_S = 1.0


def load_skeleton_demos(source: DemoSource, joints: str = "right") -> list[Demo]:
    """The engaged spans of one skeleton recording, each a demonstration (module docstring)."""
    if joints not in SKELETON_JOINTS:
        raise DemoError(f"skeleton joints must be one of {', '.join(SKELETON_JOINTS)}, got {joints!r}")
    streams, first = _messages(source.path, ("joint_state", "joint_command"))
    active = int(wire.FollowerMode.ACTIVE)
    on = [(t, f) for t, f in streams["joint_state"] if f.get("mode") == active and f.get("engaged")]
    if not on or first is None:
        raise DemoError(
            f"{source.label}: no joint_state of an active, engaged follower (got {len(streams['joint_state'])} "
            "joint states): record both skeleton daemons while control is switched on"
        )
    t_on = (np.array([t for t, _ in on], dtype=np.int64) - first) / 1e9
    lo = source.start_s if source.start_s is not None else -np.inf
    hi = source.end_s if source.end_s is not None else np.inf
    breaks = np.flatnonzero(np.diff(t_on) > MAX_GAP_S) + 1
    demos = []
    for k, idx in enumerate(np.split(np.arange(len(on)), breaks)):
        a, b = max(t_on[idx[0]], lo), min(t_on[idx[-1]], hi)
        if b - a < MIN_SPAN_S:
            continue
        if joints == "angles":
            rows_t = [
                ((t - first) / 1e9, f["angles"]) for t, f in streams["joint_command"] if a <= (t - first) / 1e9 <= b
            ]
            names: tuple[str, ...] = tuple(
                f"{side}_{n}" for side in ("human_left", "human_right") for n in _ANGLE_NAMES
            )
        else:
            sel = [i for i in idx if a <= t_on[i] <= b]
            pick = {"right": ("right",), "left": ("left",), "both": ("right", "left")}[joints]
            rows_t = [(t_on[i], [x for side in pick for x in on[i][1][side]]) for i in sel]
            names = tuple(f"{side}_{n}" for side in pick for n in _ARM_JOINT_NAMES)
        if len(rows_t) < 3:
            continue
        t = np.array([r[0] for r in rows_t])
        values = np.array([r[1] for r in rows_t], dtype=np.float64)
        t, order = np.unique(t, return_index=True)
        values = values[order]
        step = float(np.median(np.diff(t)))
        grid = np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1) * step
        rows = np.column_stack([np.interp(grid, t - t[0], values[:, c]) for c in range(values.shape[1])])
        demos.append(Demo(f"{source.label}#{k + 1}", grid, rows, names))
    if not demos:
        raise DemoError(f"{source.label}: no span of control on lasted {MIN_SPAN_S:g} s (check the @START:END span)")
    return demos


def load_joint_demos(args: Sequence[str], skeleton_joints: str = "right") -> list[Demo]:
    """Joint demos from ``.npz``/``.csv`` files, skeleton recordings (``.mcap``: every engaged span) or folders."""
    sources: list[DemoSource] = []
    for arg in args:
        path = Path(str(arg).partition("@")[0])
        if path.is_dir():
            found = sorted(list(path.glob("*.npz")) + list(path.glob("*.csv")) + list(path.glob("*.mcap")))
            if not found:
                raise DemoError(f"{path}: no *.npz, *.csv or *.mcap joint demos in this folder")
            sources.extend(DemoSource(p) for p in found)
        else:
            sources.extend(parse_sources([arg], path.suffix or ".npz"))
    out: list[Demo] = []
    for s in sources:
        out.extend(load_skeleton_demos(s, skeleton_joints) if s.path.suffix == ".mcap" else [load_joint_demo(s)])
    return out
