"""EMG tele-impedance over the transport: master (sim EMG + sim stylus) and follower (sim arm) as processes on
loopback. The follower applies exactly the stiffness the master maps from the operator's ā, and goes safe
(the arm holds its pose at safe stiffness) when the master dies."""
from __future__ import annotations

import socket
import textwrap

from teleimpedance.runtime.cli import main
from teleimpedance.runtime.daemons.process import DaemonProcess

MS = 1_000_000
K_LOW, K_HIGH = 150.0, 1500.0  # [master] arm_stiffness_n_per_m defaults
SAFE_K = 300.0  # SimArm's safe translational stiffness


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_rig(tmp_path) -> str:
    assert main(["calibrate", "emg", "--driver", "sim", "--rest-s", "2", "--mvc-s", "2",
                 "--out", str(tmp_path / "cal.json")]) == 0
    fport, mport = free_port(), free_port()
    path = tmp_path / "rig.toml"
    path.write_text(textwrap.dedent(f"""
        [rig]
        name = "arm{fport}"
        [scheduler]
        status_hz = 10.0
        [follower]
        device = "arm"
        listen = ["tcp/127.0.0.1:{fport}"]
        [master]
        device = "arm"
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        emg_calibration = "cal.json"
        [devices.arm]
        kind = "arm"
        driver = "sim"
        [devices.emg]
        kind = "emg"
        driver = "sim"
        [devices.emg.settings]
        profile = "co-contraction-steps"   # 0, 0.2, 0.5, ... of MVC, 2 s each
        [devices.stylus]
        kind = "stylus"
        driver = "sim"
        [devices.stylus.settings]
        loop = true
    """))
    return str(path)


def is_mode(mode):
    return lambda e: e.get("event") == "mode" and e["mode"] == mode


def test_master_emg_and_stylus_drive_the_follower_arm_and_its_loss_makes_it_safe(tmp_path):
    rig = write_rig(tmp_path)
    with DaemonProcess("follower", rig) as follower:
        started = follower.wait_for(lambda e: e.get("event") == "started", timeout=30)
        assert started["device"] == "arm"
        master = DaemonProcess("master", rig).start()
        try:
            follower.wait_for(is_mode("active"), timeout=30)
            n0 = len(follower.events)
            # 5 s of control: the operator's co-contraction steps from rest to 0.2 and 0.5 of MVC meanwhile
            master.wait_for(lambda e: e.get("event") == "status" and e["emg"]["samples"] > 1000
                            and e["arm_states_received"] > 500, timeout=30)
            follower.wait_for(lambda e: e.get("event") == "status" and e["commands"]["received"] > 1000,
                              timeout=30, start=n0)
            m_status = master.latest_status()
            n = len(follower.events)
            master.kill()
            safe = follower.wait_for(is_mode("safe"), timeout=10, start=n)
            after = follower.wait_for(lambda e: e.get("event") == "status" and e["mode"] == "safe"
                                      and e["t_ns"] > safe["t_ns"] + 100 * MS, timeout=10, start=n)
        finally:
            master.kill()
    active = [e for e in follower.events[n0:n] if e.get("event") == "status" and e["mode"] == "active"]
    assert len(active) >= 5
    for e in active:  # the arm runs at the stiffness the master mapped from ā (eq. 5 carried to the arm)
        a, k = e["arm"]["activation"], e["arm"]["stiffness"][0]
        assert abs(k - (K_LOW + (K_HIGH - K_LOW) * a)) < 0.5, e["arm"]
        assert e["arm"]["stiffness"][1] == k and e["arm"]["stiffness"][2] == k
    ks = [e["arm"]["stiffness"][0] for e in active]
    assert max(ks) - min(ks) > 200  # it followed the operator's co-contraction steps
    assert m_status["follower_mode"] == "active" and m_status["follower_stiffness"] is not None
    assert m_status["emg"]["state"] == "tracking"
    # master gone: safe within the watchdog timeout (+ slack for a loaded machine), pose held at safe stiffness
    assert safe["reason"] in ("stale", "master_gone")
    assert safe["t_ns"] - safe["last_command_ns"] <= safe["timeout_ns"] + 3 * MS
    assert after["arm"]["stiffness"][:3] == [SAFE_K] * 3
    held = after["arm"]["position_m"]
    last_active = active[-1]["arm"]["position_m"]
    assert all(abs(h - p) < 0.05 for h, p in zip(held, last_active))  # no drop under gravity, no jump
    assert after["arm"]["errors"] == 0 and after["commands"]["bad"] == 0
