"""Which daemon runs for a rig: one table of (role, device) → the devices it needs and how it is built.

What must hold: every ``[follower] device`` / ``[master] device`` value the rig schema accepts has exactly one
entry; the devices it needs are the rig schema's ``ROLE_DEVICES`` (one table, which ``config check`` reads too),
in start order by the rig-file key that names them (``[follower] hand`` …), so :func:`~.run.run_daemon` starts
them, reports a missing or wrong one by that key, and builds the daemon.
Daemon modules are imported only when their daemon is built.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleimpedance.runtime.apps.config.rig import ROLE_DEVICES


@dataclass(frozen=True)
class DaemonKind:
    role: str  # "follower" | "master"
    device: str  # the section's ``device`` value: "hand" | "arm" | "dual_arm" | "myoelectric" | "skeleton"
    factory: str  # "module:function" building the daemon: f(rig, devices, transport, base_dir=..., **kw)

    @property
    def devices(self) -> tuple[tuple[str, str], ...]:
        """(section key naming the device, device kind), in start order: the rig schema's ``ROLE_DEVICES``."""
        return ROLE_DEVICES[(self.role, self.device)]

    def device_names(self, rig) -> list[tuple[str, str]]:
        """``(name in [devices], kind)`` of each device, from the rig's section."""
        section = getattr(rig, self.role)
        return [(getattr(section, key), kind) for key, kind in self.devices]

    def build(self, rig, devices: list, transport, *, base_dir: Path, **kw: Any):
        module, name = self.factory.split(":")
        return getattr(importlib.import_module(module), name)(rig, devices, transport, base_dir=base_dir, **kw)


_PKG = "teleimpedance.runtime.apps.daemons"
DAEMONS: dict[tuple[str, str], DaemonKind] = {
    (k.role, k.device): k
    for k in (
        DaemonKind("follower", "hand", f"{_PKG}.follower:build"),
        DaemonKind("follower", "arm", f"{_PKG}.arm_follower:build"),
        DaemonKind("master", "hand", f"{_PKG}.master:build"),
        DaemonKind("master", "arm", f"{_PKG}.arm_master:build"),
        DaemonKind("follower", "dual_arm", f"{_PKG}.dual_arm_follower:build"),
        DaemonKind("master", "myoelectric", f"{_PKG}.myo_master:build"),
        DaemonKind("follower", "skeleton", f"{_PKG}.skeleton_follower:build"),
        DaemonKind("master", "skeleton", f"{_PKG}.skeleton_master:build"),
    )
}


def daemon_kind(rig, role: str) -> DaemonKind:
    return DAEMONS[(role, getattr(rig, role).device)]
