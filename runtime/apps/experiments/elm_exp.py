"""``teleimpedance experiment elm``: the Kinect paper's ELM node search on joint-space push-down demonstrations.

The Kinect paper (§6.2-6.3) teleoperates a Baxter to push a workpiece down "more than 20" times, records the joint
angles S0, S1, E1, aligns them with DTW, learns the motion as ``ṡ = f(s)`` with an ELM for L = 1…100 hidden nodes
(best: 12) and reproduces it by integrating the learned system (Fig. 14: S0 down to about −0.4 rad, S1 up to
about 0.55 rad).

Here, in lockstep on a virtual clock: the simulated arm (``arm6.xml``; s = base yaw j1 ≈ S0, shoulder pitch
j2 ≈ S1, elbow pitch j3 ≈ E1) is driven ``demos`` times (default 20) through its HAL ``Arm`` contract along a
scripted push-down motion in joint space (the Cartesian impedance target is the forward kinematics of the
joint path, tool kept vertical; every joint a minimum-jerk move with its own start and end within the motion,
per demo a different duration, amplitude and joint timing), and the arm's own joint readout
(``ArmState.joints``) is recorded at ``record_hz``. Each demo is written as a joint-demo file and read back by
the loader ``teleimpedance learn motion`` uses (once operator tracking lands, skeleton-derived angles feed the
same files). Then: DTW to the medoid; for every L in ``hidden`` and every seed: fit, RK4 reproduction from the
mean start over the reference time base, RMS against the DTW mean (:func:`~..learning.node_search`).

JSON (docs/learning.md): ``{"hidden_nodes", "rms_rad" (mean over seeds), "best_hidden_nodes", ...}``.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

HELP = "ELM node search on joint-space push-down demos of the sim arm (Kinect paper §6.3)"
DESCRIPTION = (
    "Records 20 push-down demonstrations of the simulated arm in joint space (base yaw, shoulder pitch, elbow), "
    "aligns them with DTW, learns the motion as a dynamical system ṡ = f(s) with an extreme learning machine for "
    "L = 1…100 hidden nodes and several seeds, reproduces it by integrating the learned system and reports the "
    "reproduction error against L (the paper found 12 nodes best)."
)
EXAMPLES = [
    "teleimpedance experiment elm --json elm.json --plots plots/",
    "teleimpedance experiment elm --hidden 1 2 4 8 12 16 24 32 50 100 --seeds 3   # a quicker search",
    "teleimpedance experiment elm --keep demos/   # keep the joint demos (t, joints .npz) for 'learn motion'",
]

PAPER_BEST_HIDDEN = 12
#: Demonstrations (--demos): each is a simulated push-down (~3.3 s simulated); the ELM fits all their samples.
MAX_DEMOS = 100
JOINTS = ("base_yaw", "shoulder_pitch", "elbow_pitch")  # ≈ Baxter S0, S1, E1
HOME = (0.0, -0.489957, 1.570796, 0.0, 0.489957, 0.0)


@dataclass
class Settings:
    demos: int = 20
    seed: int = 0
    hidden: list[int] = field(default_factory=lambda: list(range(1, 101)))
    seeds: int = 5
    duration_s: float = 3.0  # nominal motion time
    duration_spread: float = 0.15  # per demo × U(1 − v, 1 + v)
    amplitude_spread: float = 0.03  # per demo and joint: end angle offset × (1 + N(0, v))
    settle_s: float = 0.3  # recorded after the motion (the motion comes to rest: ṡ → 0 at its end)
    end: tuple[float, float, float] = (-0.40, 0.55, 1.25)  # j1, j2, j3 at the end of the push, rad
    record_hz: float = 100.0
    command_hz: float = 200.0
    rate_hz: float = 1000.0
    stiffness: float = 1500.0  # N/m (and 30 N·m/rad): the arm follows the joint path closely
    keep: str | None = None

    def check(self) -> None:
        from teleimpedance.runtime.apps.usage import (
            MAX_ELM_SEEDS,
            check_count,
            check_node_counts,
            check_output_dir,
        )

        check_count("--demos", self.demos, 2, MAX_DEMOS)
        check_node_counts("--hidden", self.hidden)
        check_count("--seeds", self.seeds, 1, MAX_ELM_SEEDS)
        if self.keep is not None:
            check_output_dir("--keep", self.keep)
        if not 0 <= self.duration_spread < 0.5 or self.duration_s < 0.5:
            raise ValueError("the motion needs duration_s >= 0.5 s and a spread below 0.5")


# ---------------------------------------------------------------------------------------------- demos
def _min_jerk(tau):
    import numpy as np

    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


class PushDown:
    """One scripted push-down in joint space: each of j1-j3 a minimum-jerk move within its own window of the
    motion; j4 = j6 = 0 and j5 keeps the tool vertical (j5 = π/2 − j2 − j3)."""

    def __init__(self, settings: Settings, k: int) -> None:
        import numpy as np

        rng = np.random.default_rng([settings.seed, k])
        v = settings.duration_spread
        self.duration = settings.duration_s * rng.uniform(1 - v, 1 + v)
        home = np.array(HOME[:3])
        end = np.array(settings.end)
        self.start = home
        self.end = home + (end - home) * (1.0 + rng.normal(0.0, settings.amplitude_spread, 3))
        # windows (fraction of the motion) in which each joint moves: yaw first, then the shoulder pushes down
        nominal = np.array([[0.0, 0.65], [0.2, 1.0], [0.1, 0.85]])
        self.windows = np.clip(nominal + rng.uniform(-0.05, 0.05, (3, 2)), 0.0, 1.0)

    def joints(self, t: float):
        import numpy as np

        f = t / self.duration
        lo, hi = self.windows[:, 0], self.windows[:, 1]
        s = _min_jerk((f - lo) / (hi - lo))
        q3 = self.start + (self.end - self.start) * s
        return np.array([q3[0], q3[1], q3[2], 0.0, math.pi / 2 - q3[1] - q3[2], 0.0])


def record_demo(settings: Settings, k: int, out: Path):
    """Drive the sim arm along demo ``k``'s push-down; write ``(t, joints[:3])``; return the file's path."""
    import mujoco
    import numpy as np

    from teleimpedance.hal_sim.arm import MODEL_PATH
    from teleimpedance.runtime.apps.demos import save_joint_demo
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal import ArmCommand, create
    from teleimpedance.runtime.ports import FixedAuthority, Port
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.tasks.arm_follower import ArmFollower

    motion = PushDown(settings, k)
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    k_cmd = np.array([settings.stiffness] * 3 + [30.0] * 3)

    clock = VirtualClock()
    arm = create("arm", "sim", {"table": False, "workspace": ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))}, clock=clock)
    arm.configure()
    arm.activate()
    command: Port[ArmCommand] = Port("arm_command")
    follower = ArmFollower(arm, command=command, authority=FixedAuthority(), clock=clock.now_ns)
    total = motion.duration + settings.settle_s
    n = math.floor(total * settings.record_hz) + 1
    t_rec, q_rec = np.zeros(n), np.zeros((n, 3))
    idx = {"i": 0}

    def script(now_ns: int, period_s: float) -> None:  # the operator: the joint path as a pose target
        data.qpos[:] = motion.joints(now_ns / 1e9)
        mujoco.mj_kinematics(model, data)
        pose = ArmCommand(data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy(), k_cmd)
        command.write(pose, now_ns)

    def record(now_ns: int, period_s: float) -> None:
        i = idx["i"]
        st = follower.state.value
        if i < n and st is not None:
            t_rec[i], q_rec[i] = now_ns / 1e9, st.joints[:3]
            idx["i"] = i + 1

    sched = Scheduler(settings.rate_hz, clock, name=f"pushdown{k}")
    sched.add_task(script, rate_hz=settings.command_hz, name="script")
    sched.add_task(follower)
    sched.add_task(record, rate_hz=settings.record_hz, name="record")
    sched.attach_devices([arm])
    try:
        sched.run(duration_s=total)
    finally:
        arm.finalize()
    used = idx["i"]
    return save_joint_demo(out / f"pushdown{k:02d}.npz", t_rec[:used], q_rec[:used], JOINTS)


# ---------------------------------------------------------------------------------------------- the run
def run_experiment(settings: Settings | None = None, progress=None) -> tuple[dict, dict]:
    import numpy as np

    from teleimpedance.runtime.apps.demos import load_joint_demos
    from teleimpedance.runtime.apps.learning import node_search
    from teleimpedance.tasks.dtw import align
    from teleimpedance.tasks.motion_ds import fit_motion

    settings = settings if settings is not None else Settings()
    settings.check()
    wall = time.perf_counter()
    tmp = None
    if settings.keep:
        out = Path(settings.keep)
        out.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="elm-exp-")
        out = Path(tmp.name)
    try:
        paths = []
        for k in range(settings.demos):
            paths.append(record_demo(settings, k, out))
            if progress is not None:
                progress("demos", k + 1, settings.demos)
        demos = load_joint_demos([str(p) for p in paths])
    finally:
        if tmp is not None:
            tmp.cleanup()
    sim_wall = time.perf_counter() - wall
    warped = align([d.rows for d in demos])
    ref = demos[warped.reference]
    times = ref.t
    search = node_search(
        times,
        warped.aligned,
        settings.hidden,
        list(range(settings.seeds)),
        None if progress is None else lambda i, n: progress("node search", i, n),
    )
    best = fit_motion(times, warped.aligned, search["best_hidden_nodes"], seed=0)
    mean = warped.aligned.mean(axis=0)
    rms = np.array(search["rms_rad"])
    last = search["hidden_nodes"].index(max(search["hidden_nodes"]))
    report = {
        "experiment": "elm",
        "settings": asdict(settings),
        "hidden_nodes": search["hidden_nodes"],
        "rms_rad": [m if math.isfinite(m) else None for m in search["rms_rad"]],
        "best_hidden_nodes": search["best_hidden_nodes"],
        "best_rms_rad": search["best_rms_rad"],
        "paper_best_hidden_nodes": PAPER_BEST_HIDDEN,
        "diverged": search["diverged"],
        "rms_rad_by_seed": [[v if math.isfinite(v) else None for v in row] for row in search["rms_rad_by_seed"]],
        "joints": list(JOINTS),
        "demos": {
            "count": len(demos),
            "samples": [int(d.rows.shape[0]) for d in demos],
            "reference": warped.reference,
            "reference_samples": int(ref.rows.shape[0]),
            "dt_s": ref.dt,
        },
        "extremes": {
            "demo_mean_j1_min_rad": float(mean[:, 0].min()),
            "demo_mean_j2_max_rad": float(mean[:, 1].max()),
            "reproduction_j1_min_rad": float(np.nanmin(best.reproduction[:, 0])),
            "reproduction_j2_max_rad": float(np.nanmax(best.reproduction[:, 1])),
        },
        "claims": {
            "best_in_5_30": 5 <= search["best_hidden_nodes"] <= 30,
            "best_rms_within_0_05_rad": search["best_rms_rad"] <= 0.05,
            "largest_L_worse_than_best": bool(rms[last] > search["best_rms_rad"]),
        },
        "timing": {"demos_wall_s": sim_wall, "wall_s": time.perf_counter() - wall},
    }
    ex = report["extremes"]
    report["claims"]["extremes_within_0_05_rad"] = bool(
        abs(ex["reproduction_j1_min_rad"] - ex["demo_mean_j1_min_rad"]) <= 0.05
        and abs(ex["reproduction_j2_max_rad"] - ex["demo_mean_j2_max_rad"]) <= 0.05
    )
    artefacts = {"demos": demos, "times": times, "aligned": warped.aligned, "best": best, "search": search}
    return report, artefacts


def write_plots(report: dict, artefacts: dict, out_dir: Path) -> list[Path]:
    from teleimpedance.runtime.apps.learning import motion_plots

    return motion_plots(
        artefacts["search"],
        artefacts["times"],
        artefacts["aligned"],
        artefacts["best"],
        JOINTS,
        out_dir,
        artefacts["demos"],
    )


# ---------------------------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    from teleimpedance.runtime.apps.usage import MAX_ELM_SEEDS, MAX_HIDDEN_NODES

    d = Settings()
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON here")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into this folder")
    p.add_argument(
        "--demos", type=int, default=d.demos, help=f"push-down demonstrations, 2..{MAX_DEMOS} (default {d.demos})"
    )
    p.add_argument("--seed", type=int, default=d.seed, help="demo variability seed")
    p.add_argument(
        "--hidden",
        type=int,
        nargs="+",
        default=None,
        metavar="L",
        help=f"node counts, each 1..{MAX_HIDDEN_NODES} (default 1..100)",
    )
    p.add_argument(
        "--seeds", type=int, default=d.seeds, help=f"ELM seeds per node count, 1..{MAX_ELM_SEEDS} (default {d.seeds})"
    )
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the joint demos (.npz) in this folder")


def settings_from_args(args) -> Settings:
    s = Settings(demos=args.demos, seed=args.seed, seeds=args.seeds, keep=args.keep)
    if args.hidden:
        s.hidden = sorted(set(args.hidden))
    return s


def run(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from teleimpedance.runtime.apps.experiments.cli import checked_settings

    console, settings = checked_settings(args, settings_from_args, "elm")
    if settings is None:
        return 2
    with Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), console=console, transient=True
    ) as bar:
        jobs: dict[str, int] = {}

        def progress(stage: str, i: int, n: int) -> None:
            if stage not in jobs:
                jobs[stage] = bar.add_task(stage, total=n)
            bar.update(jobs[stage], completed=i)

        report, artefacts = run_experiment(settings, progress)
    out = Console()
    rms = dict(zip(report["hidden_nodes"], report["rms_rad"], strict=True))
    shown = [L for L in (1, 2, 5, 8, 12, 16, 20, 30, 50, 75, 100) if L in rms]
    out.print("L:    " + " ".join(f"{L:>7d}" for L in shown))
    out.print("RMS:  " + " ".join(f"{rms[L]:7.4f}" if rms[L] is not None else "   diverged" for L in shown))
    out.print(
        f"best L = {report['best_hidden_nodes']} (paper {PAPER_BEST_HIDDEN}), RMS {report['best_rms_rad']:.4f} rad; "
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
