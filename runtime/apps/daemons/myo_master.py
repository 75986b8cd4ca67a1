"""The master daemon's myoelectric mode (``[master] device = "myoelectric"``): two EMG sensors → the dual arm.

Tasks, in tick order (every tick, at the loop's base rate: the Fukuda front end and the classifier run at
1 kHz, the chapter's sampling rate):

``link``
    take the follower's newest ``dual_arm_state`` (for the status; mode changes are reported), answer pings,
    take pongs of our own pings, poll presence.
``emg-left`` / ``emg-right``
    :class:`~teleimpedance.tasks.emg_fukuda.FukudaEmgTask`: rectification, 1 Hz envelope, F_EMG and x(n) of
    every new sample → each arm's ``pattern`` port.
``myoelectric``
    :class:`~teleimpedance.tasks.myoelectric.MyoelectricMaster`: LLGMN posteriors, motion determination with
    the task model's γ and f, α, the Petri net → the ``intent`` port; with ``[master] myo_adaptive`` each arm's
    decisions feed its :class:`~teleimpedance.tasks.adaptive_learning.AdaptiveLearner`, whose relearns run in a
    worker process (:class:`~.relearn_worker.ProcessRelearner`, started before the loop).
``send`` (``transport.command_rate_hz``)
    the newest intent as a ``myo_command``.
``ping`` / ``status``
    as every daemon.

The model comes from ``[master] myo_model`` (``teleimpedance calibrate myoelectric --out``); the Petri net
from ``myo_task_model`` (empty: the shipped reconstruction of the chapter's Fig. 10). What must hold: nothing
blocks the loop (the relearn workers are polled); a firing of the net is reported as a ``transition`` event; on
stop the relearn workers are stopped and both sensors finalized. The ``myoelectric`` experiment runs the same
``emg-*`` and ``myoelectric`` task objects in process.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from teleimpedance.runtime.apps.daemons.base import Daemon
from teleimpedance.runtime.apps.daemons.common import DaemonError, StatusWriter, every
from teleimpedance.runtime.apps.daemons.master_authority import MasterAuthority
from teleimpedance.runtime.apps.daemons.relearn_worker import ProcessRelearner
from teleimpedance.runtime.apps.daemons.status import LatencyStatus, LoopStatus, MasterDaemonStatus
from teleimpedance.runtime.hal import EmgSensor
from teleimpedance.runtime.ports import Mode, Port
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport import wire
from teleimpedance.tasks.adaptive_learning import AdaptiveLearner, LearningSet
from teleimpedance.tasks.emg_fukuda import FukudaEmgTask
from teleimpedance.tasks.motion_determination import DeterminationParams
from teleimpedance.tasks.myo_calibration import ArmModel
from teleimpedance.tasks.myoelectric import MyoelectricMaster, MyoIntent
from teleimpedance.tasks.petri import PetriNet, PetriNetError, TaskModel

ARMS = ("left", "right")


def load_models(cfg, base_dir: Path) -> dict[str, ArmModel]:
    """Both arms' models from ``[master] myo_model``; :class:`DaemonError` saying how to make one."""
    if not cfg.myo_model:
        raise DaemonError(
            '[master] device = "myoelectric" needs myo_model: write one with '
            "'teleimpedance calibrate myoelectric --out FILE' and name it there"
        )
    path = (Path(base_dir) / cfg.myo_model).resolve()
    try:
        data = json.loads(path.read_text())
        return {arm: ArmModel.from_dict(data["arms"][arm]) for arm in ARMS}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DaemonError(
            f"[master] myo_model = {cfg.myo_model!r}: cannot use {path}: {exc!r}; write it again with "
            "'teleimpedance calibrate myoelectric --out FILE'"
        ) from exc


def determination(values: list[float], key: str) -> DeterminationParams:
    if len(values) != 4:
        raise DaemonError(f"[master] {key} needs four numbers A1, A2, B1, B2, got {values}")
    a1, a2, b1, b2 = values
    try:
        return DeterminationParams(a1=a1, a2=a2, b1=b1, b2=b2)
    except ValueError as exc:
        raise DaemonError(f"[master] {key}: {exc}") from exc


def intent_message(intent: MyoIntent, source_ns: int) -> wire.MyoCommandMsg:
    left, right = intent.left, intent.right
    return wire.MyoCommandMsg(
        (left.alpha, right.alpha),
        (left.impedance_scale, right.impedance_scale),
        (*left.position, *right.position),
        (
            left.sphere.radius_m,
            left.sphere.stiffness,
            left.sphere.damping,
            right.sphere.radius_m,
            right.sphere.stiffness,
            right.sphere.damping,
        ),
        source_ns=source_ns,
        place=intent.place,
        left_motion=left.motion,
        right_motion=right.motion,
    )


@dataclass(slots=True)
class MyoMasterStatus(MasterDaemonStatus):
    """The myoelectric master's status (the JSON ``status`` event, the status line and the status message)."""

    wire_role: ClassVar[wire.Role] = wire.Role.MASTER

    rig: str
    mode: str
    error: str
    follower_present: bool
    follower_mode: str | None
    t_ns: int
    place: str
    arms: dict[str, Any]
    fired: list[str]
    commands_sent: int
    send_failures: int
    states_received: int
    follower_applied_seq: int
    bad_payloads: dict[str, int]
    latency: LatencyStatus
    loop: LoopStatus
    role: str = "master"
    device: str = "myoelectric"
    device_problems: dict[str, Any] = field(default_factory=dict)
    status_skipped: int = 0

    def line(self) -> str:
        rtt = "-" if self.latency.rtt_p50_ms is None else f"{self.latency.rtt_p50_ms:.2f}"
        arms = " ".join(f"{a[0].upper()} {s['motion']} α {s['alpha']:.2f}" for a, s in self.arms.items())
        return (
            f"master {self.rig} myoelectric {self.mode} | follower {'up' if self.follower_present else 'down'} "
            f"{self.follower_mode or '-'} | place {self.place} | {arms} | fired {len(self.fired)} | sent "
            f"{self.commands_sent} | rtt p50 {rtt} ms | overruns {self.loop.overruns}"
        )


class MyoMasterDaemon(Daemon):
    role, peer = "master", "follower"

    def __init__(
        self,
        rig,
        emg_left: EmgSensor,
        emg_right: EmgSensor,
        transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
        base_dir: str | Path = ".",
    ) -> None:
        super().__init__(rig, transport, clock=clock, out=out, json_status=json_status)
        cfg = self.cfg = rig.master
        sensors = {"left": self.devices.adopt(emg_left), "right": self.devices.adopt(emg_right)}
        models = load_models(cfg, Path(base_dir))
        try:
            net = PetriNet.load((Path(base_dir) / cfg.myo_task_model) if cfg.myo_task_model else None)
            task = TaskModel(net, dwell_s=cfg.myo_dwell_s)
        except PetriNetError as exc:
            raise DaemonError(f"[master] myo_task_model: {exc}") from exc
        try:
            self.fronts = {arm: FukudaEmgTask(sensors[arm], models[arm].fukuda, name=f"emg-{arm}") for arm in ARMS}
        except ValueError as exc:
            raise DaemonError(f"[master] emg_left/emg_right do not match myo_model: {exc}; recalibrate") from exc
        self.relearners: dict[str, ProcessRelearner] = {}
        learners = {}
        if cfg.myo_adaptive:
            for arm in ARMS:
                try:
                    self.relearners[arm] = ProcessRelearner().start()
                except RuntimeError as exc:
                    raise DaemonError(f"[master] myo_adaptive: {exc}; set myo_adaptive = false to run without") from exc
                m = models[arm]
                learners[arm] = AdaptiveLearner(m.net, LearningSet(m.teacher_x, m.teacher_y), self.relearners[arm])
        params = {
            "left": determination(cfg.myo_determination_left, "myo_determination_left"),
            "right": determination(cfg.myo_determination_right, "myo_determination_right"),
        }
        self.targets: Port[Any] | None = None
        if cfg.myo_targets == "bottle-task":
            self.targets = Port("wrist_targets")
        try:
            self.master = MyoelectricMaster(
                {arm: f.pattern for arm, f in self.fronts.items()},
                models,
                task,
                determination=params,
                learners=learners,
                targets=self.targets,
            )
        except ValueError as exc:
            raise DaemonError(f"[master] myo_model: {exc}") from exc
        self.task_model = task
        self._intent = self.master.intent.reader()
        self._reported = 0
        self.authority = MasterAuthority(self.devices, self.note, clock)
        self.cmd_out = transport.outlet("myo_command")
        self.state_in = transport.inlet("dual_arm_state", "follower")
        self._open_link(self.state_in)
        self.follower_state: wire.DualArmStateMsg | None = None
        self.follower_mode: int | None = None
        self._t0: int | None = None

    def _tasks(self, base_hz: float) -> list:
        rate = every(base_hz, self.tc.command_rate_hz, "transport.command_rate_hz")
        tasks: list = [(FunctionTask("link", self.link_step), None)]
        if self.targets is not None:
            tasks.append((FunctionTask("wrist", self.wrist_step), None))
        tasks += [(f, None) for f in self.fronts.values()]
        tasks += [(FunctionTask("myoelectric", self.master_step), None), (FunctionTask("send", self.send_step), rate)]
        return tasks

    # ------------------------------------------------------------------ tasks
    def link_step(self, now: int, period_s: float) -> None:
        self.begin_tick(period_s)
        newest = None
        for r in self.state_in.poll():
            newest = r
        if newest is not None:
            msg = newest.msg
            self.follower_state = msg
            if msg.mode != self.follower_mode:
                self.follower_mode = msg.mode
                mode, reason = wire.FollowerMode(msg.mode).name.lower(), wire.SafeReason(msg.safe_reason).name.lower()
                self.note("follower_mode", f"follower is {mode} ({reason})", mode=mode, reason=reason, t_ns=now)
        self.link.serve(now)

    def wrist_step(self, now: int, period_s: float) -> None:
        """The scripted operator's wrist path (``[master] myo_targets = "bottle-task"``), from the loop's start."""
        from teleimpedance.hal_sim.motions import bottle_task_wrist

        if self._t0 is None:
            self._t0 = now
        assert self.targets is not None
        self.targets.write(bottle_task_wrist((now - self._t0) / 1e9), now)

    def master_step(self, now: int, period_s: float) -> None:
        if self.authority.mode == Mode.ERROR:
            return
        self.master.step(now, period_s)
        fired = self.task_model.fired
        while self._reported < len(fired):
            f = fired[self._reported]
            self._reported += 1
            self.note(
                "transition",
                f"task model: {f.transition} → {f.place}",
                transition=f.transition,
                place=f.place,
                t_ns=f.t_ns,
            )
        self.work_done()

    def send_step(self, now: int, period_s: float) -> None:
        if self.authority.mode == Mode.ERROR:
            return
        intent = self._intent.take()
        if intent is not None:
            self.cmd_out.send(intent_message(intent, self.clock()))

    # ------------------------------------------------------------------ reading
    @property
    def mode(self) -> str:
        return self.authority.name

    def _arm_status(self, arm: str) -> dict[str, Any]:
        s = self.master.arms[arm]
        d = s.decision
        learner = self.master.learners.get(arm)
        out: dict[str, Any] = {
            "motion": d.index if d is not None else 0,
            "alpha": round(s.alpha, 4),
            "force": round(s.force, 4),
            "entropy": round(d.entropy, 4) if d is not None else None,
            "decisions": s.decisions,
            "samples": self.fronts[arm].stats.samples,
            "read_errors": self.fronts[arm].stats.read_errors,
        }
        if learner is not None:
            st = learner.stats
            out["adaptation"] = {
                "added": st.added,
                "submitted": st.submitted,
                "accepted": st.accepted,
                "rejected": st.rejected,
                "worker_error": self.relearners[arm].error,
            }
        return out

    def status(self) -> MyoMasterStatus:
        fs = self.follower_state
        return MyoMasterStatus(
            rig=self.t.rig,
            mode=self.mode,
            error=self.devices.error,
            follower_present=self.link.peer_present(),
            follower_mode=None if self.follower_mode is None else wire.FollowerMode(self.follower_mode).name.lower(),
            t_ns=self.clock(),
            place=self.task_model.place,
            arms={arm: self._arm_status(arm) for arm in ARMS},
            fired=[f.transition for f in self.task_model.fired[-10:]],
            commands_sent=self.cmd_out.sent,
            send_failures=self.send_failures(),
            states_received=self.state_in.decoder.decoded,
            follower_applied_seq=fs.cmd_seq if fs else 0,
            bad_payloads=self.bad_payloads(),
            latency=LatencyStatus(**self.link_latency()),
            loop=self.loop_status(),
        )

    def _latency_histograms(self) -> dict:
        return {"state_age": self.state_in.age}

    # ------------------------------------------------------------------ stop
    def shutdown(self) -> None:
        """Stop the relearn workers, release both sensors. Never raises."""
        for worker in self.relearners.values():
            try:
                worker.close()
            except Exception as exc:  # reported, never raised
                self.note("device_problem", f"relearn worker did not stop: {exc!r}", error=repr(exc))
        self.devices.release()


def build(rig, devices: list, transport, *, base_dir, **kw) -> MyoMasterDaemon:
    """The myoelectric master of the daemon table (:mod:`.table`)."""
    return MyoMasterDaemon(rig, devices[0], devices[1], transport, base_dir=base_dir, **kw)
