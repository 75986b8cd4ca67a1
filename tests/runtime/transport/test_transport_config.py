"""[transport] defaults and the zenoh configuration built from them."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from teleimpedance.runtime.apps.config.daemons import FollowerConfig, MasterConfig
from teleimpedance.runtime.transport import keys
from teleimpedance.runtime.transport.config import (
    EndpointConfig,
    TransportConfig,
    TransportConfigError,
    zenoh_config,
)


def cfg_dict(tc, endpoints=None, **kw) -> dict:
    return json.loads(str(zenoh_config(tc, endpoints, **kw)))


def test_embedded_default_is_peer_on_loopback_without_scouting():
    tc = TransportConfig()
    f = cfg_dict(tc, FollowerConfig())
    m = cfg_dict(tc, MasterConfig())
    for d in (f, m):
        assert d["mode"] == "peer"
        assert d["scouting"]["multicast"]["enabled"] is False
        assert d["scouting"]["gossip"]["enabled"] is False
        assert d["transport"]["link"]["tx"]["queue"]["congestion_control"]["drop"]["wait_before_drop"] == 50
        assert d["transport"]["link"]["tx"]["queue"]["size"]["real_time"] == 8  # zenoh's 2 drops under CPU load
    assert f["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"] and f["connect"]["endpoints"] == []
    assert m["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"] and m["listen"]["endpoints"] == ["tcp/127.0.0.1:7448"]


def test_watchdog_timeout_defaults_to_four_command_periods():
    assert FollowerConfig().command_timeout_ns(TransportConfig()) == 20_000_000
    assert FollowerConfig().command_timeout_ns(TransportConfig(command_rate_hz=1000.0)) == 4_000_000
    fc = FollowerConfig.model_validate({"command_timeout_ms": 7.5})
    assert fc.command_timeout_ns(TransportConfig()) == 7_500_000


def test_unknown_keys_and_wrong_types_are_refused():
    with pytest.raises(ValidationError, match=r"extra|Extra"):
        TransportConfig.model_validate({"listen_on": ["x"]})
    with pytest.raises(ValidationError):
        FollowerConfig.model_validate({"safe_mode": "freeze"})


def test_unknown_zenoh_override_names_the_key():
    tc = TransportConfig(overrides={"transport/link/no_such_thing": 1})
    with pytest.raises(TransportConfigError, match="no_such_thing"):
        zenoh_config(tc, FollowerConfig())


def test_zenoh_file_is_loaded_relative_to_the_rig_and_rig_keys_win(tmp_path):
    (tmp_path / "z.json5").write_text('{ mode: "client", transport: { link: { tx: { lease: 3000 } } } }')
    ep = FollowerConfig(listen=["tcp/127.0.0.1:9999"], zenoh_config="z.json5")
    d = cfg_dict(TransportConfig(), ep, base_dir=tmp_path)
    assert d["transport"]["link"]["tx"]["lease"] == 3000  # from the file
    assert d["mode"] == "peer"  # the rig file's value on top
    assert d["listen"]["endpoints"] == ["tcp/127.0.0.1:9999"]


def test_missing_zenoh_file_says_which_key(tmp_path):
    with pytest.raises(TransportConfigError, match=r"\[master\] zenoh_config"):
        zenoh_config(TransportConfig(), MasterConfig(zenoh_config="nope.json5"), base_dir=tmp_path, section="master")


def test_tools_override_endpoints():
    d = cfg_dict(
        TransportConfig(), EndpointConfig(listen=["tcp/127.0.0.1:1"]), listen=[], connect=["tcp/10.0.0.2:7447"]
    )
    assert d["listen"]["endpoints"] == [] and d["connect"]["endpoints"] == ["tcp/10.0.0.2:7447"]


def test_keys():
    assert keys.key("demo", "master", "command") == "teleimpedance/demo/master/command"
    assert keys.key("lab-2", "follower", "pong") == "teleimpedance/lab-2/follower/pong"
    assert keys.alive_key("demo", "follower") == "teleimpedance/demo/follower/alive"
    assert keys.parse("teleimpedance/demo/master/command") == ("demo", "master", "command")
    assert keys.parse("other/demo/master/command") is None
    with pytest.raises(ValueError, match="published by the master"):
        keys.key("demo", "follower", "command")
    with pytest.raises(ValueError, match="rig name"):
        keys.key("de/mo", "master", "command")


def test_pings_cannot_be_turned_off_because_freshness_needs_the_clock_offset():
    with pytest.raises(Exception, match=r"greater than or equal to 0\.1"):
        TransportConfig.model_validate({"ping_rate_hz": 0})
    assert TransportConfig.model_validate({"ping_rate_hz": 0.5}).ping_rate_hz == 0.5
