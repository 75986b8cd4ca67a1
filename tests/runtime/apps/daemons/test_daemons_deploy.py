"""deploy/: every rig file validates and builds a zenoh configuration for its roles; the systemd units carry the
RT limits and start the daemons with the rig files that exist."""

from __future__ import annotations

import configparser
import json

import pytest

from teleimpedance.runtime.apps.config import load_rig
from teleimpedance.runtime.transport.config import zenoh_config
from tests.conftest import REPO_ROOT

DEPLOY = REPO_ROOT / "deploy"


@pytest.mark.parametrize(
    "name, roles",
    [("demo.toml", ("follower", "master")), ("follower-pc.toml", ("follower",)), ("master-pc.toml", ("master",))],
)
def test_rig_files_validate_and_build_zenoh_configs(name, roles):
    rig = load_rig(DEPLOY / name)
    for role in roles:
        section = getattr(rig, role)
        device = section.hand if role == "follower" else section.glove
        assert device in rig.devices
        cfg = json.loads(str(zenoh_config(rig.transport, section, base_dir=DEPLOY, section=role)))
        assert cfg["mode"] == "peer" and cfg["scouting"]["multicast"]["enabled"] is False
        assert cfg["listen"]["endpoints"] == section.listen
        if name != "demo.toml":  # the two-PC files use TLS with the ACL from deploy/zenoh
            assert all(e.startswith("tls/") for e in section.listen + section.connect)
            assert cfg["access_control"]["enabled"] is True
            assert cfg["access_control"]["default_permission"] == "deny"
            assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True


def test_demo_is_plain_loopback():
    rig = load_rig(DEPLOY / "demo.toml")
    assert rig.follower.listen == ["tcp/127.0.0.1:7447"] and rig.master.connect == ["tcp/127.0.0.1:7447"]
    assert rig.devices["hand"].driver == "sim" and rig.devices["glove"].driver == "sim"


@pytest.mark.parametrize(
    "file, peer, peer_keys", [("follower.json5", "master", "master"), ("master.json5", "follower", "follower")]
)
def test_acl_lets_only_the_peer_cn_put_on_the_peer_keys(file, peer, peer_keys):
    import zenoh

    acl = json.loads(str(zenoh.Config.from_file(str(DEPLOY / "zenoh" / file))))["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    subjects = {s["id"]: s for s in acl["subjects"]}
    puts_on_peer_keys = {
        rid
        for rid, r in rules.items()
        if "put" in r["messages"]
        and "ingress" in r["flows"]
        and any(k == f"teleimpedance/*/{peer_keys}/**" for k in r["key_exprs"])
    }
    assert puts_on_peer_keys, "no rule lets the peer command"
    granted_cns = set()
    for policy in acl["policies"]:
        if puts_on_peer_keys & set(policy["rules"]):
            for sid in policy["subjects"]:
                granted_cns |= set(subjects[sid]["cert_common_names"])
    assert granted_cns == {peer}


@pytest.mark.parametrize(
    "unit, rig",
    [("teleimpedance-follower.service", "follower-pc.toml"), ("teleimpedance-master.service", "master-pc.toml")],
)
def test_systemd_units_have_the_rt_limits(unit, rig):
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str
    parser.read(DEPLOY / "systemd" / unit)
    service = parser["Service"]
    assert service["LimitRTPRIO"] == "90" and service["LimitMEMLOCK"] == "infinity"
    assert service["CPUAffinity"].split() == ["2", "3"]
    assert service["KillSignal"] == "SIGINT"
    assert service["ExecStart"].endswith(f"--rig /etc/teleimpedance/{rig}")
    assert (DEPLOY / rig).exists()
    prio = (
        load_rig(DEPLOY / rig)
        .rt.for_role(unit.removeprefix("teleimpedance-").removesuffix(".service"))
        .sched_fifo_priority
    )
    assert 0 < prio <= int(service["LimitRTPRIO"])
