"""``teleimpedance experiment teleimpedance``: EMG tele-impedance of the simulated arm (Luo et al. 2019 setup).

The simulated operator holds the Touch X-like stylus and wears the MYO-like armband. In lockstep on a
virtual clock, at 1 kHz:

1. Calibration (before the loop): the operator rests, then contracts maximally; the Luo pipeline's
   ``u_scale``, ``rho_min``, ``rho_max`` come from those recordings (``tasks.emg_luo.calibrate``).
2. Two phases, low then high co-contraction (``--low``/``--high``, fraction of MVC). In each phase the stylus
   plays one trial of the sweep task (``hal_sim.stylus.SweepPath``: three brush strokes over the table, about
   10 s), then rests at home; ``settle_s`` later a known push (``--push`` N along ``--push-axis`` of the arm's
   base frame) is applied at the end effector for ``push_s``, then removed.
   Per tick: SimEmg (200 Hz) → Luo task (eqs. 1-5) → ā → ``StiffnessMap`` → arm stiffness; stylus pose →
   ``WorkspaceMap`` → arm target; arm wrench → ``ForceFeedback`` → stylus force. The arm runs its Cartesian
   impedance controller every physics step.
3. Report (JSON keys in docs/teleimpedance.md): stiffness tracking, per phase as the mean |ā − ā*| against
   the target ā* (eqs. 4-5 applied to the commanded activation, the ā a noise-free pipeline would give) and
   over both phases as the Pearson correlation of activation and ā (with two levels that mostly measures the
   one step between them); per phase the commanded stiffness, the stiffness measured from the push (force /
   deflection), the deflection, sweep tracking error and contact forces.

This module imports only the standard library at the top (numpy and MuJoCo inside :func:`run_experiment`), so
building the CLI stays fast.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

HELP = "EMG tele-impedance of the simulated arm: sweep at low and high co-contraction, push, report"
DESCRIPTION = (
    "Lockstep simulation of the Luo 2019 tele-impedance setup: a scripted operator sweeps the stylus over the "
    "table twice, first with low then with high forearm co-contraction; the MYO-like EMG goes through the Luo "
    "pipeline to the operator's stiffness, which sets the simulated arm's Cartesian stiffness. After each "
    "sweep a known push is applied to the arm. Reports how well the estimated stiffness tracks the commanded "
    "activation, the arm stiffness achieved, and the deflection under the push for low vs high co-contraction."
)
EXAMPLES = [
    "teleimpedance experiment teleimpedance --json tele.json --plots plots/",
    "teleimpedance experiment teleimpedance --low 0.1 --high 0.9 --push 15 --push-axis -x",
    "teleimpedance experiment teleimpedance --no-sweep --json quick.json",
]

PUSH_AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass
class Settings:
    low: float = 0.15  # co-contraction of the first phase, fraction of MVC
    high: float = 0.70  # co-contraction of the second phase
    sweep: bool = True  # play a sweep trial in each phase (False: hold still, push only; for quick runs)
    push_n: float = 10.0  # N
    push_axis: str = "+y"  # arm base frame
    settle_s: float = 1.0  # rest between the end of the sweep and the push
    push_s: float = 2.0
    release_s: float = 0.5
    measure_s: float = 1.0  # the last part of the push window, averaged for the loaded position (K(t) follows
    # the EMG noise at a few Hz and the arm lags it; 1 s of averaging keeps the measured K within ~2 %)
    baseline_s: float = 0.3  # the last part of the settle window, averaged for the unloaded position
    seed: int = 0
    variability: float = 0.1  # sweep-trial variability (hal_sim.stylus.SweepPath)
    beta: float = -1.0  # Luo eq. 4
    rest_s: float = 3.0  # calibration: rest recording
    mvc_s: float = 3.0  # calibration: maximal contraction recording
    ramp_s: float = 0.5  # activation ramp at the start of each phase
    rate_hz: float = 1000.0
    emg_rate_hz: float = 200.0

    def check(self) -> None:
        if not (0.0 <= self.low <= 1.0 and 0.0 <= self.high <= 1.0):
            raise ValueError("--low and --high are fractions of MVC in [0, 1]")
        if self.push_axis not in PUSH_AXES:
            raise ValueError(f"--push-axis must be one of {', '.join(PUSH_AXES)}")
        if not 0 < self.push_n <= 200:
            raise ValueError("--push must be > 0 and at most 200 N")
        if not 0 < self.push_s <= 600:
            raise ValueError("--push-s must be > 0 and at most 600 s")
        if not 0.0 <= self.variability <= 0.5:
            raise ValueError("--variability must be 0..0.5")
        if not -3.0 <= self.beta <= 0.0:
            raise ValueError("--beta must be -3..0 (Luo 2019 eq. 4)")
        if self.measure_s > self.push_s or self.baseline_s > self.settle_s:
            raise ValueError("measure_s must fit in push_s and baseline_s in settle_s")
        if min(self.rest_s, self.mvc_s) < 1.5:
            raise ValueError("calibration recordings need at least 1.5 s each")


# ---------------------------------------------------------------------------------------------- building
class _PhasedPath:
    """Stylus path of the whole run: in each phase one sweep trial (or nothing), then rest at home."""

    def __init__(self, phase_starts, sweeps, duration):
        import numpy as np

        self._np = np
        self.starts = list(phase_starts)
        self.sweeps = list(sweeps)
        self.duration = duration

    def sample(self, t: float):
        np = self._np
        k = max(0, sum(1 for s in self.starts if s <= t) - 1)
        sweep = self.sweeps[k]
        if sweep is not None:
            return sweep.sample(t - self.starts[k])
        return np.zeros(3), np.zeros(3), np.eye(3), 0


@dataclass(frozen=True)
class _Phase:
    name: str
    level: float
    start_s: float
    sweep_s: float
    push_start_s: float
    push_end_s: float
    end_s: float


def _timeline(settings: Settings, sweeps) -> list[_Phase]:
    phases, t = [], 0.0
    for name, level, sweep in (("low", settings.low, sweeps[0]), ("high", settings.high, sweeps[1])):
        sweep_s = sweep.duration if sweep is not None else 0.0
        push_start = t + sweep_s + settings.settle_s
        push_end = push_start + settings.push_s
        end = push_end + settings.release_s
        phases.append(_Phase(name, level, t, sweep_s, push_start, push_end, end))
        t = end
    return phases


def _push_vector(axis: str, newtons: float):
    import numpy as np

    v = np.zeros(3)
    v["xyz".index(axis[1])] = -newtons if axis[0] == "-" else newtons
    return v


# ---------------------------------------------------------------------------------------------- running
def run_experiment(settings: Settings | None = None, progress=None) -> tuple[dict, dict]:
    """Run the whole experiment; returns ``(report, traces)``. ``progress(sim_s, total_s)`` is called often."""
    import numpy as np

    from teleimpedance.hal_sim.activation import ActivationProfile, Segment, calibration
    from teleimpedance.hal_sim.stylus import SweepPath
    from teleimpedance.runtime.clock import VirtualClock
    from teleimpedance.runtime.hal import create
    from teleimpedance.runtime.ports import FixedAuthority, Port
    from teleimpedance.runtime.scheduler import Scheduler
    from teleimpedance.tasks.arm_follower import ArmFollower
    from teleimpedance.tasks.emg_calibration import record_calibration
    from teleimpedance.tasks.emg_luo import LuoParams, LuoStiffnessTask, calibrate
    from teleimpedance.tasks.workspace_mapping import ForceFeedback, StiffnessMap, TeleimpedanceMaster, WorkspaceMap

    settings = settings if settings is not None else Settings()

    settings.check()
    clock = VirtualClock()

    # 1. calibration of the operator's EMG (rest, get ready, maximal co-contraction)
    cal_sensor = create(
        "emg",
        "sim",
        {"variant": "myo", "seed": settings.seed},
        clock=clock,
        activation=calibration(settings.rest_s, settings.mvc_s, 1.0),
    )
    cal_sensor.configure()
    recordings = record_calibration(cal_sensor, clock, rest_s=settings.rest_s, prepare_s=1.0, mvc_s=settings.mvc_s)
    cal_sensor.finalize()
    params = calibrate(recordings.rest.samples, recordings.mvc.samples, LuoParams(beta=settings.beta)).apply(
        LuoParams(beta=settings.beta)
    )

    # 2. the run: timeline, devices, tasks
    sweeps = [SweepPath(settings.seed + k, settings.variability) if settings.sweep else None for k in range(2)]
    phases = _timeline(settings, sweeps)
    total_s = phases[-1].end_s
    profile = ActivationProfile(
        [
            Segment(p.end_s - p.start_s, "co-contraction", p.level, min(settings.ramp_s, p.end_s - p.start_s))
            for p in phases
        ]
    )
    emg = create("emg", "sim", {"variant": "myo", "seed": settings.seed + 1000}, clock=clock, activation=profile)
    stylus = create("stylus", "sim", clock=clock, trajectory=_PhasedPath([p.start_s for p in phases], sweeps, total_s))
    arm = create("arm", "sim", clock=clock)
    devices = (emg, stylus, arm)
    for dev in devices:
        dev.configure()
    stylus.activate()
    arm.activate()
    home_rotation = arm.read().rotation
    workspace = WorkspaceMap(offset=tuple(arm.read().position.round(6)))
    stiffness_map = StiffnessMap(a_min=params.a_min, a_max=params.a_max)
    feedback = ForceFeedback()

    # the daemons' task objects, wired in process: ā → master → command → arm follower → state → master
    authority = FixedAuthority()
    luo = LuoStiffnessTask(emg, params)
    arm_state = Port("arm_state")
    master = TeleimpedanceMaster(
        stylus,
        activation=luo.activation,
        arm_state=arm_state,
        workspace=workspace,
        stiffness=stiffness_map,
        force_feedback=feedback,
        arm_home_rotation=home_rotation,
    )
    follower = ArmFollower(arm, command=master.command, authority=authority, state=arm_state, clock=clock.now_ns)
    push = _push_vector(settings.push_axis, settings.push_n)
    n = math.ceil(total_s * settings.rate_hz) + 2
    rec = {k: np.zeros(n) for k in ("t", "activation", "a", "k_cmd")}
    rec.update({k: np.zeros((n, 3)) for k in ("position", "target", "force", "stylus_force")})
    rec["pushing"] = np.zeros(n, dtype=bool)
    state = {"i": 0, "pushing": False}
    t_start = clock.now_ns()

    def scripted_push(now_ns: int, period_s: float) -> None:
        t = (now_ns - t_start) / 1e9
        want = any(p.push_start_s <= t < p.push_end_s for p in phases)
        if want != state["pushing"]:
            arm.set_push(push if want else np.zeros(3))
            state["pushing"] = want

    def record(now_ns: int, period_s: float) -> None:
        i = state["i"]
        if i >= n:
            return
        t = (now_ns - t_start) / 1e9
        rec["t"][i] = t
        rec["activation"][i] = float(profile.overall(emg.profile_time_s(now_ns))[0])
        rec["a"][i] = luo.stiffness
        cmd = follower.sent.value
        rec["k_cmd"][i] = cmd.stiffness[0] if cmd is not None else np.nan
        rec["target"][i] = cmd.position if cmd is not None else np.nan
        s = follower.state.value
        rec["position"][i] = s.position
        rec["force"][i] = s.wrench[:3]
        rec["stylus_force"][i] = master.stylus_force
        rec["pushing"][i] = state["pushing"]
        state["i"] = i + 1

    sched = Scheduler(settings.rate_hz, clock, name="teleimpedance")
    sched.add_task(luo, rate_hz=settings.emg_rate_hz)
    sched.add_task(scripted_push, name="push")
    sched.add_task(master)
    sched.add_task(follower)
    sched.add_task(record, name="record")
    sched.attach_devices(devices)
    if progress is not None:
        every = max(1, int(settings.rate_hz / 10))
        ticks = {"n": 0}

        def hook(now_ns: int) -> None:
            ticks["n"] += 1
            if ticks["n"] % every == 0:
                progress((now_ns - t_start) / 1e9, total_s)

        sched.add_hook(hook)
    wall = time.perf_counter()
    try:
        sched.run(duration_s=total_s)
    finally:
        for dev in devices:
            dev.finalize()
    wall = time.perf_counter() - wall
    used = state["i"]
    traces = {k: v[:used] for k, v in rec.items()}
    traces["a_target"] = target_a(params, traces["activation"])
    report = _report(settings, params, phases, traces, arm, sched, wall, total_s)
    return report, traces


# ---------------------------------------------------------------------------------------------- analysis
def _window(t, lo: float, hi: float):
    return (t >= lo) & (t < hi)


def target_a(params, activation):
    """ā* for a commanded activation (fraction of MVC): eqs. 4-5 with the calibrated ρ range, no noise, no lag."""
    import numpy as np

    from teleimpedance.tasks.emg_luo import activation as rho_of
    from teleimpedance.tasks.emg_luo import stiffness

    return stiffness(
        rho_of(np.clip(activation, 0.0, 1.0), params.beta), params.rho_min, params.rho_max, params.a_min, params.a_max
    )


def _report(settings: Settings, params, phases, tr: dict, arm, sched, wall_s: float, total_s: float) -> dict:
    import numpy as np

    t = tr["t"]
    u = _push_vector(settings.push_axis, 1.0)
    valid = np.isfinite(tr["k_cmd"])
    corr = float(np.corrcoef(tr["activation"][valid], tr["a"][valid])[0, 1])
    a_err = tr["a"] - tr["a_target"]
    steady_all = np.zeros(len(t), dtype=bool)
    out_phases = {}
    for p in phases:
        base = _window(t, p.push_start_s - settings.baseline_s, p.push_start_s)
        load = _window(t, p.push_end_s - settings.measure_s, p.push_end_s)
        push_win = _window(t, p.push_start_s, p.push_end_s)
        steady = _window(t, p.start_s + settings.ramp_s + 0.5, p.end_s)
        steady_all |= steady
        x0 = tr["position"][base].mean(axis=0)
        x1 = tr["position"][load].mean(axis=0)
        deflection = float((x1 - x0) @ u)
        k_cmd = float(tr["k_cmd"][load].mean())
        force_meas = float((tr["force"][load] @ u).mean())
        entry = {
            "co_contraction": p.level,
            "activation_mean": float(tr["activation"][steady].mean()),
            "a_mean": float(tr["a"][steady].mean()),
            "a_std": float(tr["a"][steady].std()),
            "a_target_mean": float(tr["a_target"][steady].mean()),
            "a_error_mean": float(a_err[steady].mean()),
            "a_abs_error_mean": float(np.abs(a_err[steady]).mean()),
            "stiffness_commanded_n_per_m": k_cmd,
            "stiffness_commanded_std_n_per_m": float(tr["k_cmd"][load].std()),
            "push_n": settings.push_n,
            "push_measured_n": force_meas,
            "deflection_m": deflection,
            "deflection_off_axis_m": float(np.linalg.norm((x1 - x0) - deflection * u)),
            "stiffness_measured_n_per_m": settings.push_n / deflection if deflection > 0 else float("inf"),
            "peak_deflection_m": float(((tr["position"][push_win] - x0) @ u).max()),
            "window_s": {
                "start": p.start_s,
                "sweep_end": p.start_s + p.sweep_s,
                "push_start": p.push_start_s,
                "push_end": p.push_end_s,
                "end": p.end_s,
            },
        }
        entry["stiffness_error_rel"] = entry["stiffness_measured_n_per_m"] / k_cmd - 1.0
        if p.sweep_s > 0:
            sw = _window(t, p.start_s, p.start_s + p.sweep_s)
            err = np.linalg.norm(tr["position"][sw] - tr["target"][sw], axis=1)
            fz = tr["force"][sw, 2]
            touching = fz > 0.5
            entry["sweep"] = {
                "duration_s": p.sweep_s,
                "tracking_rms_m": float(np.sqrt(np.mean(err**2))),
                "tracking_max_m": float(err.max()),
                "contact_fraction": float(touching.mean()),
                "contact_force_mean_n": float(fz[touching].mean()) if touching.any() else 0.0,
                "contact_force_max_n": float(fz.max()),
                "stylus_force_max_n": float(np.linalg.norm(tr["stylus_force"][sw], axis=1).max()),
            }
        out_phases[p.name] = entry
    low, high = out_phases["low"], out_phases["high"]
    snap = sched.snapshot()
    return {
        "experiment": "teleimpedance",
        "settings": asdict(settings),
        "calibration": {
            "u_scale": params.u_scale,
            "rho_min": params.rho_min,
            "rho_max": params.rho_max,
            "beta": params.beta,
            "a_min": params.a_min,
            "a_max": params.a_max,
        },
        "stiffness_tracking": {
            "abs_error_mean": float(np.abs(a_err[steady_all]).mean()),
            "abs_error_mean_by_phase": {name: p["a_abs_error_mean"] for name, p in out_phases.items()},
            "correlation_activation_vs_a": corr,
            "samples": int(valid.sum()),
        },
        "phases": out_phases,
        "summary": {
            "deflection_ratio_low_over_high": low["deflection_m"] / high["deflection_m"],
            "stiffness_ratio_high_over_low": high["stiffness_measured_n_per_m"] / low["stiffness_measured_n_per_m"],
            "higher_co_contraction_is_stiffer": bool(high["deflection_m"] < low["deflection_m"]),
        },
        "arm": {
            "torque_saturated_steps": int(arm.saturated_steps),
            "faults": dict(arm.faults),
            "physics_steps": int(arm.steps),
        },
        "timing": {
            "simulated_s": total_s,
            "wall_s": wall_s,
            "ticks": snap["ticks"],
            "realtime_factor": total_s / wall_s if wall_s > 0 else float("inf"),
        },
    }


# ---------------------------------------------------------------------------------------------- plots
def write_plots(report: dict, traces: dict, out_dir: Path) -> list[Path]:
    """activation.png, stiffness.png, deflection.png, sweep.png in ``out_dir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out_dir.mkdir(parents=True, exist_ok=True)
    t = traces["t"]
    paths = []

    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, traces["activation"], label="commanded co-contraction (fraction of MVC)", lw=1.5)
    ax.plot(t, traces["a_target"], "k--", label="target ā* (eqs. 4-5 of the commanded activation)", lw=0.8)
    ax.plot(t, traces["a"], label="estimated stiffness ā (Luo eqs. 1-5)", lw=0.8)
    errs = ", ".join(f"{name} {e:.3f}" for name, e in report["stiffness_tracking"]["abs_error_mean_by_phase"].items())
    ax.set(xlabel="time (s)", ylabel="0..1", title=f"Operator stiffness tracking: mean |ā − ā*| {errs}")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "activation.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, traces["k_cmd"], label="commanded arm stiffness K (x, y, z)", lw=0.8)
    for name, p in report["phases"].items():
        w = p["window_s"]
        ax.hlines(
            p["stiffness_measured_n_per_m"],
            w["push_start"],
            w["push_end"],
            colors="C3",
            lw=3,
            label="measured by the push (force / deflection)" if name == "low" else None,
        )
    ax.set(xlabel="time (s)", ylabel="N/m", title="Arm Cartesian stiffness: commanded and measured")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "stiffness.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    u = _push_vector(report["settings"]["push_axis"], 1.0)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, p in report["phases"].items():
        w = p["window_s"]
        sel = _window(t, w["push_start"] - 0.3, w["end"])
        base = traces["position"][_window(t, w["push_start"] - 0.3, w["push_start"])].mean(axis=0)
        ax.plot(
            t[sel] - w["push_start"],
            (traces["position"][sel] - base) @ u * 1000,
            label=f"{name} co-contraction {p['co_contraction']:.2f}: {p['deflection_m'] * 1000:.1f} mm",
        )
    ax.axvspan(0, report["settings"]["push_s"], color="0.9", label=f"push {report['settings']['push_n']:g} N")
    ax.set(
        xlabel="time since push onset (s)",
        ylabel=f"deflection along {report['settings']['push_axis']} (mm)",
        title="Arm deflection under the same push",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "deflection.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    if any("sweep" in p for p in report["phases"].values()):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        a1.plot(t, traces["target"][:, 1], "k--", lw=0.8, label="target y")
        a1.plot(t, traces["position"][:, 1], lw=1, label="arm y")
        a1.plot(t, traces["target"][:, 2], "k:", lw=0.8, label="target z")
        a1.plot(t, traces["position"][:, 2], lw=1, label="arm z")
        a1.axhline(0.015, color="0.6", lw=0.5)
        a1.set(ylabel="m", title="Sweep: arm following the stylus (table contact at z = 0.015 m)")
        a1.legend(fontsize=7, ncol=4)
        a2.plot(t, traces["force"][:, 2], lw=0.8, label="contact force on the arm, z (N)")
        a2.plot(t, np.linalg.norm(traces["stylus_force"], axis=1) * 10, lw=0.8, label="stylus feedback force × 10 (N)")
        a2.set(xlabel="time (s)", ylabel="N")
        a2.legend(fontsize=7)
        fig.tight_layout()
        paths.append(out_dir / "sweep.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths


# ---------------------------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    d = Settings()
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON here")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into this folder")
    p.add_argument("--low", type=float, default=d.low, help=f"first phase co-contraction, 0..1 MVC (default {d.low})")
    p.add_argument(
        "--high", type=float, default=d.high, help=f"second phase co-contraction, 0..1 MVC (default {d.high})"
    )
    p.add_argument("--push", type=float, default=d.push_n, help=f"push force in N (default {d.push_n:g})")
    p.add_argument(
        "--push-axis",
        choices=PUSH_AXES,
        default=d.push_axis,
        help=f"push direction in the arm's base frame (default {d.push_axis})",
    )
    p.add_argument("--push-s", type=float, default=d.push_s, help=f"push duration in s (default {d.push_s:g})")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep trials (push only; a quick run)")
    p.add_argument("--seed", type=int, default=d.seed, help="operator seed: EMG noise and sweep variability")
    p.add_argument(
        "--variability",
        type=float,
        default=d.variability,
        help=f"sweep-trial variability 0..0.5 (default {d.variability})",
    )
    p.add_argument("--beta", type=float, default=d.beta, help=f"Luo eq. 4 shape, -3..0 (default {d.beta})")


def settings_from_args(args) -> Settings:
    return Settings(
        low=args.low,
        high=args.high,
        sweep=not args.no_sweep,
        push_n=args.push,
        push_axis=args.push_axis,
        push_s=args.push_s,
        measure_s=min(Settings.measure_s, args.push_s / 2),
        seed=args.seed,
        variability=args.variability,
        beta=args.beta,
    )


def run(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from teleimpedance.runtime.apps.experiments.cli import checked_settings

    console, settings = checked_settings(args, settings_from_args, "teleimpedance")
    if settings is None:
        return 2  # bad usage
    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, auto_refresh=False, transient=True) as bar:
        job = bar.add_task("tele-impedance (lockstep)", total=1.0)
        last = {"wall": 0.0}

        def progress(sim_s: float, total_s: float) -> None:
            now = time.perf_counter()
            if now - last["wall"] >= 0.1:
                bar.update(job, completed=sim_s, total=total_s)
                bar.refresh()
                last["wall"] = now

        report, traces = run_experiment(settings, progress)
    table = Table(title="EMG tele-impedance: low vs high co-contraction")
    for col in (
        "phase",
        "co-contraction",
        "ā",
        "ā*",
        "|ā−ā*|",
        "K commanded N/m",
        "K measured N/m",
        "deflection mm",
        "sweep RMS mm",
        "contact N",
    ):
        table.add_column(col, justify="right")
    for name, p in report["phases"].items():
        sw = p.get("sweep", {})
        table.add_row(
            name,
            f"{p['co_contraction']:.2f}",
            f"{p['a_mean']:.3f}",
            f"{p['a_target_mean']:.3f}",
            f"{p['a_abs_error_mean']:.3f}",
            f"{p['stiffness_commanded_n_per_m']:.0f}",
            f"{p['stiffness_measured_n_per_m']:.0f}",
            f"{p['deflection_m'] * 1000:.2f}",
            f"{sw['tracking_rms_m'] * 1000:.1f}" if sw else "-",
            f"{sw['contact_force_mean_n']:.1f}" if sw else "-",
        )
    out = Console()
    out.print(table)
    s = report["summary"]
    tracking = report["stiffness_tracking"]
    out.print(
        f"stiffness tracking: mean |ā − ā*| = {tracking['abs_error_mean']:.3f} "
        f"(correlation(activation, ā) over both phases {tracking['correlation_activation_vs_a']:.3f}, "
        f"mostly the one step between them); deflection low/high = "
        f"{s['deflection_ratio_low_over_high']:.2f}; "
        f"{report['timing']['simulated_s']:.1f} s simulated in {report['timing']['wall_s']:.1f} s"
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        out.print(f"report: {args.json}")
    if args.plots is not None:
        for path in write_plots(report, traces, args.plots):
            out.print(f"plot: {path}")
    return 0 if s["higher_co_contraction_is_stiffer"] else 1
