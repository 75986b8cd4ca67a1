"""Garbage, truncated, wrong-version and wrong-type payloads, and well-formed ones with absurd values (u64 stamps
at their maximum, NaN where a float must be finite, enum values that do not exist), on every key each daemon
subscribes to, are counted and dropped, or survived, while control continues (the follower stays active, the
master keeps commanding, both exit 0)."""

from __future__ import annotations

import textwrap
import time

import numpy as np
import zenoh

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import TransportConfig
from teleimpedance.runtime.transport.session import Transport
from tests.conftest import free_port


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
    return [
        b"\x00garbage\xff" * 3,
        good[: len(good) // 2],
        good[:2] + b"\x63" + good[3:],
        good[:3] + bytes([wrong_type]) + good[4:],
    ]


U64_MAX = (1 << 64) - 1
FOREIGN = 54321  # a source the daemons never adopted while their peer is fresh


def absurd_payloads(msg_type: int, now_ns: int, own_source: int) -> tuple[list[bytes], dict[str, int]]:
    """Well-formed payloads of ``msg_type`` with absurd values, and the drops (by reason) each key must count.

    ``now_ns``: a plausible send time (this host's clock, the daemons' too); ``own_source``: the receiving
    daemon's source id (its pongs are the ones it takes).
    """

    def enc(msg, send_ns=now_ns, source=FOREIGN, seq=1):
        return wire.encode(msg, source=source, seq=seq, send_ns=send_ns)

    z6, nan6 = np.zeros(6), np.full(6, np.nan)
    if msg_type == wire.MsgType.HAND_COMMAND:
        return [
            enc(wire.HandCommandMsg(z6), send_ns=U64_MAX),  # 584 years after boot
            enc(wire.HandCommandMsg(z6), send_ns=1 << 63),
            enc(wire.HandCommandMsg(nan6)),
            enc(wire.HandCommandMsg(z6, mode=255)),
            # plausible stamps, absurd values, from a second master: dropped as foreign
            enc(wire.HandCommandMsg(np.full(6, 1e30), max_forces=np.full(6, -1e30), source_ns=U64_MAX)),
        ], {"age": 2, "value": 2}
    if msg_type == wire.MsgType.HAND_STATE:
        return [
            enc(wire.HandStateMsg(z6, z6, z6), send_ns=U64_MAX),
            enc(wire.HandStateMsg(z6, z6, z6, mode=7)),
            enc(wire.HandStateMsg(z6, z6, z6, safe_reason=200)),
            enc(wire.HandStateMsg(z6, z6, z6, control_mode=9)),
            enc(wire.HandStateMsg(z6, z6, nan6)),
            # accepted: an applied command whose stamps put glove → applied at 584 years
            enc(
                wire.HandStateMsg(
                    z6,
                    z6,
                    np.full(6, 1e30),
                    cmd_seq=U64_MAX,
                    cmd_source_ns=now_ns,
                    cmd_applied_ns=U64_MAX,
                    cmd_recv_ns=U64_MAX,
                    stamp_ns=U64_MAX,
                    mode_since_ns=U64_MAX,
                    mode=wire.FollowerMode.ACTIVE,
                )
            ),
        ], {"age": 1, "value": 4}
    if msg_type == wire.MsgType.FEEDBACK:
        return [
            enc(wire.FeedbackMsg(np.zeros(5)), send_ns=U64_MAX),
            enc(wire.FeedbackMsg(np.full(5, np.nan))),
            enc(wire.FeedbackMsg(np.zeros(5), vib_amplitude=np.full(8, np.inf))),
            enc(wire.FeedbackMsg(np.zeros(5), vib_duration=np.full(8, np.nan))),
            # accepted: every location fires, onsets at the end of time, levels and pulses far out of range
            enc(
                wire.FeedbackMsg(
                    np.full(5, 1e30),
                    vib_count=(0xFFFF,) * 8,
                    vib_amplitude=np.full(8, -1e30),
                    vib_duration=np.full(8, 1e30),
                    vib_onset_ns=(U64_MAX,) * 8,
                )
            ),
        ], {"age": 1, "value": 3}
    if msg_type == wire.MsgType.PING:  # pings come from anyone (no clock offset to judge them by): answered
        return [enc(wire.PingMsg(), send_ns=U64_MAX), enc(wire.PingMsg(), send_ns=0, seq=U64_MAX)], {}
    if msg_type == wire.MsgType.PONG:  # answers to the receiver's own pings with stamps no clock can have
        return [
            enc(wire.PongMsg(own_source, U64_MAX, U64_MAX, 0)),
            enc(wire.PongMsg(own_source, 1, 0, U64_MAX)),
            enc(wire.PongMsg(own_source, 1, now_ns, now_ns), send_ns=U64_MAX),
        ], {}
    raise AssertionError(msg_type)


def test_bad_payloads_are_counted_and_control_continues(tmp_path):
    fport, mport = free_port(), free_port()
    rig_name = f"bad{fport}"
    rig = tmp_path / "rig.toml"
    rig.write_text(
        textwrap.dedent(f"""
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
    """)
    )
    with DaemonProcess("follower", str(rig)) as follower, DaemonProcess("master", str(rig)) as master:
        follower.wait_for(lambda e: e.get("event") == "mode" and e["mode"] == "active", timeout=30)
        after_activation = len(follower.events)
        # Connect to both daemons (zenoh peers do not forward each other's samples) and forge payloads on every
        # key they subscribe to, under the publisher roles they listen for.
        attacker = Transport(
            TransportConfig(),
            rig_name,
            "probe",
            listen=[],
            connect=[f"tcp/127.0.0.1:{fport}", f"tcp/127.0.0.1:{mport}"],
        ).open()
        keys = {
            f"teleimpedance/{rig_name}/master/command": wire.MsgType.HAND_COMMAND,  # follower
            f"teleimpedance/{rig_name}/master/pong": wire.MsgType.PONG,  # follower
            f"teleimpedance/{rig_name}/probe/ping": wire.MsgType.PING,  # both
            f"teleimpedance/{rig_name}/follower/state": wire.MsgType.HAND_STATE,  # master
            f"teleimpedance/{rig_name}/follower/feedback": wire.MsgType.FEEDBACK,  # master
            f"teleimpedance/{rig_name}/follower/pong": wire.MsgType.PONG,  # master
        }
        sources = {"follower": follower.events[0]["source"], "master": master.events[0]["source"]}
        receiver = {"master": "follower", "follower": "master"}  # publisher role of a key → who subscribes
        expected_absurd = {}
        try:
            # BLOCK: the counts below are exact, so the attacker's own session must not drop a payload when its
            # queue is full on a loaded machine (DROP, zenoh's default, lost 1 of 24 under two CPU hogs)
            pubs = {
                k: attacker.session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK) for k in keys
            }
            time.sleep(0.5)
            for _ in range(5):
                for k, t in keys.items():
                    for payload in bad_payloads(t):
                        pubs[k].put(payload)
                time.sleep(0.02)
            for k, t in keys.items():
                role = k.split("/")[2]
                own = sources[receiver.get(role, "follower")]
                payloads, expected_absurd[k] = absurd_payloads(t, time.monotonic_ns(), own)
                for payload in payloads:
                    pubs[k].put(payload)
                    time.sleep(0.005)  # one at a time: a ring of 8 keeps them all
            time.sleep(1.0)
        finally:
            attacker.close()
        cmd_key = f"teleimpedance/{rig_name}/master/command"

        def settled(e, keys_seen):  # every forged payload taken (drops as many as expected, or more: a failure)
            return (
                e.get("event") == "status"
                and e["latency"]["pongs_implausible"] >= 3
                and all(
                    e["bad_payloads"][k if "ping" not in k else f"teleimpedance/{rig_name}/*/ping"]
                    >= 20 + sum(expected_absurd[k].values())
                    for k in keys_seen
                )
            )

        fs = follower.wait_for(
            lambda e: settled(e, [k for k in keys if "/master/" in k]) and e["commands"]["foreign"] >= 1, timeout=10
        )
        try:
            ms = master.wait_for(lambda e: settled(e, [k for k in keys if "/follower/" in k]), timeout=10)
        except TimeoutError:
            last = [e for e in master.events if e.get("event") == "status"][-1]
            master.stop()  # its summary has every inlet's drops by reason
            inlets = (master.summary or {}).get("inlets", {})
            drops = {k: v.get("dropped") for k, v in inlets.items()}
            raise AssertionError(
                f"the master never counted every forged payload: {last['bad_payloads']}, {drops}"
            ) from None
        received_then = fs["commands"]["received"]
        later = follower.wait_for(
            lambda e: e.get("event") == "status" and e["commands"]["received"] > received_then + 50, timeout=10
        )
        mode_changes = [e for e in follower.events[after_activation:] if e.get("event") == "mode"]
    bad_f, bad_m = fs["bad_payloads"], ms["bad_payloads"]

    def drops(key):
        return 20 + sum(expected_absurd[key].values())

    assert bad_f[cmd_key] == drops(cmd_key) == 24
    assert fs["commands"]["bad_by_reason"] == {"magic": 5, "size": 5, "version": 5, "type": 5, "age": 2, "value": 2}
    assert fs["commands"]["foreign"] == 1 and fs["commands"]["sources"] == 1
    assert bad_f[f"teleimpedance/{rig_name}/master/pong"] == drops(f"teleimpedance/{rig_name}/master/pong")
    assert bad_f[f"teleimpedance/{rig_name}/*/ping"] == 20
    for stream in ("state", "feedback", "pong"):
        key = f"teleimpedance/{rig_name}/follower/{stream}"
        assert bad_m[key] == drops(key), stream
    assert bad_m[f"teleimpedance/{rig_name}/*/ping"] == 20
    # the forged pongs changed no clock offset: each daemon counted its three as implausible
    assert fs["latency"]["pongs_implausible"] == 3 and ms["latency"]["pongs_implausible"] == 3
    # what was accepted left the figures finite and plausible: no 584-year latency in a window
    for lat in (later["latency"], ms["latency"]):
        assert all(v is None or abs(v) < 3.6e6 for k, v in lat.items() if k.endswith("_ms")), lat
    assert ms["mode"] == "running" and ms["commands_sent"] > 0
    # control continued: still active, no extra mode change, commands keep flowing and applying
    assert later["mode"] == "active"
    assert mode_changes == []
    assert later["commands"]["gaps"] == 0 and later["watchdog"]["trips"] == 0
    assert follower.proc.returncode == 0 and master.proc.returncode == 0
