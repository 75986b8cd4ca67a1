"""``teleimpedance experiment hil``: the sponge grasp through the real Inspire serial driver and its emulator.

Hardware in the loop without hardware (issue #6 item 5). For each control mode (position, fixed-gain
impedance, adaptive FL-DCP) one grasp runs on two paths and the stabilised contact force is compared:

- **HIL** (real clock): ``teleimpedance emulate inspire --backend sim`` in its own process (a fresh MuJoCo
  world with the object, the ``SimHand`` behind the emulated RH56 firmware, replies paced at the baud rate),
  and here a 1 kHz :class:`~teleimpedance.runtime.scheduler.Scheduler` on the real clock with the real
  ``InspireSerialHand`` on the emulator's pty. The hand has no torque mode, so the pipeline sends the
  force-limited position equivalent (ANGLE_SET + FORCE_SET + SPEED_SET) and sees a new state ~110 times a
  second (the serial wire's limit), not every tick.
- **direct** (lockstep, ``driver = "sim"``): the same grasp on the ``SimHand`` in-process on a virtual clock,
  one physics step per tick, a fresh state every tick and torque-mode impedance.
- **direct, force-limited** (lockstep; ``--no-direct-flp`` skips it): the direct sim hand with the torque
  capability ignored, i.e. the force-limited position equivalent at 1 kHz. It separates the two reasons the
  absolute forces differ (the control law, and the serial update rate): docs/hil.md.

Everything else is identical on the paths: the scripted operator of the grasp experiment (trial ``--trial`` of
seed ``--seed``, sampled at the glove rate through the default glove mapping), the pipeline parameters of the
grasp experiment (:mod:`.grasp`), the control rate, and what is measured: the *hand-reported* fingertip
forces (``HandState.forces``: the sim's fingertip touch sensors, on the HIL path as FORCE_ACT grams over the
wire). The stabilised contact force of a trial is the mean over its last ``stable_s`` of the mean over the five
fingertips. The claim checked (the exit status): position > fixed > adaptive on every path, i.e. the ordering
agrees.

Only the standard library is imported at module level; numpy, MuJoCo and the driver inside the functions.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from teleimpedance.runtime.apps.experiments.grasp_reference import MODES  # the grasp experiment's control modes

if TYPE_CHECKING:
    import numpy as np

HELP = "hardware in the loop: the sponge grasp through the Inspire serial driver + emulator vs the direct sim hand"
DESCRIPTION = (
    "Runs the compliant grasp of the sponge in each mode (position, fixed, adaptive) through the real Inspire "
    "serial driver talking to the emulated RH56 firmware on a pty (MuJoCo SimHand behind it, replies paced at "
    "115200 baud, so this runs in real time: about (S + 2) s per mode), and the same grasp on the direct "
    "simulated hand in lockstep. Reports the stabilised contact force per mode for both paths and whether the "
    "ordering position > fixed > adaptive agrees (exit status 0 if it holds on every path)."
)
EXAMPLES = [
    "teleimpedance experiment hil --json hil.json --plots plots/",
    "teleimpedance experiment hil --seconds 4",
    "teleimpedance experiment hil --modes position adaptive --turnaround 0.004   # the real hand's reply delay",
]

PATHS: tuple[str, ...] = ("hil", "direct", "direct_flp")
PATH_LABELS = {
    "hil": "HIL: serial driver + emulator (force-limited position, real clock)",
    "direct": "direct sim hand (torque impedance, lockstep)",
    "direct_flp": "direct sim hand, force-limited position (lockstep)",
}
N_FINGERS = 5
#: ``inspire-serial`` settings for hardware in the loop (deploy/hil-inspire.toml uses the same; a test checks).
#: The defaults give up after 6 failed attempts (~0.15 s of silence): right for the real hand, too tight for an
#: emulator that is itself a Python process which a loaded 2-core machine can stall for 100 ms and more. Retry
#: timing is unchanged; only the give-up point moves (40 attempts, ~1 s), and every timeout is still counted.
HIL_DRIVER_SETTINGS = {"max_consecutive_failures": 40, "startup_timeout_s": 5.0}


@dataclass
class Settings:
    """What the experiment runs (docs/hil.md: why these values)."""

    seconds: float = 5.0  # one grasp: operator onset 0.5 s, contact ~1.2 s, identified ~2.2 s, then holding
    stable_s: float = 1.0  # "stabilised": the last second of the trial
    object: str = "sponge"
    modes: tuple[str, ...] = MODES
    seed: int = 0  # operator seed
    trial: int = 0  # operator variability draw (the same on every path)
    rate_hz: float = 1000.0  # the hand loop on both paths
    glove_rate_hz: float = 62.5  # operator samples (1 kHz / 16, as in the grasp experiment)
    baudrate: int = 115200
    turnaround_s: float = 0.0  # extra reply latency of the emulated hand (the real RH56: ~0.004 s)
    direct_flp: bool = True  # also run the direct sim hand in force-limited position mode
    emulator_start_timeout_s: float = 60.0

    def check(self) -> None:
        if not 0 < self.stable_s < self.seconds:
            raise ValueError("stable_s must be > 0 and shorter than --seconds")
        if self.seconds < 3.0:
            raise ValueError("--seconds must be at least 3 (contact ~1.2 s, then the 1 s identification window)")
        if self.seconds > 600.0:
            raise ValueError("--seconds must be at most 600 per grasp (the HIL path runs in real time)")
        if not 0.0 <= self.turnaround_s <= 1.0:
            raise ValueError("--turnaround must be 0..1 s (the real RH56 answers in ~0.004 s)")
        unknown = set(self.modes) - set(MODES)
        if unknown or not self.modes:
            raise ValueError(f"unknown modes {sorted(unknown)}; known: {', '.join(MODES)}")
        div = self.rate_hz / self.glove_rate_hz
        if abs(div - round(div)) > 1e-9:
            raise ValueError("the glove rate must be the loop rate divided by an integer")

    @property
    def paths(self) -> tuple[str, ...]:
        return PATHS if self.direct_flp else PATHS[:2]


# ------------------------------------------------------------------------------------------- the emulator
class EmulatorProcess:
    """:func:`~teleimpedance.runtime.apps.emulate.run_inspire_emulator` with the sim backend (what
    ``teleimpedance emulate inspire --backend sim`` runs) in a child process serving a pty at ``link``.

    ``start()`` returns once the emulator printed its port (it then answers the driver; ``banner`` holds its
    lines up to that one); ``stop()`` sends SIGINT (the emulator removes its link, says what it served and
    exits; ``output`` then holds its later stdout and its stderr tail) and SIGKILL only if it does not exit
    within 10 s.
    """

    def __init__(
        self,
        link: str | Path,
        *,
        sim_object: str = "sponge",
        baudrate: int = 115200,
        turnaround_s: float = 0.0,
        python: str = sys.executable,
    ) -> None:
        from teleimpedance.runtime.apps.emulate import run_inspire_emulator
        from teleimpedance.runtime.apps.launch import ChildProcess

        self.link = str(link)
        kwargs = {
            "link": self.link,
            "backend": "sim",
            "sim_object": sim_object,
            "baudrate": baudrate,
            "turnaround_s": turnaround_s,
        }
        self.child = ChildProcess(run_inspire_emulator, kwargs, name="the Inspire emulator", python=python)
        self.banner: list[str] = []
        self.output = ""

    @property
    def proc(self):
        return self.child.proc

    def start(self, timeout_s: float = 60.0) -> EmulatorProcess:
        self.child.start()
        try:
            port = self.child.wait_for_line(lambda line: line.startswith("serial port:"), timeout=timeout_s)
        except TimeoutError as exc:
            self.stop()
            launched = f"{self.child.target} {self.child.arguments}"
            raise RuntimeError(f"{exc}\n{launched}\n{self.output}".strip()) from None
        except BaseException:
            self.stop()
            raise
        self.banner = self.child.other_lines[: self.child.other_lines.index(port) + 1]
        return self

    def stop(self) -> int | None:
        rc = self.child.stop(timeout=10.0)
        if rc is not None:
            self.output = "\n".join([*self.child.other_lines[len(self.banner) :], *self.child.stderr_tail])
        return rc

    def __enter__(self) -> EmulatorProcess:
        return self if self.proc is not None else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------------------------------- one trial
@dataclass
class TrialResult:
    """Traces of one grasp on one path. ``t`` in s since the loop started; forces as the hand reported them."""

    path: str
    mode: str
    t: np.ndarray  # (n,) s
    force: np.ndarray  # (n, 5) hand-reported fingertip force at each tick (the newest state), N
    fresh: np.ndarray  # (n,) bool: the state read at this tick was new (not STALE)
    threshold: np.ndarray  # (n, 5) commanded force threshold (FORCE_SET equivalent), N; NaN when none was sent
    position: np.ndarray  # (n, 6) hand DOF angles read, rad
    target: np.ndarray  # (n, 6) filtered operator target, rad
    F_r: float
    K_r: float
    identified_at_s: float
    ticks: int
    overruns: int
    wall_s: float
    faults: dict = field(default_factory=dict)

    def stabilised_force(self, last_s: float) -> float:
        """Mean over the last ``last_s`` of the mean fingertip force (N)."""
        window = self.t > self.t[-1] - last_s
        return float(self.force[window].mean())

    @property
    def peak_force(self) -> float:
        """The largest fingertip force of the grasp (the impact), N: what the identification's samples see."""
        return float(self.force.max())

    @property
    def state_rate_hz(self) -> float:
        """New hand states per second seen by the loop."""
        span = self.t[-1] - self.t[0]
        return float(self.fresh.sum() / span) if span > 0 else math.nan


class _Trace:
    """The HIL sink: the hand task's ports each tick into preallocated traces."""

    name = "trace"

    def __init__(self, hand_task, n: int) -> None:
        import numpy as np

        self.task = hand_task
        self._result = hand_task.result.reader()
        self.n = n
        self.i = 0
        self.t = np.zeros(n)
        self.force = np.zeros((n, N_FINGERS))
        self.fresh = np.zeros(n, dtype=bool)
        self.threshold = np.full((n, N_FINGERS), np.nan)
        self.position = np.zeros((n, 6))
        self.target = np.zeros((n, 6))
        self.start_ns: int | None = None
        self.identified_ns: int | None = None
        self._last_stamp = None

    def step(self, now_ns: int, period_s: float) -> None:
        if self.start_ns is None:
            self.start_ns = now_ns
        r = self._result.take()
        if r is None:
            return
        state, sent = self.task.state.value, self.task.sent.value
        if r.identification is not None and self.identified_ns is None:
            self.identified_ns = now_ns - self.start_ns
        i = self.i
        if i < self.n:
            self.t[i] = (now_ns - self.start_ns) * 1e-9
            self.force[i] = state.forces[:N_FINGERS]
            self.fresh[i] = state.stamp_ns != self._last_stamp
            if sent.max_forces is not None:
                self.threshold[i] = sent.max_forces[:N_FINGERS]
            self.position[i] = state.positions
            self.target[i] = r.command.positions
            self.i = i + 1
        self._last_stamp = state.stamp_ns

    def result(self, path: str, mode: str, sched, wall_s: float, faults: dict) -> TrialResult:
        used = self.i
        p = self.task.pipeline.result
        return TrialResult(
            path=path,
            mode=mode,
            t=self.t[:used].copy(),
            force=self.force[:used].copy(),
            fresh=self.fresh[:used].copy(),
            threshold=self.threshold[:used].copy(),
            position=self.position[:used].copy(),
            target=self.target[:used].copy(),
            F_r=float(p.F_r),
            K_r=float(p.K_r),
            identified_at_s=self.identified_ns * 1e-9 if self.identified_ns is not None else math.nan,
            ticks=sched.counters.ticks,
            overruns=sched.counters.overruns,
            wall_s=wall_s,
            faults=faults,
        )


def _run_loop(settings: Settings, hand, mode: str, clock, *, torque: bool, hook=None):
    """The grasp's task objects (those of the grasp experiment and the daemons) on ``hand``: the scripted operator
    wearing the sim glove → :class:`GloveOperator` → :class:`HandControl` → the trace."""
    from teleimpedance.hal_sim.glove import SimGlove
    from teleimpedance.runtime.apps.experiments.grasp import Settings as GraspSettings
    from teleimpedance.runtime.apps.experiments.grasp import operator_profile, pipeline_params
    from teleimpedance.runtime.ports import FixedAuthority
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.tasks.glove_mapping import GloveMapper, GloveOperator
    from teleimpedance.tasks.hand_control import HandControl
    from teleimpedance.tasks.hand_pipeline import HandPipeline

    grasp = GraspSettings(operator="scripted")  # HIL compares paths under the open-loop operator (docs/hil.md)
    glove = SimGlove(
        SimGlove.Settings(
            seed=settings.seed, trial=settings.trial, rate_hz=settings.glove_rate_hz, profile=operator_profile(grasp)
        ),
        clock=clock,
    )
    glove.configure()
    glove.activate()
    sched = Scheduler(settings.rate_hz, clock, name=f"hil-{mode}")
    authority = FixedAuthority(on_failure=lambda reason: sched.request_stop(f"device failed: {reason}"))
    pipeline = HandPipeline(
        hand.limits.lower,
        hand.limits.upper,
        replace(pipeline_params(grasp), mode=mode),
        torque_capable=torque and "torque" in hand.capabilities,
    )
    operator = GloveOperator(glove, GloveMapper(hand.limits.lower, hand.limits.upper), authority=authority, mode=mode)
    task = HandControl(hand, pipeline, target=operator.target, authority=authority, clock=clock.now_ns)
    trace = _Trace(task, math.ceil(settings.seconds * settings.rate_hz) + 2)
    sched.add_task(operator, rate_hz=settings.glove_rate_hz)
    sched.add_task(task)
    sched.add_task(trace)
    if hook is not None:
        sched.add_hook(hook)
    sched.attach_devices([hand])
    wall = time.perf_counter()
    try:
        sched.run(duration_s=settings.seconds)
    finally:
        glove.finalize()
    if authority.failures:
        device, reason, _ = authority.failures[0]
        raise RuntimeError(f"{type(device).__name__} failed during the {mode} grasp: {reason}")
    return trace, sched, time.perf_counter() - wall


def run_hil_trial(settings: Settings, mode: str, port: str) -> TrialResult:
    """One grasp through ``InspireSerialHand(port)`` on the real clock (the emulator must be serving)."""
    from teleimpedance.drivers.inspire import InspireSerialHand
    from teleimpedance.runtime.clock import RealClock

    hand = InspireSerialHand(InspireSerialHand.Settings(port=port, baudrate=settings.baudrate, **HIL_DRIVER_SETTINGS))
    hand.configure()
    try:
        hand.activate()
        loop, sched, wall = _run_loop(settings, hand, mode, RealClock(), torque=False)
        faults = dict(hand.faults)
        faults["states_completed"] = hand.states_completed
    finally:
        hand.finalize()
    return loop.result("hil", mode, sched, wall, faults)


def run_direct_trial(settings: Settings, mode: str, *, torque: bool = True) -> TrialResult:
    """One grasp on the in-process sim hand (``driver = "sim"``) in lockstep on a virtual clock."""
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal.registry import create

    clock = VirtualClock()
    hand = create("hand", "sim", {"object": settings.object}, clock=clock)
    hand.configure()
    try:
        hand.activate()
        loop, sched, wall = _run_loop(settings, hand, mode, clock, torque=torque, hook=hand.world.on_tick)
        faults = dict(hand.faults)
        faults["divergences"] = hand.world.divergences
    finally:
        hand.finalize()
    return loop.result("direct" if torque else "direct_flp", mode, sched, wall, faults)


# ------------------------------------------------------------------------------------------- the experiment
@dataclass
class HilReport:
    settings: Settings
    trials: dict  # (path, mode) -> TrialResult
    wall_s: float = 0.0

    def force(self, path: str, mode: str) -> float:
        return self.trials[(path, mode)].stabilised_force(self.settings.stable_s)

    def ordering_holds(self, path: str) -> bool | None:
        """position > fixed > adaptive on ``path`` (None when not all three modes ran)."""
        if tuple(self.settings.modes) != MODES:
            modes = [m for m in MODES if m in self.settings.modes]
            if len(modes) < 2:
                return None
        else:
            modes = list(MODES)
        f = [self.force(path, m) for m in modes]
        return all(a > b for a, b in itertools.pairwise(f))

    def orderings(self) -> dict[str, bool]:
        modes = " > ".join(m for m in MODES if m in self.settings.modes)
        out = {}
        for path in self.settings.paths:
            held = self.ordering_holds(path)
            if held is not None:
                out[f"{modes} on the {path} path"] = held
        return out

    def to_json(self) -> dict:
        s = self.settings
        paths = {}
        for path in s.paths:
            modes = {}
            for mode in s.modes:
                r = self.trials[(path, mode)]
                modes[mode] = {
                    "stabilised_force_N": self.force(path, mode),
                    "peak_fingertip_force_N": r.peak_force,
                    "F_r": None if math.isnan(r.F_r) else r.F_r,
                    "K_r": None if math.isnan(r.K_r) else r.K_r,
                    "identified_at_s": None if math.isnan(r.identified_at_s) else r.identified_at_s,
                    "state_rate_hz": r.state_rate_hz,
                    "ticks": r.ticks,
                    "overruns": r.overruns,
                    "wall_s": r.wall_s,
                    "faults": {k: int(v) for k, v in r.faults.items()},
                }
            paths[path] = {"label": PATH_LABELS[path], "modes": modes, "ordering_holds": self.ordering_holds(path)}
        return {
            "object": s.object,
            "seconds": s.seconds,
            "stable_s": s.stable_s,
            "seed": s.seed,
            "trial": s.trial,
            "baudrate": s.baudrate,
            "turnaround_s": s.turnaround_s,
            "paths": paths,
            "ordering_agrees": all(self.orderings().values()),
            "wall_s": self.wall_s,
        }


def run_experiment(settings: Settings | None = None, progress=None) -> HilReport:
    """Run every (path, mode) trial; ``progress(done, total, label)`` before each trial."""
    settings = settings or Settings()
    settings.check()
    jobs = [(p, m) for p in settings.paths for m in settings.modes]
    trials = {}
    wall = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="teleimpedance-hil-") as tmp:
        for done, (path, mode) in enumerate(jobs):
            if progress is not None:
                progress(done, len(jobs), f"{path} · {mode}")
            if path == "hil":
                link = Path(tmp) / f"ttyINSPIRE-{mode}"
                with EmulatorProcess(
                    link, sim_object=settings.object, baudrate=settings.baudrate, turnaround_s=settings.turnaround_s
                ).start(settings.emulator_start_timeout_s):
                    trials[(path, mode)] = run_hil_trial(settings, mode, str(link))
            else:
                trials[(path, mode)] = run_direct_trial(settings, mode, torque=path == "direct")
    if progress is not None:
        progress(len(jobs), len(jobs), "done")
    return HilReport(settings, trials, time.perf_counter() - wall)


# ------------------------------------------------------------------------------------------- output
def print_report(report: HilReport, console) -> None:
    from rich.table import Table

    s = report.settings
    table = Table(
        title=f"Stabilised contact force on the {s.object} (N; mean fingertip force over the last "
        f"{s.stable_s:g} s of a {s.seconds:g} s grasp)"
    )
    table.add_column("path")
    for mode in s.modes:
        table.add_column(mode, justify="right")
    table.add_column("ordering", justify="center")
    table.add_column("states/s (min)", justify="right")
    for path in s.paths:
        held = report.ordering_holds(path)
        rate = min(report.trials[(path, m)].state_rate_hz for m in s.modes)
        table.add_row(
            PATH_LABELS[path],
            *(f"{report.force(path, m):.2f}" for m in s.modes),
            "-" if held is None else ("[green]holds[/green]" if held else "[red]fails[/red]"),
            f"{rate:.0f}",
        )
    console.print(table)
    detail = Table(title="Impact peak (largest fingertip force, N) and identification (adaptive grasp)")
    detail.add_column("path")
    for mode in s.modes:
        detail.add_column(f"peak {mode}", justify="right")
    detail.add_column("F_r N / K_r", justify="right")
    for path in s.paths:
        peaks = [f"{report.trials[(path, m)].peak_force:.2f}" for m in s.modes]
        ident = "-"
        if "adaptive" in s.modes:
            r = report.trials[(path, "adaptive")]
            ident = f"{r.F_r:.2f} / {r.K_r:.2f}"
        detail.add_row(path, *peaks, ident)
    console.print(detail)
    hil = [report.trials[("hil", m)] for m in s.modes]
    faults: dict = {}
    for r in hil:
        for k, v in r.faults.items():
            if k != "states_completed":
                faults[k] = faults.get(k, 0) + int(v)
    console.print(
        f"HIL: {sum(r.overruns for r in hil)} loop overruns in {sum(r.ticks for r in hil)} ticks; "
        f"driver faults: {faults or 'none'}"
    )
    for claim, ok in report.orderings().items():
        console.print(f"{'[green]holds[/green]' if ok else '[red]fails[/red]'}: {claim}")
    console.print(f"{len(report.trials)} grasps in {report.wall_s:.1f} s wall")


def write_plots(report: HilReport, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out_dir.mkdir(parents=True, exist_ok=True)
    s = report.settings
    paths = []
    fig, axes = plt.subplots(1, len(s.modes), figsize=(5 * len(s.modes), 3.8), sharey=True, squeeze=False)
    styles = {"hil": ("C3", "-"), "direct": ("C0", "-"), "direct_flp": ("C0", "--")}
    for ax, mode in zip(axes[0], s.modes, strict=True):
        for path in s.paths:
            r = report.trials[(path, mode)]
            color, ls = styles[path]
            ax.plot(
                r.t,
                r.force.mean(axis=1),
                color=color,
                ls=ls,
                lw=1.2,
                label=f"{path}: {r.stabilised_force(s.stable_s):.2f} N",
            )
        ax.axvspan(s.seconds - s.stable_s, s.seconds, color="0.9", zorder=0)
        ax.set_title(mode)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8, loc="upper left")
    axes[0][0].set_ylabel("mean fingertip force (N)")
    fig.suptitle(f"{s.object}: HIL (Inspire serial driver + emulator) vs direct sim hand; grey = stabilised window")
    fig.tight_layout()
    p = out_dir / "hil_forces.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    modes = list(s.modes)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    width = 0.8 / len(s.paths)
    for k, path in enumerate(s.paths):
        ax.bar(
            np.arange(len(modes)) + (k - (len(s.paths) - 1) / 2) * width,
            [report.force(path, m) for m in modes],
            width,
            label=path,
            color=styles[path][0],
            alpha=1.0 if styles[path][1] == "-" else 0.5,
        )
    ax.set_xticks(np.arange(len(modes)), modes)
    ax.set_ylabel("stabilised contact force (N)")
    ax.set_title(f"{s.object}: stabilised force per mode and path")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out_dir / "hil_stabilised.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


# ------------------------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    d = Settings()
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the results as JSON here")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into this folder")
    p.add_argument(
        "--seconds",
        type=float,
        default=d.seconds,
        metavar="S",
        help=f"seconds per grasp (default {d.seconds:g}; the last {d.stable_s:g} s is the stabilised "
        "window); the HIL path runs in real time",
    )
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="control modes to run")
    p.add_argument("--seed", type=int, default=d.seed, help="operator seed")
    p.add_argument("--trial", type=int, default=d.trial, help="operator variability draw")
    p.add_argument(
        "--turnaround",
        type=float,
        default=d.turnaround_s,
        metavar="S",
        help="extra reply delay of the emulated hand in s (default 0; the real RH56 ~0.004)",
    )
    p.add_argument(
        "--no-direct-flp", action="store_true", help="skip the direct sim hand in force-limited position mode"
    )


def settings_from_args(args) -> Settings:
    return Settings(
        seconds=args.seconds,
        modes=tuple(m for m in MODES if m in args.modes),
        seed=args.seed,
        trial=args.trial,
        turnaround_s=args.turnaround,
        direct_flp=not args.no_direct_flp,
    )


def run(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from teleimpedance.runtime.apps.experiments.cli import checked_settings

    console, settings = checked_settings(args, settings_from_args, "hil")
    if settings is None:
        return 2  # bad usage
    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("grasps"),
        TimeElapsedColumn(),
    )
    try:
        with Progress(*columns, console=console, transient=True) as bar:
            job = bar.add_task("hardware in the loop", total=None)

            def progress(done: int, total: int, label: str) -> None:
                bar.update(job, completed=done, total=total, description=label)

            report = run_experiment(settings, progress)
    except RuntimeError as exc:
        console.print(f"[red]teleimpedance experiment hil: {exc}[/red]")
        return 1
    out = Console()
    print_report(report, out)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report.to_json(), indent=2) + "\n")
        out.print(f"results: {args.json}")
    if args.plots is not None:
        for path in write_plots(report, args.plots):
            out.print(f"plot: {path}")
    return 0 if all(report.orderings().values()) else 1
