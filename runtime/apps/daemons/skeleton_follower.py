"""The follower daemon's posture mode (``[follower] device = "skeleton"``): a robot arm pair in joint space.

Tasks, in tick order:

``link`` (every tick, :class:`~.follower_link.FollowerLink`)
    pongs and presence, the ``joint_command`` ring drained into the watchdog (the newest accepted command →
    ``command`` port), then the watchdog's check (:class:`~.safety.FollowerSafety`), as for the hand and the arm.
``arms`` (every tick, :class:`~teleimpedance.tasks.arm_pair_follower.ArmPairFollower`)
    while active and engaged, both arms' joint targets move towards the commanded angles (rate-limited by
    ``[follower] skeleton_max_joint_speed_rad_s``) with the grippers; while disengaged (the operator's hand
    switched control off) the arms hold; on entering the safe state each arm holds its measured pose.
``state`` / ``ping`` / ``status``
    publish ``joint_state`` (both arms' joints, targets, grippers, mode), pings, the status message and line.

The two arms are the rig's ``[follower] skeleton_right_arm`` and ``skeleton_left_arm`` devices: the existing
``Arm`` kind, one device per robot arm, each with the ``"joints"`` capability (the sim arm has it). What must
hold is the arm follower's: nothing blocks; bad payloads are counted and dropped; safe within the watchdog
timeout plus one tick; an arm that fails puts the follower in ``error`` (its safe action runs); on stop both arms
go safe and a last state with mode ``safe`` (reason ``stopping``) is published.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import DaemonError, StatusWriter, every
from teleimpedance.runtime.apps.daemons.follower_link import FollowerLink
from teleimpedance.runtime.apps.daemons.intake import CommandIntake
from teleimpedance.runtime.apps.daemons.safety import FollowerSafety
from teleimpedance.runtime.apps.daemons.status import DaemonStatus, LatencyStatus, LoopStatus
from teleimpedance.runtime.hal import Arm
from teleimpedance.runtime.ports import Mode
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.watchdog import CommandWatchdog
from teleimpedance.tasks.arm_pair_follower import ArmPairFollower, PairTarget

_ZERO = np.zeros(wire.N_ARM_JOINTS)


def pair_target(msg: wire.JointCommandMsg) -> PairTarget:
    """A master's joint command as the arm-pair task's input."""
    return PairTarget(np.array([msg.right, msg.left]), (msg.grippers[0], msg.grippers[1]), bool(msg.engaged))


@dataclass(slots=True)
class SkeletonFollowerLatency(LatencyStatus):
    command_age_p50_ms: float | None = None
    command_age_p99_ms: float | None = None


@dataclass(slots=True)
class ArmPairReport:
    engaged: bool
    joints: dict[str, list[float] | None]  # "right", "left": measured, rad
    targets: dict[str, list[float]]
    grippers: list[float | None]
    saturated_steps: int
    errors: int
    error: str
    faults: dict[str, dict[str, int]]


@dataclass(slots=True)
class SkeletonFollowerStatus(DaemonStatus):
    wire_role: ClassVar[wire.Role] = wire.Role.FOLLOWER

    rig: str
    mode: str
    reason: str
    master_present: bool
    t_ns: int
    mode_since_ns: int
    commands: dict[str, Any]
    watchdog: dict[str, Any]
    arms: ArmPairReport
    bad_payloads: dict[str, int]
    latency: SkeletonFollowerLatency
    loop: LoopStatus
    published: dict[str, int]
    send_failures: int
    role: str = "follower"
    device: str = "skeleton"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0

    def as_dict(self) -> dict[str, Any]:
        d = DaemonStatus.as_dict(self)
        return {"role": d.pop("role"), "device": d.pop("device"), **d}

    def wire_mode(self) -> int:
        return int(wire.FollowerMode[self.mode.upper()])

    def peer_present(self) -> bool:
        return self.master_present

    def loop_status(self) -> LoopStatus:
        return self.loop

    def latency_status(self) -> LatencyStatus:
        return self.latency

    def command_age_ms(self) -> tuple[float | None, float | None]:
        return self.latency.command_age_p50_ms, self.latency.command_age_p99_ms

    def line(self) -> str:
        c, lat, a = self.commands, self.latency, self.arms
        rtt = "-" if lat.rtt_p50_ms is None else f"{lat.rtt_p50_ms:.2f}"

        def deg(q: list[float] | None) -> str:
            return " ".join(f"{np.degrees(x):.0f}" for x in q[:3]) if q else "-"

        return (
            f"follower {self.rig} arm pair {self.mode:>6} ({self.reason}) {'on' if a.engaged else 'off'} | master "
            f"{'up' if self.master_present else 'down'} | cmds {c['received']} bad {c['bad']} gaps {c['gaps']} | "
            f"trips {self.watchdog['trips']} | R [{deg(a.joints['right'])}]° L [{deg(a.joints['left'])}]° | "
            f"rtt p50 {rtt} ms | overruns {self.loop.overruns}"
        )


class SkeletonFollowerDaemon(Daemon):
    role, peer = "follower", "master"

    def __init__(
        self,
        rig,
        right: Arm,
        left: Arm,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.follower
        self.right = self.devices.adopt(right)
        self.left = self.devices.adopt(left)
        for key, arm in (("skeleton_right_arm", right), ("skeleton_left_arm", left)):
            if "joints" not in arm.capabilities:
                raise DaemonError(
                    f"[follower] {key} = {getattr(cfg, key)!r}: that arm takes no joint commands; "
                    'use an arm whose driver has joint control (driver = "sim")'
                )
        if right.n_joints != wire.N_ARM_JOINTS or left.n_joints != wire.N_ARM_JOINTS:
            raise DaemonError(f"the arm pair needs two arms of {wire.N_ARM_JOINTS} joints (the joint_command layout)")
        self.cmd_in = transport.inlet("joint_command", "master")
        self.state_out = transport.outlet("joint_state")
        link = self._open_link(self.cmd_in)
        self.wd = CommandWatchdog(cfg.command_timeout_ns(self.tc), cfg.resume_commands)
        self.safety = FollowerSafety(self.wd, self.devices, self.note, safe_on_master_gone=cfg.safe_on_master_gone)
        self.intake = CommandIntake(self.cmd_in, self.wd, link.pinger, pair_target)
        self.windows.add(self.intake.cmd_age, 50, 99)
        self.follower_link = FollowerLink(link, self.intake, self.safety, self.begin_tick)
        self.follower = ArmPairFollower(
            (right, left),
            command=self.intake.target,
            authority=self.safety,
            max_joint_speed=cfg.skeleton_max_joint_speed_rad_s,
            clock=clock,
        )

    def _tasks(self, base_hz: float) -> list:
        return [
            (self.follower_link, None),
            (self.control(self.follower), None),
            (FunctionTask("state", self.state_step), every(base_hz, self.tc.state_rate_hz, "transport.state_rate_hz")),
        ]

    # ------------------------------------------------------------------ tasks
    def state_step(self, now: int, period_s: float) -> None:
        self.state_out.send(self.state_message())

    def state_message(self) -> wire.JointStateMsg:
        st = self.follower.state.value
        if st is None:
            right = left = _ZERO
            grippers, stamp, flags = (0.0, 0.0), 0, 0
        else:
            r, lf = st
            right = r.joints if r.joints is not None else _ZERO
            left = lf.joints if lf.joints is not None else _ZERO
            grippers = (r.gripper or 0.0, lf.gripper or 0.0)
            stamp, flags = r.stamp_ns, r.flags | lf.flags
        targets = self.follower.targets
        return wire.JointStateMsg(
            right=right,
            left=left,
            right_target=targets[0],
            left_target=targets[1],
            grippers=grippers,
            stamp_ns=stamp,
            arm_flags=flags,
            engaged=self.follower.engaged,
            saturated_steps=self._saturated(),
            **self.follower_link.state_fields(self.follower.applied.stamp_ns, self.scheduler),
        )

    def _saturated(self) -> int:
        return int(getattr(self.right, "saturated_steps", 0)) + int(getattr(self.left, "saturated_steps", 0))

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> Mode:
        return self.safety.mode

    @property
    def error(self) -> str:
        return self.devices.error

    def status(self) -> SkeletonFollowerStatus:
        st, link = self.follower.state.value, self.follower_link
        age_p50, age_p99 = self.windows.ms(self.intake.cmd_age, 50, 99)

        def joints(i: int) -> list[float] | None:
            q = None if st is None else st[i].joints
            return None if q is None else [round(float(x), 5) for x in q]

        return SkeletonFollowerStatus(
            rig=self.t.rig,
            mode=link.mode_name(),
            reason=link.reason_name(),
            master_present=self.link.peer_present(),
            t_ns=self.clock(),
            mode_since_ns=self.safety.since_ns,
            commands=link.commands_status(applied=self.follower.commands_taken, newest_seq=self.intake.seq),
            watchdog=link.watchdog_status(),
            arms=ArmPairReport(
                engaged=self.follower.engaged,
                joints={"right": joints(0), "left": joints(1)},
                targets={
                    "right": [round(float(x), 5) for x in self.follower.targets[0]],
                    "left": [round(float(x), 5) for x in self.follower.targets[1]],
                },
                grippers=[None if st is None else st[i].gripper for i in (0, 1)],
                saturated_steps=self._saturated(),
                errors=self.follower.errors,
                error=self.devices.error,
                faults={"right": dict(self.right.faults), "left": dict(self.left.faults)},
            ),
            bad_payloads=self.bad_payloads(),
            latency=SkeletonFollowerLatency(
                **self.link_latency(), command_age_p50_ms=age_p50, command_age_p99_ms=age_p99
            ),
            loop=self.loop_status(),
            published=self.published(),
            send_failures=self.send_failures(),
        )

    def _latency_histograms(self) -> dict:
        return {"command_age": self.cmd_in.age}

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """Both arms hold their pose at safe stiffness, a last state (mode ``safe``, reason ``stopping``), the arms
        released. Never raises."""
        now = self.clock()
        self.safety.stopping(now)
        if self.safety.mode != wire.FollowerMode.ERROR:
            try:
                self.follower.hold_safe(now)
            except Exception as exc:  # reported, never raised: stopping must reach the session close
                self.devices.problem(self.right, "safe command at stop", exc)
        self.state_out.send(self.state_message())
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> SkeletonFollowerDaemon:
    """The arm-pair follower of the daemon table (:mod:`.table`)."""
    return SkeletonFollowerDaemon(rig, devices[0], devices[1], transport, **kw)
