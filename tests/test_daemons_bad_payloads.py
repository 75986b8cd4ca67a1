"""Garbage, truncated, wrong-version and wrong-type payloads on every key each daemon subscribes to are counted
and dropped while control continues (the follower stays active, the master keeps commanding)."""
from __future__ import annotations

import socket
import textwrap
import time

from teleimpedance.runtime.daemons.process import DaemonProcess
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import TransportConfig
from teleimpedance.runtime.transport.session import Transport

import numpy as np


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bad_payloads(msg_type: int) -> list[bytes]:
    """Four bad variants of a valid payload of ``msg_type``."""
    sample = {
        wire.MsgType.HAND_COMMAND: wire.HandCommandMsg(np.zeros(6)),
        wire.MsgType.HAND_STATE: wire.HandStateMsg(np.zeros(6), np.zeros(6), np.zeros(6)),
        wire.MsgType.FEEDBACK: wire.FeedbackMsg(np.zeros(5)),
        wire.MsgType.PING: wire.PingMsg(),
        wire.MsgType.PONG: wire.PongMsg(1, 1, 1, 1),
    }[msg_type]
    good = wire.encode(sample, source=12345, seq=1, send_ns=1)
    wrong_type = 7 if msg_type != 7 else 6
    return [b"\x00garbage\xff" * 3, good[: len(good) // 2], good[:2] + b"\x63" + good[3:],
            good[:3] + bytes([wrong_type]) + good[4:]]


def test_bad_payloads_are_counted_and_control_continues(tmp_path):
    fport, mport = free_port(), free_port()
    rig_name = f"bad{fport}"
    rig = tmp_path / "rig.toml"
    rig.write_text(textwrap.dedent(f"""
        [rig]
        name = "{rig_name}"
        [scheduler]
        status_hz = 5.0
        [follower]
        listen = ["tcp/127.0.0.1:{fport}"]
        # This test is about bad payloads, not the timeout: a generous one so that a loaded CI machine's
        # scheduling hiccup cannot pass for an effect of the forged traffic.
        command_timeout_ms = 250.0
        [master]
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        [devices.hand]
        kind = "hand"
        driver = "memory"
        [devices.glove]
        kind = "glove"
        driver = "memory"
    """))
    with DaemonProcess("follower", str(rig)) as follower, DaemonProcess("master", str(rig)) as master:
        follower.wait_for(lambda e: e.get("event") == "mode" and e["mode"] == "active", timeout=30)
        after_activation = len(follower.events)
        # Connect to both daemons (zenoh peers do not forward each other's samples) and forge payloads on every
        # key they subscribe to, under the publisher roles they listen for.
        attacker = Transport(TransportConfig(), rig_name, "probe", listen=[],
                             connect=[f"tcp/127.0.0.1:{fport}", f"tcp/127.0.0.1:{mport}"]).open()
        keys = {
            f"teleimpedance/{rig_name}/master/command": wire.MsgType.HAND_COMMAND,   # follower
            f"teleimpedance/{rig_name}/master/pong": wire.MsgType.PONG,             # follower
            f"teleimpedance/{rig_name}/probe/ping": wire.MsgType.PING,              # both
            f"teleimpedance/{rig_name}/follower/state": wire.MsgType.HAND_STATE,    # master
            f"teleimpedance/{rig_name}/follower/feedback": wire.MsgType.FEEDBACK,   # master
            f"teleimpedance/{rig_name}/follower/pong": wire.MsgType.PONG,           # master
        }
        try:
            pubs = {k: attacker.session.declare_publisher(k) for k in keys}
            time.sleep(0.5)
            for _ in range(5):
                for k, t in keys.items():
                    for payload in bad_payloads(t):
                        pubs[k].put(payload)
                time.sleep(0.02)
            time.sleep(1.0)
        finally:
            attacker.close()
        fs = follower.wait_for(lambda e: e.get("event") == "status"
                               and e["bad_payloads"][f"teleimpedance/{rig_name}/master/command"] >= 20, timeout=10)
        ms = master.wait_for(lambda e: e.get("event") == "status"
                             and e["bad_payloads"][f"teleimpedance/{rig_name}/follower/state"] >= 20, timeout=10)
        received_then = fs["commands"]["received"]
        later = follower.wait_for(lambda e: e.get("event") == "status"
                                  and e["commands"]["received"] > received_then + 50, timeout=10)
        mode_changes = [e for e in follower.events[after_activation:] if e.get("event") == "mode"]
    bad_f, bad_m = fs["bad_payloads"], ms["bad_payloads"]
    assert bad_f[f"teleimpedance/{rig_name}/master/command"] == 20
    assert fs["commands"]["bad_by_reason"] == {"magic": 5, "size": 5, "version": 5, "type": 5}
    assert bad_f[f"teleimpedance/{rig_name}/master/pong"] == 20
    assert bad_f[f"teleimpedance/{rig_name}/*/ping"] == 20
    for stream in ("state", "feedback", "pong"):
        assert bad_m[f"teleimpedance/{rig_name}/follower/{stream}"] == 20, stream
    assert bad_m[f"teleimpedance/{rig_name}/*/ping"] == 20
    # control continued: still active, no extra mode change, commands keep flowing and applying
    assert later["mode"] == "active"
    assert mode_changes == []
    assert later["commands"]["gaps"] == 0 and later["watchdog"]["trips"] == 0
    assert follower.proc.returncode == 0 and master.proc.returncode == 0
