"""deploy/zenoh/*.json5 on loopback with certificates from deploy/certs/make-test-certs.sh: only the master's
certificate may command the follower; another certificate (same CA), a foreign CA or no certificate cannot."""
from __future__ import annotations

import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import EndpointConfig, TransportConfig
from teleimpedance.runtime.transport.session import Transport, TransportError

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is needed to make certificates")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("certs")
    subprocess.run(["bash", str(DEPLOY / "certs" / "make-test-certs.sh"), str(out), "127.0.0.1"], check=True,
                   capture_output=True)
    return out


def tls_overrides(certs: Path, name: str, ca: str = "ca", listen: bool = False) -> dict:
    o = {"transport/link/tls/root_ca_certificate": str(certs / f"{ca}.pem")}
    if name:
        o["transport/link/tls/connect_certificate"] = str(certs / f"{name}.pem")
        o["transport/link/tls/connect_private_key"] = str(certs / f"{name}-key.pem")
    if listen:
        o["transport/link/tls/listen_certificate"] = str(certs / f"{name}.pem")
        o["transport/link/tls/listen_private_key"] = str(certs / f"{name}-key.pem")
    return o


@pytest.fixture
def follower(certs):
    port = free_port()
    tc = TransportConfig(overrides=tls_overrides(certs, "follower", listen=True))
    ep = EndpointConfig(listen=[f"tls/127.0.0.1:{port}"], zenoh_config=str(DEPLOY / "zenoh/follower.json5"))
    t = Transport(tc, "sec", "follower", ep).open()
    t.announce()
    commands = t.inlet("command", "master", capacity=256)
    state = t.outlet("state")
    yield t, port, commands, state
    t.close()


def client(certs: Path, port: int, name: str, ca: str = "ca"):
    """A session with certificate ``name`` (from deploy/zenoh/observer.json5), or with none at all."""
    o = {**tls_overrides(certs, name, ca), "connect/timeout_ms": 1500, "connect/exit_on_failure": True}
    tc = TransportConfig(overrides=o)
    zenoh_file = str(DEPLOY / "zenoh/observer.json5") if name else ""  # no certificate: a bare TLS client
    return Transport(tc, "sec", "master", listen=[], connect=[f"tls/127.0.0.1:{port}"], zenoh_file=zenoh_file).open()


def exchange(follower, sender: Transport) -> tuple[int, int]:
    """Commands the follower received from ``sender``, states ``sender`` received from the follower."""
    _, _, commands, state = follower
    states = sender.inlet("state", "follower", capacity=256)
    out = sender.outlet("command")
    time.sleep(0.5)
    for _ in range(20):
        out.send(wire.HandCommandMsg(np.full(6, 0.2)))
        state.send(wire.HandStateMsg(np.zeros(6), np.zeros(6), np.zeros(6)))
        time.sleep(0.005)
    time.sleep(0.3)
    got = [r for r in commands.poll(limit=1000) if r.header.source == sender.source]
    return len(got), len(states.poll(limit=1000))


def test_master_certificate_commands_the_follower(certs, follower):
    master = client(certs, follower[1], "master")
    try:
        n_cmd, n_state = exchange(follower, master)
    finally:
        master.close()
    assert n_cmd == 20 and n_state == 20


def test_observer_reads_state_but_cannot_command(certs, follower):
    observer = client(certs, follower[1], "observer")
    try:
        n_cmd, n_state = exchange(follower, observer)
    finally:
        observer.close()
    assert n_cmd == 0
    assert n_state == 20


def test_other_certificate_of_the_same_ca_can_do_nothing(certs, follower):
    intruder = client(certs, follower[1], "intruder")
    try:
        n_cmd, n_state = exchange(follower, intruder)
        assert follower[0].peers()  # the TLS link is up: the ACL, not TLS, refuses it
    finally:
        intruder.close()
    assert (n_cmd, n_state) == (0, 0)


@pytest.mark.parametrize("name, ca", [("rogue", "ca"), ("", "ca")], ids=["foreign-ca", "no-certificate"])
def test_without_a_certificate_of_our_ca_no_link_opens(certs, follower, name, ca):
    with pytest.raises(TransportError):
        sess = client(certs, follower[1], name, ca)
        sess.close()  # only reached if the link opened, which must not happen
    assert follower[0].peers() == []
    assert follower[2].poll() == []


def test_plain_tcp_cannot_reach_a_tls_follower(follower):
    tc = TransportConfig(overrides={"connect/timeout_ms": 1500, "connect/exit_on_failure": True})
    with pytest.raises(TransportError):
        Transport(tc, "sec", "master", listen=[], connect=[f"tcp/127.0.0.1:{follower[1]}"]).open().close()
