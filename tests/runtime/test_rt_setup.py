"""A daemon's RT setup on this machine: zenoh's threads at their own FIFO priority (also threads zenoh starts
later), the CPU latency request held open while running and closed after, and, without privileges, every step
still reported with its reason and the setting that enables it.

Each case runs in a child process (SCHED_FIFO, affinity, locked memory and dropped privileges never leak into the
test run). The privileged cases need root (these machines run as root); the unprivileged case drops to ``nobody``
inside the child after zenoh has started, with RLIMIT_RTPRIO 0 and a 64 KiB RLIMIT_MEMLOCK: the kernel refuses."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.geteuid() == 0 and os.path.exists("/dev/cpu_dma_latency") and len(os.sched_getaffinity(0)) >= 2
needs_root = pytest.mark.skipif(not ROOT, reason="needs root, /dev/cpu_dma_latency and 2 CPUs")

PRELUDE = r"""
import ctypes, json, os, resource, struct, sys, threading, time
import zenoh
from teleimpedance.runtime.apps.config import parse_rig
from teleimpedance.runtime.apps.loop_setup import build_scheduler
RT = {"cpu_affinity": "auto", "mlockall": True, "cpu_latency_us": 0, "zenoh_fifo_priority": 50,
      "follower": {"sched_fifo_priority": 80}, "master": {"sched_fifo_priority": 70}}
rig = parse_rig({"rig": {"name": "t"}, "rt": RT})
def cfg(listen=(), connect=()):
    c = zenoh.Config()
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c
def threads():
    out = {}
    for t in os.listdir("/proc/self/task"):
        tid = int(t)
        name = open(f"/proc/self/task/{t}/comm").read().strip()
        out[name + ":" + t] = [os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority,
                               sorted(os.sched_getaffinity(tid))]
    return out
"""

PRIVILEGED = (
    PRELUDE
    + r"""
port = int(sys.argv[1])
a = zenoh.open(cfg(listen=[f"tcp/127.0.0.1:{port}"]))
_, setup = build_scheduler(rig, role="follower")
held_fd = setup.latency.fd
link = os.readlink(f"/proc/self/fd/{held_fd}")
rd = os.open("/dev/cpu_dma_latency", os.O_RDONLY)
value = struct.unpack("=i", os.read(rd, 4))[0]
os.close(rd)
before = threads()
b = zenoh.open(cfg(connect=[f"tcp/127.0.0.1:{port}"]))  # a peer connects: zenoh starts its rx/tx threads
time.sleep(0.5)
late = threads()
setup.threads.step(0, 0.001)
after = threads()
spawned = {}
t = threading.Thread(target=lambda: spawned.update(policy=os.sched_getscheduler(0)))
t.start(); t.join()
setup.close()
fds = [os.readlink(f"/proc/self/fd/{f}") for f in os.listdir("/proc/self/fd") if os.path.exists(f"/proc/self/fd/{f}")]
still = os.path.exists(f"/proc/self/fd/{held_fd}") and os.readlink(f"/proc/self/fd/{held_fd}") == link
print(json.dumps({"lines": setup.lines(), "link": link, "value": value, "before": before, "late": late,
                  "after": after, "spawned": spawned, "fd_after": still, "fds_after": fds,
                  "main": threading.get_native_id(), "rescans": setup.threads.rescans}))
b.close(); a.close()
"""
)

UNPRIVILEGED = (
    PRELUDE
    + r"""
a = zenoh.open(cfg(listen=["tcp/127.0.0.1:0"]))
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
os.setgroups([]); os.setresgid(65534, 65534, 65534); os.setresuid(65534, 65534, 65534)
ctypes.CDLL(None, use_errno=True).prctl(4, 1, 0, 0, 0)  # PR_SET_DUMPABLE: /proc/self stays ours to read
_, setup = build_scheduler(rig, role="master")
print(json.dumps({"uid": os.geteuid(), "steps": {s.name: [s.applied, s.detail, s.knob] for s in setup.steps},
                  "lines": setup.lines(), "threads": threads()}))
setup.close(); a.close()
"""
)


def run(script: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _zenoh(threads: dict) -> dict:
    return {k: v for k, v in threads.items() if k.split(":")[0].split("-")[0] in {"app", "acc", "net", "rx", "tx"}}


@needs_root
def test_zenoh_threads_get_their_priority_and_so_do_those_it_starts_later_and_the_latency_request_is_held():
    r = run(PRIVILEGED, str(_free_port()))
    fifo = os.SCHED_FIFO
    main = next(v for k, v in r["before"].items() if k.endswith(f":{r['main']}"))
    assert main == [fifo | os.SCHED_RESET_ON_FORK, 80, [max(os.sched_getaffinity(0))]]  # auto, 2+ CPUs: the last
    zenoh_before = _zenoh(r["before"])
    assert {k.split("-")[0] for k in zenoh_before} >= {"app", "acc", "net"}
    assert all(v[:2] == [fifo, 50] for v in zenoh_before.values())
    new = set(_zenoh(r["late"])) - set(zenoh_before)
    assert any(k.startswith(("rx-", "tx-")) for k in new), new  # the peer's link started threads
    assert all(r["after"][k][:2] == [fifo, 50] for k in new)  # ... which the rescan set
    assert r["rescans"] == 2
    assert r["spawned"]["policy"] == os.SCHED_OTHER  # a thread the loop starts never runs at its priority
    assert r["link"] == "/dev/cpu_dma_latency" and r["value"] == 0  # held: the kernel's target is 0 µs
    assert not r["fd_after"] and "/dev/cpu_dma_latency" not in r["fds_after"]  # closed by RtSetup.close()
    lines = r["lines"]
    assert any(line.startswith("CPU latency: applied — 0 µs requested") for line in lines)
    assert any(line.startswith("zenoh threads: applied —") and "SCHED_FIFO 50" in line for line in lines)


@needs_root
def test_without_privileges_every_step_says_why_and_what_enables_it():
    r = run(UNPRIVILEGED)
    assert r["uid"] == 65534
    s = r["steps"]
    assert list(s) == [
        "CPU affinity",
        "mlockall",
        "timer slack",
        "SCHED_FIFO",
        "GC in loop",
        "CPU latency",
        "zenoh threads",
    ]
    # what an unprivileged thread may do for itself is applied
    assert s["CPU affinity"][0] and s["timer slack"][0] and s["GC in loop"][0]
    assert "auto placement" in s["CPU affinity"][1]
    refused = {
        "mlockall": "RLIMIT_MEMLOCK",
        "SCHED_FIFO": "CAP_SYS_NICE",
        "CPU latency": "udev rule",
        "zenoh threads": "LimitRTPRIO",
    }
    for name, reason in refused.items():
        applied, detail, knob = s[name]
        assert not applied and reason in detail, (name, detail)
        assert knob.startswith("[rt.master] "), knob
    assert "priority 70 refused" in s["SCHED_FIFO"][1] and "priority 50 refused" in s["zenoh threads"][1]
    assert all(line.endswith(")") and "(enable: [rt.master]" in line for line in r["lines"] if "not applied" in line)
    # and nothing was changed behind the report's back
    assert all(v[:2] == [os.SCHED_OTHER, 0] for v in r["threads"].values())


DAEMON_RIG = """
[rig]
name = "rt{port}"
[rt]
cpu_affinity = "auto"
cpu_latency_us = 0
zenoh_fifo_priority = 50
[rt.follower]
sched_fifo_priority = 80
[follower]
listen = ["tcp/127.0.0.1:{port}"]
hand = "hand"
[devices.hand]
kind = "hand"
driver = "memory"
"""


def _sched(pid: int) -> dict[str, tuple[int, int]]:
    out = {}
    for t in os.listdir(f"/proc/{pid}/task"):
        tid = int(t)
        with open(f"/proc/{pid}/task/{t}/comm") as fh:
            out[f"{fh.read().strip()}:{t}"] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
    return out


@needs_root
def test_the_follower_daemon_runs_its_own_rt_setup_and_lets_go_of_the_latency_request(tmp_path):
    from teleimpedance.runtime.apps.daemons.process import DaemonProcess
    from tests.conftest import free_port

    rig = tmp_path / "rig.toml"
    rig.write_text(DAEMON_RIG.format(port=free_port()))
    with DaemonProcess("follower", str(rig), duration_s=30.0) as f:
        started = f.wait_for(lambda e: e["event"] == "started", timeout=30)
        pid = started["pid"]
        threads = _sched(pid)
        fds = [os.readlink(f"/proc/{pid}/fd/{x}") for x in os.listdir(f"/proc/{pid}/fd")]
        f.stop()
    summary = f.summary
    main = threads[next(k for k in threads if k.endswith(f":{pid}"))]
    assert main == (os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 80)
    zenoh = {k: v for k, v in threads.items() if k.split("-")[0] in {"app", "acc", "net", "rx", "tx"}}
    assert zenoh and all(v == (os.SCHED_FIFO, 50) for v in zenoh.values())
    assert "/dev/cpu_dma_latency" in fds  # held while the loop runs
    lines = started["rt"]
    assert any(line.startswith("CPU latency: applied") for line in lines)
    assert any(line.startswith("zenoh threads: applied") for line in lines)
    assert summary is not None and any(line.startswith("SCHED_FIFO: applied — priority 80") for line in summary["rt"])
    assert [t["name"] for t in summary["timing"]["tasks"]][-1] == "rt_threads"  # last in the tick
