"""``teleimpedance experiment skill``: learning from demonstration end to end (Luo 2019 §3.2-4, Table 1).

In lockstep simulation on a virtual clock, the three steps of the user's workflow (docs/learning.md):

1. **Demonstrate.** A scripted operator teleoperates the arm ``demos`` times (default 3) through the arm mode's
   own task objects (``LuoStiffnessTask`` → ``TeleimpedanceMaster`` → ``ArmFollower`` on a ``SimArm``): each
   demo is one sweep trial (``SweepPath``, seed + k: its own timing, ±10 %) after a pre-roll at rest, with a
   task-correlated co-contraction built from the sweep's schedule (``push_level`` while the brush pushes along
   the table, ``move_level`` otherwise) that starts from a per-demo level (so ā(0) differs per demo as in the
   paper's Fig. 8d: 0.406, 0.134, 0.011). The slave's position and ā are written at 200 Hz into one MCAP file
   per demo exactly as ``teleimpedance record`` writes them, and the sweep is marked as the demo's span.
2. **Learn.** The same loader and learner ``teleimpedance learn skill`` uses: DTW to the medoid, LWR of
   ``[P, ā]`` on the aligned time base (bandwidth by leave-one-demo-out CV), saved to ``skill.npz`` and loaded
   back; the same with linear time normalisation for comparison, and with the paper's ϑ = 2 as an ablation.
3. **Replay.** The master daemon's skill-mode composition (``TeleimpedanceMaster`` with the operator resting,
   ``SkillPlayer``, ``Takeover``) drives a fresh arm through ``ArmFollower``; the executed position is compared
   with the learned one.

Report (JSON, docs/learning.md): ``table1`` (x, y, z: mean |x_exec − P̂| over the replay; stiffness: mean
|ā̂ − mean_d ā_d| over the aligned time base) beside ``paper_table1``; ``alignment.{dtw, linear}`` (the same four
keys: mean over demos and time of |model − demo| on each alignment's time base); ``start_activation``.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

HELP = "learning from demonstration: demonstrate, DTW + LWR, replay the skill (Luo 2019 Table 1)"
DESCRIPTION = (
    "Lockstep simulation of the whole learning-from-demonstration workflow: a scripted operator teleoperates "
    "the sweep task several times (each demo with its own timing and EMG level), each demo is written as an "
    "MCAP recording, the demos are aligned by DTW and the trajectory and stiffness learned by LWR, and the "
    "learned skill is replayed on the simulated arm by the master's skill task. Prints the paper's Table 1 "
    "beside ours and the comparison with linear time normalisation."
)
EXAMPLES = [
    "teleimpedance experiment skill --json skill.json --plots plots/",
    "teleimpedance experiment skill --demos 5 --keep DIR   # keep the demo MCAPs and skill.npz in DIR",
    "teleimpedance experiment skill --bandwidth 2.0        # the paper's ϑ instead of cross-validation",
]

#: Demonstrations (--demos): each is a simulated teleoperated sweep (~15 s of simulated time, about as long in CPU),
#: and DTW picks the medoid among every pair of them.
MAX_DEMOS = 50
PAPER_TABLE1 = {"x_m": 0.0130, "y_m": 0.0018, "z_m": 0.0346, "stiffness": 0.0124}
PAPER_START_ACTIVATION = 0.1502
PAPER_START_LEVELS = (0.406, 0.134, 0.011)  # ā(0) of the paper's three demos (Fig. 8d)


@dataclass
class Settings:
    demos: int = 3
    seed: int = 0
    variability: float = 0.1
    start_a: tuple[float, ...] = PAPER_START_LEVELS  # ā at each demo's start (repeated for more demos)
    push_level: float = 0.6  # co-contraction (fraction of MVC) while the brush pushes along the table
    move_level: float = 0.2  # otherwise
    preroll_s: float = 1.5  # at rest at home before the sweep (the EMG filter settles at the start level)
    post_s: float = 0.5  # after the sweep, still recorded (outside the span)
    bandwidth: float | None = None  # ϑ, s²; None = leave-one-demo-out cross-validation
    model: str = "lwr"
    beta: float = -1.0
    rest_s: float = 3.0
    mvc_s: float = 3.0
    rate_hz: float = 1000.0
    command_hz: float = 200.0
    keep: str | None = None  # folder for the demo MCAPs and skill.npz (default: a temporary one)

    def check(self) -> None:
        from teleimpedance.runtime.apps.usage import MAX_BANDWIDTH_S2, check_count, check_number, check_output_dir

        check_count("--demos", self.demos, 2, MAX_DEMOS)  # >= 2: DTW aligns demos to one another
        if not (0 <= self.move_level <= 1 and 0 <= self.push_level <= 1):
            raise ValueError("--push-level and --move-level are fractions of MVC in [0, 1]")
        if not all(0.0 <= a <= 1.0 for a in self.start_a) or not self.start_a:
            raise ValueError("start levels ā(0) must lie in [0, 1]")
        if self.bandwidth is not None:
            check_number("--bandwidth", self.bandwidth, 0, MAX_BANDWIDTH_S2, low_open=True, unit="s²")
        if self.keep is not None:
            check_output_dir("--keep", self.keep)
        if self.model not in ("lwr", "elm"):
            raise ValueError("--model is lwr or elm")
        if self.preroll_s < 1.0:
            raise ValueError("the pre-roll needs at least 1 s for the EMG filter to settle")


# ---------------------------------------------------------------------------------------------- the operator
def _activation_for(params, a_target: float, seed: int, settle_s: float) -> float:
    """The constant co-contraction (fraction of MVC) at which this demo's armband (its own noise, ``seed``) gives
    a mean ā of ``a_target`` over the last 0.25 s of ``settle_s`` through the Luo pipeline: bisection on the
    pipeline itself, so the noise floor and the calibration's bias are included (the noise-free inverse of
    eqs. 4-5 would leave ā(0) about 0.05-0.08 high at the low levels)."""
    import numpy as np

    from teleimpedance.hal_sim.activation import constant
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal import create
    from teleimpedance.tasks.emg_luo import LuoPipeline

    def mean_a(level: float) -> float:
        clock = VirtualClock()
        emg = create(
            "emg",
            "sim",
            {"variant": "myo", "seed": seed},
            clock=clock,
            activation=constant("co-contraction", level, 60.0),
        )
        emg.configure()
        emg.activate()
        clock.advance(round(settle_s * 1e9))
        block = emg.read()
        emg.finalize()
        a = LuoPipeline(params).push_block(block.samples)
        return float(np.mean(a[-50:]))

    lo, hi = 0.0, 1.0
    if mean_a(lo) >= a_target:
        return lo
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        if mean_a(mid) < a_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _profile(sweep, settings: Settings, start_level: float):
    """The operator's co-contraction over the demo: the start level in the pre-roll, then the sweep's schedule."""
    from teleimpedance.hal_sim.activation import ActivationProfile, Segment

    segs = [Segment(settings.preroll_s, "co-contraction", start_level, 0.0)]
    for k, s in enumerate(sweep.segments):
        d = s.t1 - s.t0
        pushing = k in _push_segments(sweep)
        level = settings.push_level if pushing else settings.move_level
        ramp = d if k == 0 else min(0.2, d)  # the start level fades over the first reach
        segs.append(Segment(d, "co-contraction", level, ramp))
    segs.append(Segment(settings.post_s + 1.0, "co-contraction", settings.move_level, 0.2))
    return ActivationProfile(segs)


def _push_segments(sweep) -> set[int]:
    """Indices of the sweep's strokes (the brush moving along the table: both ends at table height)."""
    y_table = sweep.Y_TABLE * 1e-3
    return {k for k, s in enumerate(sweep.segments) if abs(s.p0[1] - y_table) < 0.02 and abs(s.p1[1] - y_table) < 0.02}


# ---------------------------------------------------------------------------------------------- 1. demonstrate
def _calibrate(settings: Settings, clock):
    from teleimpedance.hal_sim.activation import calibration
    from teleimpedance.runtime.hal import create
    from teleimpedance.tasks.emg_calibration import record_calibration
    from teleimpedance.tasks.emg_luo import LuoParams, calibrate

    sensor = create(
        "emg",
        "sim",
        {"variant": "myo", "seed": settings.seed},
        clock=clock,
        activation=calibration(settings.rest_s, settings.mvc_s, 1.0),
    )
    sensor.configure()
    rec = record_calibration(sensor, clock, rest_s=settings.rest_s, prepare_s=1.0, mvc_s=settings.mvc_s)
    sensor.finalize()
    base = LuoParams(beta=settings.beta)
    return calibrate(rec.rest.samples, rec.mvc.samples, base).apply(base)


def demonstrate(settings: Settings, params, k: int, out: Path, progress=None) -> tuple[Path, float, float, dict]:
    """Teleoperate demo ``k`` in lockstep; write its MCAP; ``(path, span start, span end, summary)``."""
    import numpy as np

    from teleimpedance.hal_sim.stylus import DelayedPath, SweepPath
    from teleimpedance.runtime.apps.demos import write_skill_demo_mcap
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal import create
    from teleimpedance.runtime.ports import FixedAuthority, Port
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.tasks.arm_follower import ArmFollower
    from teleimpedance.tasks.emg_luo import LuoStiffnessTask
    from teleimpedance.tasks.workspace_mapping import StiffnessMap, TeleimpedanceMaster, WorkspaceMap

    clock = VirtualClock()
    sweep = SweepPath(settings.seed + k, settings.variability)
    start_a = settings.start_a[k % len(settings.start_a)]
    profile = _profile(sweep, settings, _activation_for(params, start_a, settings.seed + 1000 + k, settings.preroll_s))
    total_s = settings.preroll_s + sweep.duration + settings.post_s
    emg = create("emg", "sim", {"variant": "myo", "seed": settings.seed + 1000 + k}, clock=clock, activation=profile)
    stylus = create("stylus", "sim", clock=clock, trajectory=DelayedPath(sweep, settings.preroll_s))
    arm = create("arm", "sim", clock=clock)
    devices = (emg, stylus, arm)
    for dev in devices:
        dev.configure()
    stylus.activate()
    arm.activate()
    home = arm.read()
    luo = LuoStiffnessTask(emg, params)
    arm_state: Port = Port("arm_state")
    master = TeleimpedanceMaster(
        stylus,
        activation=luo.activation,
        arm_state=arm_state,
        workspace=WorkspaceMap(offset=tuple(home.position.round(6))),
        stiffness=StiffnessMap(a_min=params.a_min, a_max=params.a_max),
        arm_home_rotation=home.rotation,
    )
    follower = ArmFollower(arm, command=master.command, authority=FixedAuthority(), state=arm_state, clock=clock.now_ns)
    n = math.ceil(total_s * settings.command_hz) + 2
    rec = {"t": np.zeros(n, dtype=np.int64), "p": np.zeros((n, 3)), "a": np.zeros(n), "k": np.zeros((n, 6))}
    idx = {"i": 0}

    def record(now_ns: int, period_s: float) -> None:
        i = idx["i"]
        cmd = follower.sent.value
        if i >= n or cmd is None:
            return
        rec["t"][i] = now_ns
        rec["p"][i] = follower.state.value.position
        rec["a"][i] = master.a
        rec["k"][i] = cmd.stiffness
        idx["i"] = i + 1

    sched = Scheduler(settings.rate_hz, clock, name=f"demo{k}")
    sched.add_task(luo, rate_hz=settings.command_hz)
    sched.add_task(master, rate_hz=settings.command_hz)
    sched.add_task(follower)
    sched.add_task(record, rate_hz=settings.command_hz, name="record")
    sched.attach_devices(devices)
    if progress is not None:
        sched.add_hook(lambda now: progress(now / 1e9) if now % 100_000_000 == 0 else None)
    try:
        sched.run(duration_s=total_s)
    finally:
        for dev in devices:
            dev.finalize()
    used = idx["i"]
    path = write_skill_demo_mcap(
        out / f"demo{k}.mcap", rec["t"][:used], rec["p"][:used], rec["a"][:used], rec["k"][:used]
    )
    first = rec["t"][0] / 1e9
    span = (settings.preroll_s - first, settings.preroll_s - first + sweep.duration)
    summary = {
        "sweep_s": sweep.duration,
        "start_a_target": start_a,
        "saturated_steps": int(arm.saturated_steps),
        "faults": dict(arm.faults),
    }
    return path, span[0], span[1], summary


# ---------------------------------------------------------------------------------------------- 3. replay
def replay(skill, params, settings: Settings, progress=None) -> dict:
    """Play ``skill`` with the master's skill-mode tasks on a fresh arm; traces of the executed motion."""
    import numpy as np

    from teleimpedance.hal_sim.activation import rest
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal import create
    from teleimpedance.runtime.ports import FixedAuthority, Port
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.tasks.arm_follower import ArmFollower
    from teleimpedance.tasks.emg_luo import LuoStiffnessTask
    from teleimpedance.tasks.skill_player import SkillPlayer
    from teleimpedance.tasks.takeover import Takeover
    from teleimpedance.tasks.workspace_mapping import StiffnessMap, TeleimpedanceMaster, WorkspaceMap

    clock = VirtualClock()
    emg = create("emg", "sim", {"variant": "myo", "seed": settings.seed + 2000}, clock=clock, activation=rest(60.0))
    stylus = create("stylus", "sim", {"path": "hold"}, clock=clock)  # the operator rests: no button
    arm = create("arm", "sim", clock=clock)
    devices = (emg, stylus, arm)
    for dev in devices:
        dev.configure()
    stylus.activate()
    arm.activate()
    home = arm.read()
    stiffness = StiffnessMap(a_min=params.a_min, a_max=params.a_max)
    luo = LuoStiffnessTask(emg, params)
    arm_state: Port = Port("arm_state")
    master = TeleimpedanceMaster(
        stylus,
        activation=luo.activation,
        arm_state=arm_state,
        workspace=WorkspaceMap(offset=tuple(home.position.round(6))),
        stiffness=stiffness,
    )
    hold: Port[bool] = Port("skill_hold", False)
    player = SkillPlayer(skill, stiffness=stiffness, hold=hold)
    takeover = Takeover(
        skill=player.command,
        skill_activation=player.activation,
        operator=master.command,
        operator_activation=luo.activation,
        stylus=master.stylus_state,
        hold=hold,
        arm_state=arm_state,
        stiffness=stiffness,
    )
    follower = ArmFollower(
        arm, command=takeover.command, authority=FixedAuthority(), state=arm_state, clock=clock.now_ns
    )
    total_s = skill.duration + 1.0
    n = math.ceil(total_s * settings.command_hz) + 2
    rec = {k: np.zeros(n) for k in ("t", "tau", "a")}
    rec.update({k: np.zeros((n, 3)) for k in ("position", "target")})
    idx = {"i": 0}

    def record(now_ns: int, period_s: float) -> None:
        i = idx["i"]
        cmd = takeover.command.value
        st = follower.state.value
        if i >= n or cmd is None or st is None:
            return
        rec["t"][i], rec["tau"][i], rec["a"][i] = now_ns / 1e9, player.tau, takeover.a
        rec["position"][i], rec["target"][i] = st.position, cmd.position
        idx["i"] = i + 1

    sched = Scheduler(settings.rate_hz, clock, name="replay")
    sched.add_task(luo, rate_hz=settings.command_hz)
    sched.add_task(master, rate_hz=settings.command_hz)
    sched.add_task(player, rate_hz=settings.command_hz)
    sched.add_task(takeover, rate_hz=settings.command_hz)
    sched.add_task(follower)
    sched.add_task(record, rate_hz=settings.command_hz, name="record")
    sched.attach_devices(devices)
    if progress is not None:
        sched.add_hook(lambda now: progress(now / 1e9) if now % 100_000_000 == 0 else None)
    try:
        sched.run(duration_s=total_s)
    finally:
        for dev in devices:
            dev.finalize()
    used = idx["i"]
    traces = {k: v[:used] for k, v in rec.items()}
    traces["switches"] = takeover.switches
    traces["saturated_steps"] = int(arm.saturated_steps)
    return traces


def execution_errors(traces: dict, duration: float) -> dict[str, float]:
    """Mean |x_exec − P̂(τ)| per axis while the skill plays (τ in (0, duration))."""
    import numpy as np

    playing = (traces["tau"] > 0) & (traces["tau"] < duration)
    err = np.abs(traces["position"][playing] - traces["target"][playing]).mean(axis=0)
    return {"x_m": float(err[0]), "y_m": float(err[1]), "z_m": float(err[2])}


# ---------------------------------------------------------------------------------------------- the run
def run_experiment(settings: Settings | None = None, progress=None) -> tuple[dict, dict]:
    """The whole experiment; ``(report, artefacts)`` (artefacts: fits, demos, replay traces, for the plots)."""
    import numpy as np

    from teleimpedance.runtime.apps.demos import DEFAULT_RATE_HZ, DemoSource, load_skill_demo
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.tasks.skill import PAPER_BANDWIDTH, Skill, learn_skill

    settings = settings if settings is not None else Settings()
    settings.check()
    wall = time.perf_counter()
    params = _calibrate(settings, VirtualClock())
    tmp = None
    if settings.keep:
        out = Path(settings.keep)
        out.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="skill-exp-")
        out = Path(tmp.name)
    try:
        sources, summaries = [], []
        for k in range(settings.demos):
            path, lo, hi, summary = demonstrate(
                settings, params, k, out, None if progress is None else lambda s, k=k: progress(f"demo {k + 1}", s)
            )
            sources.append(DemoSource(path, lo, hi))
            summaries.append(summary)
        demos = [load_skill_demo(s) for s in sources]
        dt = 1.0 / DEFAULT_RATE_HZ  # the grid the loader resampled to (as teleimpedance learn skill uses it)
        rows = [d.rows for d in demos]
        fit = learn_skill(rows, dt, model=settings.model, bandwidth=settings.bandwidth)
        fit.skill.metadata["inputs"] = [s.label for s in sources]
        skill_path = fit.skill.save(out / "skill.npz")
        skill = Skill.load(skill_path)
        linear = learn_skill(rows, dt, model=settings.model, alignment="linear", bandwidth=fit.bandwidth)
        paper = learn_skill(rows, dt, model="lwr", bandwidth=PAPER_BANDWIDTH) if settings.model == "lwr" else None
        traces = replay(skill, params, settings, None if progress is None else lambda s: progress("replay", s))
    finally:
        if tmp is not None:
            tmp.cleanup()
    wall = time.perf_counter() - wall
    execution = execution_errors(traces, skill.duration)
    errors = fit.errors()
    table1 = {**execution, "stiffness": errors["mean"]["a"]}

    def four(f) -> dict[str, float]:
        e = f.errors()["fit"]
        return {"x_m": e["x_m"], "y_m": e["y_m"], "z_m": e["z_m"], "stiffness": e["a"]}

    alignment = {"dtw": four(fit), "linear": four(linear)}
    scale = np.concatenate(rows).std(axis=0)

    def normalised(f) -> float:
        e = f.errors()["fit"]
        return float(np.mean([e[n] / s for n, s in zip(("x_m", "y_m", "z_m", "a"), scale, strict=True)]))

    learned_start = float(skill.sample(0.0)[3])
    report = {
        "experiment": "skill",
        "settings": asdict(settings),
        "table1": table1,
        "paper_table1": dict(PAPER_TABLE1),
        "alignment": alignment,
        "alignment_normalised_error": {"dtw": normalised(fit), "linear": normalised(linear)},
        "start_activation": {
            "learned": learned_start,
            "paper": PAPER_START_ACTIVATION,
            "demos": [float(d.rows[0, 3]) for d in demos],
        },
        "model": {
            "kind": settings.model,
            "bandwidth_s2": fit.bandwidth,
            "bandwidth_cv": fit.cv,
            "reference_demo": fit.reference,
            "duration_s": skill.duration,
            "errors": errors,
        },
        "paper_bandwidth": None
        if paper is None
        else {"bandwidth_s2": PAPER_BANDWIDTH, "errors": paper.errors(), "alignment": four(paper)},
        "demos": [
            {"source": d.source, "samples": int(d.rows.shape[0]), "duration_s": float(d.t[-1]), **s}
            for d, s in zip(demos, summaries, strict=True)
        ],
        "replay": {
            "samples": len(traces["t"]),
            "switches": traces["switches"],
            "saturated_steps": traces["saturated_steps"],
        },
        "claims": {
            "axes_within_0_035_m": all(table1[a] <= 0.035 for a in ("x_m", "y_m", "z_m")),
            "x_z_within_3x_paper": all(table1[a] <= 3 * PAPER_TABLE1[a] for a in ("x_m", "z_m")),
            "stiffness_within_0_037": table1["stiffness"] <= 0.037,
            "start_activation_in_0_05_0_25": 0.05 <= learned_start <= 0.25,
            "dtw_better_than_linear": normalised(fit) < normalised(linear),
        },
        "timing": {"wall_s": wall},
    }
    artefacts = {"fit": fit, "linear": linear, "demos": demos, "traces": traces, "skill": skill}
    return report, artefacts


# ---------------------------------------------------------------------------------------------- plots
def write_plots(report: dict, artefacts: dict, out_dir: Path) -> list[Path]:
    """demos_raw.png, demos_aligned.png (Fig. 8), learned.png (Fig. 9), replay.png, bandwidth_cv.png."""
    from teleimpedance.runtime.apps.learning import replay_plot, skill_plots

    paths = skill_plots(artefacts["fit"], artefacts["demos"], out_dir, linear=artefacts["linear"])
    paths.append(replay_plot(artefacts["traces"], artefacts["skill"], report["table1"], out_dir))
    return paths


# ---------------------------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    from teleimpedance.runtime.apps.usage import MAX_BANDWIDTH_S2

    d = Settings()
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON here")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into this folder")
    p.add_argument(
        "--demos", type=int, default=d.demos, help=f"number of demonstrations, 2..{MAX_DEMOS} (default {d.demos})"
    )
    p.add_argument("--seed", type=int, default=d.seed, help="operator seed: sweep timing and EMG noise")
    p.add_argument(
        "--bandwidth",
        type=float,
        default=None,
        metavar="S2",
        help=f"LWR ϑ in s², > 0 and <= {MAX_BANDWIDTH_S2:g} (default: by CV)",
    )
    p.add_argument("--model", choices=("lwr", "elm"), default=d.model, help="the learner (default lwr)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the demo MCAPs and skill.npz in this folder")


def settings_from_args(args) -> Settings:
    return Settings(demos=args.demos, seed=args.seed, bandwidth=args.bandwidth, model=args.model, keep=args.keep)


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from teleimpedance.runtime.apps.experiments.cli import checked_settings

    console, settings = checked_settings(args, settings_from_args, "skill")
    if settings is None:
        return 2
    with console.status("demonstrating") as status:

        def progress(stage: str, sim_s: float) -> None:
            status.update(f"{stage}: {sim_s:.1f} s simulated")

        report, artefacts = run_experiment(settings, progress)
    out = Console()
    table = Table(title="Luo 2019 Table 1: average error of robot execution (paper / ours)")
    for col in ("", "x (m)", "y (m)", "z (m)", "stiffness"):
        table.add_column(col, justify="right")
    keys = ("x_m", "y_m", "z_m", "stiffness")
    table.add_row("paper", *(f"{report['paper_table1'][k]:.4f}" for k in keys))
    table.add_row("ours (DTW + LWR)", *(f"{report['table1'][k]:.4f}" for k in keys))
    for name in ("dtw", "linear"):
        table.add_row(f"model vs demos, {name}", *(f"{report['alignment'][name][k]:.4f}" for k in keys))
    out.print(table)
    s = report["start_activation"]
    out.print(
        f"learned start ā {s['learned']:.4f} (paper {s['paper']}; demos "
        + ", ".join(f"{a:.3f}" for a in s["demos"])
        + f"); ϑ = {report['model']['bandwidth_s2']} s²; claims: "
        + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in report["claims"].items())
        + f"; {report['timing']['wall_s']:.1f} s wall"
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        out.print(f"report: {args.json}")
    if args.plots is not None:
        for path in write_plots(report, artefacts, args.plots):
            out.print(f"plot: {path}")
    return 0 if all(report["claims"].values()) else 1
