"""The demo of teleoperation by posture (``teleimpedance demo --mode skeleton``): its live view and its report.

The run is the hand demo's (:mod:`.supervisor`: follower, recorder, master as children on loopback); this module
says what to show. Live: control on/off (the master's hand-state switch), the operator's confirmed hand states,
the follower's mode and arms, camera → arm latency. Report (``summary.json``, printed, ``posture.png``): the
switch events, latency (round trip, camera frame → arm command applied, command age), and how well the arms
tracked the commands while control was on, from the recording: the RMS, per robot joint, of the measured joint
minus the newest commanded target (``joint_state`` against ``joint_command``, both on the recorder's clock).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from teleimpedance.runtime.apps.demo.report import _lat, _strip_hist, _timing_rows

JOINTS = ("base_yaw", "shoulder_pitch", "elbow_pitch", "wrist_roll", "wrist_pitch", "tool_roll")


def _ms(v) -> str:
    return "-" if v is None else f"{v:.1f}"


class PostureView:
    """Live view of the posture demo (the hand demo's ``LiveView`` interface)."""

    def __init__(self) -> None:
        self.events: list[str] = []
        self._engaged: bool | None = None

    def note(self, line: str) -> None:
        self.events.append(line)
        del self.events[:-6]

    def observe(self, follower: dict | None, master: dict | None, elapsed: float | None = None) -> list[str]:
        new = []
        if master:
            engaged = master["switch"]["engaged"]
            if self._engaged is not None and engaged != self._engaged:
                new.append(f"control switched {'on' if engaged else 'off'} by the operator's left hand")
            self._engaged = engaged
        stamp = "" if elapsed is None else f"{elapsed:.1f} s: "
        for line in new:
            self.note(stamp + line)
        return new

    @staticmethod
    def _figures(follower: dict | None, master: dict | None) -> dict:
        f, m = follower or {}, master or {}
        arms = f.get("arms") or {}
        sw = m.get("switch") or {}
        return {
            "mode": f.get("mode", "-"),
            "reason": f.get("reason", ""),
            "engaged": sw.get("engaged"),
            "hands": f"{sw.get('left_hand', '-')} / {sw.get('right_hand', '-')}",
            "grippers": sw.get("grippers"),
            "right": (arms.get("joints") or {}).get("right"),
            "left": (arms.get("joints") or {}).get("left"),
            "frames": (m.get("tracker") or {}).get("frames"),
            "c2a": (m.get("latency") or {}).get("camera_to_arm_p50_ms"),
            "rtt": (f.get("latency") or {}).get("rtt_p50_ms"),
            "overruns": (f.get("loop") or {}).get("overruns", 0),
        }

    @staticmethod
    def _deg(q) -> str:
        return "-" if not q else " ".join(f"{np.degrees(x):5.0f}" for x in q)

    def line(self, follower: dict | None, master: dict | None, elapsed: float) -> str:
        x = self._figures(follower, master)
        on = "-" if x["engaged"] is None else ("on" if x["engaged"] else "off")
        return (
            f"[{elapsed:5.1f} s] control {on} | hands {x['hands']} | follower {x['mode']} | "
            f"R [{self._deg(x['right'])}]° | camera→arm p50 {_ms(x['c2a'])} ms | rtt p50 {_ms(x['rtt'])} ms | "
            f"frames {x['frames']}"
        )

    def table(self, follower: dict | None, master: dict | None, elapsed: float) -> Table:
        x = self._figures(follower, master)
        t = Table(title=f"teleimpedance demo (posture) — {elapsed:.1f} s", title_justify="left", show_header=False)
        t.add_column("what", style="bold")
        t.add_column("value")
        on = "-" if x["engaged"] is None else ("on" if x["engaged"] else "off")
        t.add_row("control", f"{on} (left hand: Lasso → Open → Closed on, Lasso → Closed → Open off)")
        t.add_row("operator hands", f"{x['hands']} (left / right), grippers {x['grippers']}")
        t.add_row("follower", f"{x['mode']} ({x['reason']}), overruns {x['overruns']}")
        t.add_row("right arm", f"[{self._deg(x['right'])}]° (base yaw … tool roll)")
        t.add_row("left arm", f"[{self._deg(x['left'])}]°")
        t.add_row("latency", f"camera → arm p50 {_ms(x['c2a'])} ms, rtt p50 {_ms(x['rtt'])} ms")
        t.add_row("tracker", f"{x['frames']} frames")
        for line in self.events[-4:]:
            t.add_row("event", line)
        return t


def read_tracking(mcap_path: Path) -> dict | None:
    """From the recording: times (s), commanded and measured joints (n, 2, 6) at each state, engaged, active."""
    from teleimpedance.runtime.apps.demos import DemoError, _messages
    from teleimpedance.runtime.transport import wire

    try:
        streams, first = _messages(mcap_path, ("joint_state", "joint_command"))
    except DemoError:
        return None
    states, commands = streams["joint_state"], streams["joint_command"]
    if not states or not commands or first is None:
        return None
    tc = np.array([t for t, _ in commands], dtype=np.int64)
    qc = np.array([[f["right"], f["left"]] for _, f in commands])
    ts = np.array([t for t, _ in states], dtype=np.int64)
    idx = np.searchsorted(tc, ts, side="right") - 1  # the newest command at each state
    keep = idx >= 0
    return {
        "t": (ts[keep] - first) / 1e9,
        "commanded": qc[idx[keep]],
        "measured": np.array([[f["right"], f["left"]] for _, f in states])[keep],
        "engaged": np.array([bool(f["engaged"]) for _, f in states])[keep],
        "active": np.array([f["mode"] == wire.FollowerMode.ACTIVE for _, f in states])[keep],
    }


def tracking_error(track: dict | None, settle_s: float = 1.0) -> dict | None:
    """RMS (deg) per robot arm and joint of measured − commanded while engaged and active, from ``settle_s`` after
    each switch on (the arm first travels from where it was to the operator's posture)."""
    if track is None:
        return None
    on = track["engaged"] & track["active"]
    t = track["t"]
    starts = t[np.flatnonzero(np.diff(on.astype(int)) == 1) + 1]
    settled = on.copy()
    for s in starts:
        settled &= ~((t >= s) & (t < s + settle_s))
    if on[0]:
        settled &= t >= t[0] + settle_s
    if settled.sum() < 10:
        return None
    err = np.degrees(track["measured"][settled] - track["commanded"][settled])
    rms = np.sqrt((err**2).mean(axis=0))
    return {
        "samples": int(settled.sum()),
        "rms_deg": {
            arm: dict(zip(JOINTS, [round(float(x), 2) for x in rms[i]], strict=True))
            for i, arm in enumerate(("right", "left"))
        },
        "max_rms_deg": round(float(rms.max()), 2),
    }


def build_posture_summary(
    *,
    rig_path,
    run_dir: Path,
    duration_s: float,
    follower: dict | None,
    master: dict | None,
    recording: dict | None,
    mcap_path: Path,
    exit_codes: dict,
    interrupted: bool,
    error: str | None,
    stderr: dict,
    pids: dict | None = None,
) -> dict:
    ok = error is None and follower is not None and master is not None and all(rc == 0 for rc in exit_codes.values())
    rtt, c2a, age = _lat(master, "rtt"), _lat(master, "camera_to_arm"), _lat(follower, "command_age")
    track = read_tracking(mcap_path) if mcap_path.exists() else None
    return {
        "ok": ok,
        "error": error,
        "interrupted": interrupted,
        "mode": "skeleton",
        "rig": str(rig_path),
        "run_dir": str(run_dir),
        "duration_s": round(duration_s, 3),
        "switch": (master or {}).get("switch"),
        "latency_ms": {
            "rtt_p50": rtt.get("p50"),
            "rtt_p99": rtt.get("p99"),
            "camera_to_arm_p50": c2a.get("p50"),
            "camera_to_arm_p99": c2a.get("p99"),
            "camera_to_arm_count": c2a.get("count", 0),
            "command_age_p50": age.get("p50"),
            "command_age_p99": age.get("p99"),
            "master": {
                k: _strip_hist(v) for k, v in ((master or {}).get("latency_ms") or {}).items() if isinstance(v, dict)
            },
            "follower": {
                k: _strip_hist(v) for k, v in ((follower or {}).get("latency_ms") or {}).items() if isinstance(v, dict)
            },
        },
        "tracking": tracking_error(track),
        "timing": {"follower": _timing_rows(follower), "master": _timing_rows(master)},
        "follower": {k: (follower or {}).get(k) for k in ("mode", "commands", "watchdog", "bad_payloads")},
        "master": {k: (master or {}).get(k) for k in ("commands_sent", "tracker", "bad_payloads")},
        "recording": {"file": str(mcap_path), **(recording or {})},
        "exit_codes": exit_codes,
        "pids": pids or {},
        "stderr_tail": stderr if not ok else {},
    }


def print_posture_report(summary: dict, console: Console) -> None:
    t = Table(title="teleoperation by posture", title_justify="left", show_header=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    sw = summary.get("switch") or {}
    t.add_row("switch", f"on {sw.get('on', 0)} times, off {sw.get('off', 0)} times (the operator's left hand)")
    lat = summary["latency_ms"]
    t.add_row(
        "latency",
        f"camera → arm p50 {_ms(lat['camera_to_arm_p50'])} ms, p99 {_ms(lat['camera_to_arm_p99'])} ms "
        f"({lat['camera_to_arm_count']} commands); rtt p50 {_ms(lat['rtt_p50'])} ms",
    )
    tr = summary.get("tracking")
    if tr:
        for arm, rms in tr["rms_deg"].items():
            t.add_row(f"{arm} arm RMS", " ".join(f"{k} {v:.1f}°" for k, v in rms.items()))
    else:
        t.add_row("tracking", "no engaged span long enough in the recording")
    t.add_row("recording", str(summary["recording"]["file"]))
    if summary.get("error"):
        t.add_row("error", summary["error"])
    console.print(t)


def write_posture_plots(summary: dict, mcap_path: Path, run_dir: Path) -> list[str]:
    """``posture.png``: the robot right arm's commanded and measured shoulder and elbow pitch, control on shaded."""
    track = read_tracking(mcap_path) if mcap_path.exists() else None
    if track is None:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    t = track["t"]
    for ax, j in zip(axes, (0, 1, 2), strict=True):
        ax.plot(t, np.degrees(track["commanded"][:, 0, j]), "k--", lw=1, label="commanded (operator's posture)")
        ax.plot(t, np.degrees(track["measured"][:, 0, j]), "C2", lw=1.5, label="measured")
        ax.fill_between(t, 0, 1, where=track["engaged"], transform=ax.get_xaxis_transform(), color="C0", alpha=0.1)
        ax.set_ylabel(f"{JOINTS[j]} (°)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("robot right arm (driven by the operator's left arm); shaded: control on")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    path = run_dir / "posture.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [str(path)]
