"""``[transport]`` of the rig file (what both daemons share: scouting, stream rates, QoS knobs) and the
endpoint fields that the ``[follower]`` and ``[master]`` sections add (runtime/apps/config/daemons.py).

What must hold:
- The embedded default is a loopback rig: peer mode, multicast and gossip scouting off, the follower listening
  on ``tcp/127.0.0.1:7447``, the master connecting to it and listening on ``tcp/127.0.0.1:7448`` (so that a
  recorder can reach both: zenoh peers do not forward each other's samples).
- :func:`zenoh_config` builds the zenoh ``Config`` of one process: its ``zenoh_config`` file first (TLS,
  access control and anything else zenoh knows), then the rig file's keys on top, then ``overrides``; a key
  zenoh does not know fails with :class:`TransportConfigError` naming it.
- Every section is flat (scalars and lists), so ``teleimpedance config defaults`` and docs/config.md show it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

if TYPE_CHECKING:
    import zenoh

FOLLOWER_ENDPOINT = "tcp/127.0.0.1:7447"
MASTER_ENDPOINT = "tcp/127.0.0.1:7448"


class TransportConfigError(ValueError):
    """The transport section could not be turned into a zenoh configuration; the message says which key."""


#: A zenoh endpoint: ``<protocol>/<address>[?<metadata>][#<config>]`` (zenoh's own rule, checked before zenoh is).
_ENDPOINT = re.compile(r"^[a-z][a-z0-9_-]*/[^\s/?#][^\s]*$")


def endpoint_problem(endpoint: object) -> str | None:
    """Why ``endpoint`` is not a zenoh endpoint (one line, with an example), or ``None``."""
    if isinstance(endpoint, str) and _ENDPOINT.match(endpoint):
        return None
    return f"{endpoint!r} is not a zenoh endpoint: <protocol>/<address>, e.g. tcp/127.0.0.1:7447 or tls/host:7447"


def _zenoh_message(exc: Exception) -> str:
    """zenoh's error text without the Rust source locations it appends."""
    return re.sub(r" at /\S+\.rs:\d+\.?", "", str(exc))


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, allow_inf_nan=False)


class EndpointConfig(_Section):
    """Where one process's zenoh session listens and connects (the daemons' sections extend it)."""

    listen: list[str] = Field(
        default_factory=list, description='zenoh endpoints to listen on, e.g. "tcp/127.0.0.1:7447".'
    )
    connect: list[str] = Field(
        default_factory=list, description="zenoh endpoints to connect to (retried until they answer)."
    )
    zenoh_config: str = Field(
        "", description="zenoh JSON5 config file loaded first (TLS, access control); relative to the rig file."
    )

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, endpoints: list[str]) -> list[str]:
        for e in endpoints:
            problem = endpoint_problem(e)
            if problem is not None:
                raise ValueError(problem)
        return endpoints


class TransportConfig(_Section):
    """``[transport]``: what both daemons share."""

    mode: Literal["peer", "client"] = Field("peer", description="zenoh mode of both daemons.")
    multicast_scouting: bool = Field(False, description="zenoh multicast scouting (off: explicit endpoints only).")
    gossip_scouting: bool = Field(False, description="zenoh gossip scouting.")
    command_rate_hz: float = Field(
        200.0, ge=1, le=5000, description="Rate at which the master publishes hand commands."
    )
    state_rate_hz: float = Field(200.0, ge=1, le=5000, description="Rate at which the follower publishes hand state.")
    feedback_rate_hz: float = Field(100.0, ge=1, le=5000, description="Rate at which the follower publishes feedback.")
    ping_rate_hz: float = Field(
        10.0,
        ge=0.1,
        le=1000,
        description="Latency pings per second from each daemon. Not optional: the follower judges a command's "
        "freshness by its age, which needs the clock offset these pings measure.",
    )
    ring_capacity: int = Field(
        1024,
        ge=16,
        le=65536,
        description="Samples kept per subscriber ring (oldest dropped when full), each drained whole every tick: "
        "a loop stall shorter than capacity / arrival rate loses nothing to junk on the key (1024: 200 ms of a "
        "5 000 payloads/s flood).",
    )
    express: bool = Field(True, description="Send high-rate samples at once instead of batching them.")
    drop_wait_us: int = Field(
        50,
        ge=0,
        le=1_000_000,
        description="How long a DROP put may wait for a full transmit queue before dropping (zenoh default 1000).",
    )
    realtime_queue_batches: int = Field(
        8,
        ge=1,
        le=64,
        description="Transmit-queue depth (batches) of the REAL_TIME priority the high-rate streams use (zenoh "
        "default 2): how many express samples may wait while zenoh's TX thread is not scheduled.",
    )
    lowlatency: bool = Field(False, description="zenoh transport/unicast/lowlatency (needs qos off; both sides alike).")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description='Extra zenoh config keys, e.g. {"transport/link/tx/lease" = 3000}.'
    )


def _insert(cfg: zenoh.Config, key: str, value: Any) -> None:
    try:
        cfg.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh.ZError: unknown key or wrong type
        raise TransportConfigError(f"zenoh config key {key!r} = {value!r} rejected: {_zenoh_message(exc)}") from None


def zenoh_config(
    tc: TransportConfig,
    endpoints: EndpointConfig | None = None,
    *,
    base_dir: str | Path = ".",
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    zenoh_file: str | None = None,
    section: str = "follower",
) -> zenoh.Config:
    """The ``zenoh.Config`` of one process: ``tc`` plus its ``endpoints`` (a daemon's ``[follower]`` or
    ``[master]`` section; tools pass ``listen``/``connect``/``zenoh_file`` instead).

    ``section`` names the rig-file section in error messages.
    """
    import zenoh

    ep = endpoints if endpoints is not None else EndpointConfig()
    path = zenoh_file if zenoh_file is not None else ep.zenoh_config
    if path:
        p = Path(path)
        if not p.is_absolute():
            p = Path(base_dir) / p
        if not p.exists():
            raise TransportConfigError(f"zenoh config file {p} not found (check [{section}] zenoh_config)")
        try:
            cfg = zenoh.Config.from_file(str(p))
        except Exception as exc:
            raise TransportConfigError(f"zenoh config file {p} is not valid: {_zenoh_message(exc)}") from None
    else:
        cfg = zenoh.Config()
    _insert(cfg, "mode", tc.mode)
    _insert(cfg, "scouting/multicast/enabled", tc.multicast_scouting)
    _insert(cfg, "scouting/gossip/enabled", tc.gossip_scouting)
    _insert(cfg, "listen/endpoints", list(ep.listen if listen is None else listen))
    _insert(cfg, "connect/endpoints", list(ep.connect if connect is None else connect))
    _insert(cfg, "transport/link/tx/queue/congestion_control/drop/wait_before_drop", tc.drop_wait_us)
    _insert(cfg, "transport/link/tx/queue/size/real_time", tc.realtime_queue_batches)
    if tc.lowlatency:
        _insert(cfg, "transport/unicast/lowlatency", True)
        _insert(cfg, "transport/unicast/qos/enabled", False)
    for key, value in tc.overrides.items():
        _insert(cfg, key, value)
    return cfg
