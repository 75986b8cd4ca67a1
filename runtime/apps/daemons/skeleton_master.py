"""The master daemon's posture mode (``[master] device = "skeleton"``): a skeleton tracker → joint commands.

Tasks, in tick order:

``link`` (every tick)
    take the follower's ``joint_state`` (mode changes reported; each newly applied command gives one
    camera → arm latency figure: ``cmd_applied_ns`` on the master's clock minus the camera frame's stamp),
    answer pings, take pongs, poll presence.
``skeleton`` (``transport.command_rate_hz``)
    :class:`~teleimpedance.tasks.space_vector.SpaceVectorAngles` reads the tracker (a new camera frame → the
    space-vector angles and the robot joint targets), then
    :class:`~teleimpedance.tasks.hand_switch.HandSwitch` (the left hand's Lasso → Open → Closed switches control
    on, Lasso → Closed → Open off; the grippers follow the hands while on). Each new frame is one
    ``joint_command`` (its ``source_ns`` is the frame's camera stamp; ``engaged`` says whether control is on).
``ping`` / ``status``
    as the other masters.

What must hold: nothing blocks the loop (a tracker read copies the newest frame); a tracker that fails stops
the commands (the follower's watchdog then holds the arms) and the master reports mode ``error``; commands keep
flowing while control is off (the follower holds, its watchdog stays satisfied); on stop the tracker is
finalized. The experiments run the same two task objects in process.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import DaemonError, Recent, StatusWriter, every
from teleimpedance.runtime.apps.daemons.master_authority import MasterAuthority
from teleimpedance.runtime.apps.daemons.status import LatencyStatus, LoopStatus, MasterDaemonStatus
from teleimpedance.runtime.hal import DeviceError, HandShape, SkeletonTracker
from teleimpedance.runtime.ports import Mode
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.latency import EndToEnd
from teleimpedance.tasks.hand_switch import HandSwitch
from teleimpedance.tasks.space_vector import SpaceVectorAngles


@dataclass(slots=True)
class SkeletonMasterLatency(LatencyStatus):
    camera_to_arm_p50_ms: float | None = None
    camera_to_arm_p99_ms: float | None = None


@dataclass(slots=True)
class SkeletonMasterStatus(MasterDaemonStatus):
    wire_role: ClassVar[wire.Role] = wire.Role.MASTER

    rig: str
    mode: str
    error: str
    follower_present: bool
    follower_mode: str | None
    follower_engaged: bool | None
    t_ns: int
    tracker: dict[str, Any]
    switch: dict[str, Any]
    commands_sent: int
    send_failures: int
    joint_states_received: int
    follower_applied_seq: int
    bad_payloads: dict[str, int]
    latency: SkeletonMasterLatency
    loop: LoopStatus
    role: str = "master"
    device: str = "skeleton"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0

    def line(self) -> str:
        lat, tr, sw = self.latency, self.tracker, self.switch
        rtt = "-" if lat.rtt_p50_ms is None else f"{lat.rtt_p50_ms:.2f}"
        cam = "-" if lat.camera_to_arm_p50_ms is None else f"{lat.camera_to_arm_p50_ms:.1f}"
        return (
            f"master {self.rig} skeleton {self.mode} | control {'on' if sw['engaged'] else 'off'} "
            f"(hands {sw['left_hand']}/{sw['right_hand']}, grippers {sw['grippers']}) | frames {tr['frames']} "
            f"held {tr['held']} | follower {'up' if self.follower_present else 'down'} {self.follower_mode or '-'} "
            f"| sent {self.commands_sent} applied #{self.follower_applied_seq} | camera→arm p50 {cam} ms | rtt p50 "
            f"{rtt} ms | overruns {self.loop.overruns}"
        )


class SkeletonMasterDaemon(Daemon):
    role, peer = "master", "follower"

    def __init__(
        self,
        rig,
        tracker: SkeletonTracker,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.master
        self.tracker = self.devices.adopt(tracker)
        if len(cfg.skeleton_joint_offsets_rad) != 2 * wire.N_ARM_JOINTS:
            raise DaemonError(
                f"[master] skeleton_joint_offsets_rad has {len(cfg.skeleton_joint_offsets_rad)} values; it needs "
                f"{2 * wire.N_ARM_JOINTS} (the robot right arm's joints, then the left's)"
            )
        offsets = [cfg.skeleton_joint_offsets_rad[:6], cfg.skeleton_joint_offsets_rad[6:]]
        self.angles = SpaceVectorAngles(tracker, straight_rad=cfg.skeleton_straight_rad, offsets=offsets)
        self.switch = HandSwitch(
            self.angles.frame, stable_frames=cfg.skeleton_stable_frames, timeout_s=cfg.skeleton_timeout_s
        )
        self._posture = self.angles.posture.reader()
        self._events = self.switch.events.reader()
        self.authority = MasterAuthority(self.devices, self.note, clock)
        self.cmd_out = transport.outlet("joint_command")
        self.state_in = transport.inlet("joint_state", "follower")
        self._open_link(self.state_in)
        self.e2e = EndToEnd()
        self.camera_to_arm = self.windows.add(Recent(256), 50, 99)
        self.start_ns = clock()
        self.follower_state: wire.JointStateMsg | None = None
        self.follower_mode: int | None = None

    def _tasks(self, base_hz: float) -> list:
        rate = every(base_hz, self.tc.command_rate_hz, "transport.command_rate_hz")
        return [(FunctionTask("link", self.link_step), None), (FunctionTask("skeleton", self.skeleton_step), rate)]

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self.begin_tick(period_s)
        offset = self.link.pinger.sync.offset_ns  # follower clock − master clock
        for r in self.state_in.poll():
            msg = r.msg
            self.follower_state = msg
            if msg.cmd_source_ns >= self.start_ns:  # one of our commands (not a previous master's)
                v = self.e2e.on_state(msg.cmd_seq, msg.cmd_source_ns, msg.cmd_applied_ns, offset)
                if v is not None:
                    self.camera_to_arm.add(v)
            if msg.mode != self.follower_mode:
                self.follower_mode = msg.mode
                mode, reason = wire.FollowerMode(msg.mode).name.lower(), wire.SafeReason(msg.safe_reason).name.lower()
                self.note("follower_mode", f"follower is {mode} ({reason})", mode=mode, reason=reason, t_ns=now)
        self.link.serve(now)

    def skeleton_step(self, now: int, period_s: float) -> None:
        if self.authority.mode == Mode.ERROR:
            return  # no commands: the follower's watchdog holds the arms
        try:
            self.angles.step(now, period_s)
        except DeviceError as exc:
            self.authority.device_failed(self.tracker, str(exc), now)
            return
        self.switch.step(now, period_s)
        event = self._events.take()
        if event is not None:
            self.note("control", f"control switched {event} by the left hand", control=event, t_ns=now)
        posture = self._posture.take()
        if posture is None:
            return
        tracked = (wire.TRACKED_RIGHT_ARM if posture.tracked[0] else 0) | (
            wire.TRACKED_LEFT_ARM if posture.tracked[1] else 0
        )
        g = self.switch.grippers
        self.cmd_out.send(
            wire.JointCommandMsg(
                right=posture.joints[0],
                left=posture.joints[1],
                grippers=(g[0], g[1]),
                angles=posture.angles.ravel(),
                engaged=self.switch.engaged,
                tracked=tracked,
                frame_seq=posture.seq,
                source_ns=posture.stamp_ns,
            )
        )
        self.work_done()

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> str:
        return self.authority.name

    @property
    def error(self) -> str:
        return self.devices.error

    def status(self) -> SkeletonMasterStatus:
        fs, sw = self.follower_state, self.switch
        p50, p99 = self.windows.ms(self.camera_to_arm, 50, 99)

        def hand(i: int) -> str:
            c = sw.hands[i].confirmed
            return "-" if c is None else HandShape(c.state).name.lower()

        return SkeletonMasterStatus(
            rig=self.t.rig,
            mode=self.mode,
            error=self.error,
            follower_present=self.link.peer_present(),
            follower_mode=None if self.follower_mode is None else wire.FollowerMode(self.follower_mode).name.lower(),
            follower_engaged=None if fs is None else bool(fs.engaged),
            t_ns=self.clock(),
            tracker={
                "frames": self.tracker.frames_delivered,
                "rate_hz": self.tracker.rate_hz,
                "held": [a.held for a in self.angles.arms],
                "faults": dict(self.tracker.faults),
            },
            switch={
                "engaged": sw.engaged,
                "on": sw.switches["on"],
                "off": sw.switches["off"],
                "left_hand": hand(0),
                "right_hand": hand(1),
                "grippers": [round(x, 2) for x in sw.grippers],
            },
            commands_sent=self.cmd_out.sent,
            send_failures=self.send_failures(),
            joint_states_received=self.state_in.decoder.decoded,
            follower_applied_seq=fs.cmd_seq if fs else 0,
            bad_payloads=self.bad_payloads(),
            latency=SkeletonMasterLatency(**self.link_latency(), camera_to_arm_p50_ms=p50, camera_to_arm_p99_ms=p99),
            loop=self.loop_status(),
        )

    def _latency_histograms(self) -> dict:
        return {"camera_to_arm": self.e2e.glove_to_applied}

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """The tracker finalized. Never raises."""
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> SkeletonMasterDaemon:
    """The skeleton master of the daemon table (:mod:`.table`)."""
    return SkeletonMasterDaemon(rig, devices[0], transport, **kw)
