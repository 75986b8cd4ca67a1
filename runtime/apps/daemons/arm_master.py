"""The master daemon's arm mode (``[master] device = "arm"``): EMG + stylus → arm commands, arm wrench → stylus.

Tasks, in tick order:

``link`` (every tick)
    take the follower's ``arm_state`` (newest: its wrench feeds the stylus force feedback; mode changes are
    reported), answer pings, take pongs of our own pings (clock offset), poll presence.
``emg`` (``transport.command_rate_hz``)
    :class:`~teleimpedance.tasks.emg_luo.LuoStiffnessTask`: every EMG sample since the last step through Luo
    eqs. 1-5 → the operator's stiffness ā (a lost armband holds ā for ``[master] emg_hold_s``, then ramps it
    over ``emg_ramp_s`` to ``emg_safe_stiffness``; when the EMG is back ā returns rate-limited by
    ``emg_recover_s``).
``teleimpedance`` (``transport.command_rate_hz``)
    :class:`~teleimpedance.tasks.workspace_mapping.TeleimpedanceMaster`: read the stylus, map its position to
    the arm target and ā (``activation`` port) to the arm stiffness → ``command`` port, published as
    ``arm_command`` (and ``emg_stiffness`` for recorders); write the stylus force from the newest arm state's
    wrench (``arm_state`` port: written by ``link`` only while the follower is active; zero when older than
    ``FEEDBACK_MAX_AGE_NS``). The status's ``stylus_feedback_since_ns`` is the loop time since which every step
    took its force from a fresh state of an active follower (``None``: the newest step had none), so a reader
    can tell a settled force from one still recovering from a gap.
    With ``[master] skill`` (or ``teleimpedance master --skill FILE``) the same step then runs
    :class:`~teleimpedance.tasks.skill_player.SkillPlayer` (the learned trajectory and stiffness) and
    :class:`~teleimpedance.tasks.takeover.Takeover`, and publishes the latter's command instead: the skill
    while the stylus's ``skill_button`` is up, the operator's command while it is held, every switch
    rate-limited (``skill_switch_speed_m_s``, ``skill_switch_rate``); the skill's clock runs only while the
    follower is active (fresh ``arm_state``) and the arm has caught up with it. Same watchdog, latency and
    recording as teleoperation: the commands go out on the same ``arm_command`` key.
``ping`` / ``status``
    as the hand master.

What must hold: nothing blocks the loop; a stylus that fails stops the commands (the follower's watchdog then
makes the arm safe) and the master reports mode ``error``; on stop the stylus gets zero force and both
devices are finalized. The Luo calibration comes from ``[master] emg_calibration`` (a file written by
``teleimpedance calibrate emg --out``).

The EMG tele-impedance experiment runs the same ``emg`` and ``teleimpedance`` task objects, wired to the arm
follower's task in process.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import DaemonError, StatusWriter, every, finite_or_none
from teleimpedance.runtime.apps.daemons.master_authority import MasterAuthority
from teleimpedance.runtime.apps.daemons.peer_mode import FollowerModeView
from teleimpedance.runtime.apps.daemons.status import LatencyStatus, LoopStatus, MasterDaemonStatus
from teleimpedance.runtime.hal import DeviceError, EmgSensor, HapticStylus
from teleimpedance.runtime.ports import Mode, Port
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport import wire
from teleimpedance.tasks.emg_luo import LuoParams, LuoStiffnessTask
from teleimpedance.tasks.skill import Skill
from teleimpedance.tasks.skill_player import SkillPlayer
from teleimpedance.tasks.takeover import Takeover
from teleimpedance.tasks.workspace_mapping import ForceFeedback, StiffnessMap, TeleimpedanceMaster, WorkspaceMap

#: Arm states older than this (master clock, receive time) give no force feedback: better none than stale.
FEEDBACK_MAX_AGE_NS = 100_000_000


def luo_params(cfg, base_dir: Path) -> LuoParams:
    """Luo parameters from ``[master] emg_calibration`` (the ``luo`` object of the calibration JSON)."""
    if not cfg.emg_calibration:
        return LuoParams()
    path = (Path(base_dir) / cfg.emg_calibration).resolve()
    try:
        luo = json.loads(path.read_text())["luo"]
        return LuoParams(
            window_k=int(luo["window_k"]),
            envelope_m=int(luo["envelope_m"]),
            beta=float(luo["beta"]),
            u_scale=float(luo["u_scale"]),
            rho_min=float(luo["rho_min"]),
            rho_max=float(luo["rho_max"]),
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DaemonError(
            f"[master] emg_calibration = {cfg.emg_calibration!r}: cannot use {path}: {exc!r}; write "
            "one with 'teleimpedance calibrate emg --out FILE' or leave the key empty"
        ) from exc


@dataclass(slots=True)
class ArmMasterStatus(MasterDaemonStatus):
    """The arm master's status (the JSON ``status`` event, the status line and the status message)."""

    wire_role: ClassVar[wire.Role] = wire.Role.MASTER

    rig: str
    mode: str
    error: str
    follower_present: bool
    follower_mode: str | None
    t_ns: int
    emg: dict[str, Any]
    command: dict[str, Any]
    stylus_force_n: list[float]
    stylus_feedback_since_ns: int | None
    commands_sent: int
    send_failures: int
    arm_states_received: int
    follower_applied_seq: int
    follower_wrench: list[float] | None
    follower_stiffness: list[float] | None
    stylus_errors: int
    bad_payloads: dict[str, int]
    latency: LatencyStatus
    loop: LoopStatus
    role: str = "master"
    device: str = "arm"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0
    skill: dict[str, Any] | None = None  # source, tau_s, duration_s, done, blending, switches, takeovers

    def line(self) -> str:
        lat, emg = self.latency, self.emg
        rtt = "-" if lat.rtt_p50_ms is None else f"{lat.rtt_p50_ms:.2f}"
        a = "-" if emg["a"] is None else f"{emg['a']:.3f}"
        k = self.command["stiffness"][0] if self.command["stiffness"] else float("nan")
        f = " ".join(f"{x:.2f}" for x in self.stylus_force_n)
        sk = self.skill
        skill = "" if sk is None else f" | {sk['source']} τ {sk['tau_s']:.2f}/{sk['duration_s']:.2f} s"
        return (
            f"master {self.rig} arm {self.mode}{skill} | follower {'up' if self.follower_present else 'down'} "
            f"{self.follower_mode or '-'} | ā {a} ({emg['state']}) K {k:.0f} N/m | sent {self.commands_sent} "
            f"applied #{self.follower_applied_seq} | stylus F [{f}] N | rtt p50 {rtt} ms | overruns "
            f"{self.loop.overruns}"
        )


class ArmMasterDaemon(Daemon):
    role, peer = "master", "follower"

    def __init__(
        self,
        rig,
        emg: EmgSensor,
        stylus: HapticStylus,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
        base_dir: str | Path = ".",
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.master
        self.stylus = self.devices.adopt(stylus)
        self.emg = self.devices.adopt(emg)
        params = luo_params(cfg, Path(base_dir))
        try:
            self.luo = LuoStiffnessTask(
                emg,
                params,
                hold_s=cfg.emg_hold_s,
                ramp_s=cfg.emg_ramp_s,
                safe_stiffness=params.a_min + (params.a_max - params.a_min) * cfg.emg_safe_stiffness,
                recover_s=cfg.emg_recover_s,
                quiet_s=cfg.emg_quiet_s or None,
            )
        except ValueError as exc:
            raise DaemonError(f"[master] EMG loss handling: {exc}; check emg_hold_s and emg_quiet_s") from exc
        try:
            self.workspace = WorkspaceMap(scale=cfg.arm_scale, axes=tuple(cfg.arm_axes), offset=tuple(cfg.arm_offset_m))
            self.stiffness_map = StiffnessMap(
                a_min=params.a_min,
                a_max=params.a_max,
                translational=tuple(cfg.arm_stiffness_n_per_m),
                rotational=tuple(cfg.arm_rot_stiffness),
            )
        except (ValueError, TypeError) as exc:
            raise DaemonError(
                f"[master] arm mapping: {exc}; check arm_axes, arm_offset_m, arm_stiffness_n_per_m, arm_rot_stiffness"
            ) from exc
        self.arm_state: Port[wire.ArmStateMsg | None] = Port("arm_state")
        self.master = TeleimpedanceMaster(
            stylus,
            activation=self.luo.activation,
            arm_state=self.arm_state,
            workspace=self.workspace,
            stiffness=self.stiffness_map,
            force_feedback=ForceFeedback(gain=cfg.arm_feedback_gain, max_force=cfg.arm_feedback_max_n),
            max_state_age_ns=FEEDBACK_MAX_AGE_NS,
        )
        self.player: SkillPlayer | None = None
        self.takeover: Takeover | None = None
        if cfg.skill:
            self._play(cfg.skill, Path(base_dir))
        self._command = (self.takeover.command if self.takeover is not None else self.master.command).reader()
        self.authority = MasterAuthority(self.devices, self.note, clock)
        self.cmd_out = transport.outlet("arm_command")
        self.emg_out = transport.outlet("emg_stiffness")
        self.state_in = transport.inlet("arm_state", "follower")
        self._open_link(self.state_in)
        self.follower_state: wire.ArmStateMsg | None = None
        self.follower = FollowerModeView(self.note)

    def _play(self, skill_file: str, base_dir: Path) -> None:
        cfg = self.cfg
        path = (base_dir / skill_file).resolve()
        try:
            skill = Skill.load(path)
        except ValueError as exc:
            raise DaemonError(f"[master] skill = {skill_file!r}: {exc}") from exc
        hold: Port[bool] = Port("skill_hold", False)
        self.player = SkillPlayer(skill, stiffness=self.stiffness_map, hold=hold)
        self.takeover = Takeover(
            skill=self.player.command,
            skill_activation=self.player.activation,
            operator=self.master.command,
            operator_activation=self.luo.activation,
            stylus=self.master.stylus_state,
            hold=hold,
            arm_state=self.arm_state,
            stiffness=self.stiffness_map,
            button=cfg.skill_button,
            max_speed=cfg.skill_switch_speed_m_s,
            max_rate=cfg.skill_switch_rate,
            max_state_age_ns=FEEDBACK_MAX_AGE_NS,
        )
        self.skill_file = str(path)

    def _tasks(self, base_hz: float) -> list:
        rate = every(base_hz, self.tc.command_rate_hz, "transport.command_rate_hz")
        return [
            (FunctionTask("link", self.link_step), None),
            (self.luo, rate, "command"),  # one group: teleimpedance reads luo's stiffness on the same tick
            (FunctionTask("teleimpedance", self.teleimpedance_step), rate, "command"),
        ]

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self.begin_tick(period_s)
        newest = None
        for r in self.state_in.poll():
            newest = r
        if newest is not None:
            msg = newest.msg
            self.follower_state = msg
            # only an active follower's wrench is feedback (a safe or failed arm's is not the operator's doing)
            self.arm_state.write(msg if msg.mode == wire.FollowerMode.ACTIVE else None, now)
            self.follower.on_state(msg.mode, msg.safe_reason, now)
        self.follower.on_presence(self.link.serve(now), now)
        self.follower.check(now)

    def teleimpedance_step(self, now: int, period_s: float) -> None:
        if self.authority.mode == Mode.ERROR:
            return  # no commands: the follower's watchdog makes the arm safe
        stamp = self.clock()
        try:
            self.master.step(now, period_s)
        except DeviceError as exc:
            self.authority.device_failed(self.stylus, str(exc), now)  # zero force
            return
        if self.takeover is not None and self.player is not None:
            self.player.step(now, period_s)
            self.takeover.step(now, period_s)
        cmd = self._command.take()
        if cmd is not None:
            a = self.master.a if self.takeover is None else self.takeover.a
            self.cmd_out.send(
                wire.ArmCommandMsg(
                    position=cmd.position,
                    stiffness=cmd.stiffness,
                    rotation=cmd.rotation,
                    damping=cmd.damping,
                    activation=a,
                    source_ns=stamp,
                )
            )
            self.emg_out.send(wire.EmgStiffnessMsg(activation=a, stiffness=cmd.stiffness, stamp_ns=stamp))
        self.work_done()

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> str:
        return self.authority.name

    @property
    def error(self) -> str:
        return self.devices.error

    def status(self) -> ArmMasterStatus:
        fs, cmd = self.follower_state, self.master.command.value
        return ArmMasterStatus(
            rig=self.t.rig,
            mode=self.mode,
            error=self.error,
            follower_present=self.link.peer_present(),
            follower_mode=self.follower.mode_name,
            t_ns=self.clock(),
            skill=self._skill_status(),
            emg={
                "a": finite_or_none(self.luo.stiffness),
                "rho": finite_or_none(self.luo.rho),
                "state": self.luo.state,
                "samples": self.luo.stats.samples,
                "read_errors": self.luo.stats.read_errors,
                "losses": self.luo.stats.losses,
            },
            command={
                "position_m": [round(float(x), 5) for x in cmd.position] if cmd is not None else None,
                "stiffness": [round(float(x), 3) for x in cmd.stiffness] if cmd is not None else None,
            },
            stylus_force_n=[round(float(x), 4) for x in self.master.stylus_force],
            stylus_feedback_since_ns=self.master.feedback_since_ns,
            commands_sent=self.cmd_out.sent,
            send_failures=self.send_failures(),
            arm_states_received=self.state_in.decoder.decoded,
            follower_applied_seq=fs.cmd_seq if fs else 0,
            follower_wrench=[round(float(x), 4) for x in fs.wrench] if fs else None,
            follower_stiffness=[round(float(x), 3) for x in fs.stiffness] if fs else None,
            stylus_errors=self.authority.errors(self.stylus),
            bad_payloads=self.bad_payloads(),
            latency=LatencyStatus(**self.link_latency()),
            loop=self.loop_status(),
        )

    def _skill_status(self) -> dict[str, Any] | None:
        p, sw = self.player, self.takeover
        if p is None or sw is None:
            return None
        return {
            "file": self.skill_file,
            "source": sw.source.value,
            "tau_s": round(p.tau, 4),
            "duration_s": round(p.skill.duration, 4),
            "done": p.done,
            "blending": sw.blending,
            "ready": sw.ready,
            "switches": sw.switches,
            "takeovers": sw.takeovers,
        }

    def _latency_histograms(self) -> dict:
        return {"state_age": self.state_in.age}

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """The stylus without force, both devices deactivated and finalized. Never raises."""
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> ArmMasterDaemon:
    """The arm master of the daemon table (:mod:`.table`)."""
    return ArmMasterDaemon(rig, devices[0], devices[1], transport, base_dir=base_dir, **kw)
