"""``teleimpedance experiment myoelectric``: the Fukuda chapter's dual-arm myoelectric control, on the simulation.

Parts (the report's keys; docs/myoelectric.md has the method of each, docs/experiments.md the full-run
numbers):

``discrimination``
    the six motions on fresh repetitions without drift, after the calibration of ``teleimpedance calibrate
    myoelectric`` (L = 5 at 1 kHz, 20 teacher vectors per motion): ``static`` is the rate of correct decisions.
``drift``
    a long session with drift (per-channel gain, electrode rotation, fatigue): the rate per block of 120 motions
    for the fixed network and under online adaptive learning.
``determination``
    wrong motion decisions in the 300 ms after each motion switch, plain ``argmax Y_k`` against the entropy
    determination.
``petri``
    the scripted bottle task through the Petri net, closed loop with the simulated dual arm, over ``runs``
    seeds: ``completed`` runs fired exactly t1 t2 t3 t4 t0 (any other firing is spurious).
``impedance``
    the biomimetic joint checks and the non-contact (virtual sphere) checks on the simulated dual arm.

``--quick`` runs a reduced configuration (documented in :class:`Settings`) for tests. The module imports only
the standard library at the top; numpy, MuJoCo and matplotlib are imported when it runs.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

HELP = "myoelectric dual arm (Fukuda): LLGMN discrimination, drift and adaptation, entropy determination, Petri net"
DESCRIPTION = (
    "The Fukuda chapter's myoelectric dual-arm teleoperation on the simulation: a calibrated LLGMN discriminates "
    "six motions from a simulated six-muscle arm (L = 5 at 1 kHz); a long session with drift compares the fixed "
    "network with online adaptive learning; the entropy-based motion determination is compared with plain argmax "
    "after motion switches; the scripted bottle task runs through the Petri-net task model with the simulated dual "
    "arm; the biomimetic and non-contact impedance are checked. JSON report and plots like the chapter's figures."
)
EXAMPLES = [
    "teleimpedance experiment myoelectric --json myo.json --plots plots/",
    "teleimpedance experiment myoelectric --quick --json quick.json",
    "teleimpedance experiment myoelectric --runs 3 --drift-motions 720 --json myo.json",
]


#: Bounds of the command-line settings, where a run would take hours (the full run is about 6 min of CPU): the
#: bottle-task runs (--runs, each a Petri-net task of the dual arm) and the drift session's motions
#: (--drift-motions: ten times the chapter's 1 440).
MAX_RUNS = 100
MAX_DRIFT_MOTIONS = 14_400


@dataclass
class Settings:
    seed: int = 0
    repetitions: int = 120  # discrimination: fresh motions without drift (20 per motion)
    drift_motions: int = 1440  # the chapter's 1 440 motions
    drift_block: int = 120  # Fig. 14's blocks of 120 motions
    drift_gain: float = 0.6  # per-channel gain rise at the end of the session (choice, docs/myoelectric.md)
    drift_shift_deg: float = 30.0  # electrode rotation at the end
    drift_fatigue: float = 0.3  # per-muscle amplitude change at the end (the non-dominant left arm)
    switches: int = 60  # determination: motion switches without rest
    window_s: float = 0.3
    runs: int = 10  # petri: seeds of the scripted bottle task
    components: int = 2

    def check(self) -> None:
        from teleimpedance.runtime.apps.usage import MAX_LLGMN_COMPONENTS, check_count

        if self.repetitions < 6 or self.switches < 2:
            raise ValueError("--repetitions needs >= 6, --switches >= 2")
        check_count("--runs", self.runs, 1, MAX_RUNS)
        check_count("--drift-block", self.drift_block, 6, MAX_DRIFT_MOTIONS)
        check_count("--drift-motions", self.drift_motions, self.drift_block, MAX_DRIFT_MOTIONS)  # >= one block
        check_count("--components", self.components, 1, MAX_LLGMN_COMPONENTS)
        if not 0 < self.window_s <= 1.5:
            raise ValueError("--window must be in (0, 1.5] s (a motion is held 1.5 s)")

    @classmethod
    def quick(cls) -> Settings:
        """A reduced configuration for tests: 60 motions, a session of 360 motions in blocks of 60 with the drift
        of the full run reached in a quarter of the time, 30 switches, 2 task runs."""
        return cls(
            repetitions=60,
            drift_motions=360,
            drift_block=60,
            drift_gain=0.5,
            drift_shift_deg=25.0,
            drift_fatigue=0.25,
            switches=30,
            runs=2,
        )


def run_experiment(settings: Settings, progress=None) -> tuple[dict[str, Any], dict[str, Any]]:
    """All parts; returns ``(report, traces)``. ``progress(part, done, total)`` is called along the way."""
    from teleimpedance.runtime.apps.experiments import myo_impedance, myo_offline
    from teleimpedance.runtime.apps.experiments.myo_task import calibrate_arms, run_task

    say = progress or (lambda *_: None)
    settings.check()
    wall = time.perf_counter()
    say("calibration", 0, 1)
    models = calibrate_arms(settings.seed, components=settings.components)
    right, left = models["right"], models["left"]
    say("discrimination", 0, 1)
    disc = myo_offline.discrimination(right, repetitions=settings.repetitions, seed=settings.seed)
    say("drift", 0, settings.drift_motions)
    drift = myo_offline.drift(
        left,
        motions=settings.drift_motions,
        block=settings.drift_block,
        gain=settings.drift_gain,
        shift_deg=settings.drift_shift_deg,
        fatigue=settings.drift_fatigue,
        seed=settings.seed,
        progress=lambda n, total: say("drift", n, total),
    )
    say("determination", 0, 1)
    det = myo_offline.determination(right, switches=settings.switches, window_s=settings.window_s, seed=settings.seed)
    runs = []
    task_traces: dict[str, Any] = {}
    for k in range(settings.runs):
        say("petri", k, settings.runs)
        r = run_task(models, settings.seed + k, record=(k == 0))
        if k == 0:
            task_traces = r.traces
        runs.append(r)
    say("impedance", 0, 1)
    bio = myo_impedance.biomimetic()
    nci = myo_impedance.noncontact()
    report = _report(settings, disc, drift, det, runs, bio, nci, time.perf_counter() - wall)
    traces = {"determination": det.pop("trace"), "task": task_traces, "biomimetic": bio, "noncontact": nci}
    return report, traces


def _strip(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (_strip(v) if isinstance(v, dict) else v) for k, v in d.items() if k not in ("trace", "response")}


def _report(settings, disc, drift, det, runs, bio, nci, wall_s: float) -> dict[str, Any]:
    fixed, adaptive = drift["fixed"], drift["adaptive"]
    completed = sum(r.completed for r in runs)
    acceptance = {
        "discrimination_at_least_90": disc["static"] >= 0.90,
        "fixed_falls_to_75_or_less": bool(fixed) and fixed[-1] <= 0.75,
        "adaptive_at_least_85_every_block": bool(adaptive) and min(adaptive) >= 0.85,
        "adaptive_ends_10_points_higher": bool(fixed) and adaptive[-1] - fixed[-1] >= 0.10,
        "entropy_halves_wrong_decisions": det["entropy_wrong"] * 2 <= det["argmax_wrong"],
        "rest_do_nothing_99": disc["rest_do_nothing"] is not None and disc["rest_do_nothing"] >= 0.99,
        "task_completes_9_of_10": completed >= (9 * settings.runs + 9) // 10,
        "no_spurious_firing": all(r.spurious == 0 for r in runs if r.completed),
        "biomimetic_checks": all(
            bio[j][f"alpha_{a:g}"]["settle_error_rad"] <= 1e-3
            and abs(bio[j][f"alpha_{a:g}"]["deflection_error_rel"]) <= 0.02
            for j in ("grip", "wrist")
            for a in bio[j]["alpha"]
        )
        and all(
            abs(bio[j]["deflection_ratio"] / bio[j]["deflection_ratio_expected"] - 1) <= 0.02 for j in ("grip", "wrist")
        ),
        "noncontact_checks": abs(nci["static"]["error_rel"]) <= 0.03
        and nci["outside_bit_identical"]
        and nci["approach"]["gap_when_moved_m"] is not None
        and nci["approach"]["min_gap_m"] > 0.0,
    }
    return {
        "experiment": "myoelectric",
        "settings": asdict(settings),
        "discrimination": disc,
        "drift": drift,
        "determination": det,
        "petri": {
            "completed": completed,
            "runs": len(runs),
            "spurious": sum(r.spurious for r in runs),
            "per_run": [
                {
                    "seed": r.seed,
                    "completed": r.completed,
                    "fired": r.fired,
                    "spurious": r.spurious,
                    "sphere_force_max_n": r.sphere_force_max_n,
                    "min_ee_distance_m": r.min_ee_distance_m,
                }
                for r in runs
            ],
        },
        "impedance": {"biomimetic": _strip(bio), "noncontact": _strip(nci)},
        "acceptance": acceptance,
        "timing": {"wall_s": wall_s},
    }


# ---------------------------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    from teleimpedance.runtime.apps.usage import MAX_LLGMN_COMPONENTS

    d = Settings()
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON here")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into this folder")
    p.add_argument(
        "--quick", action="store_true", help="a reduced configuration (about a minute of CPU; 6 min for the full run)"
    )
    p.add_argument("--seed", type=int, default=d.seed, help=f"operator seed (default {d.seed})")
    p.add_argument(
        "--runs", type=int, default=None, help=f"bottle-task runs, one seed each, 1..{MAX_RUNS} (default {d.runs})"
    )
    p.add_argument(
        "--drift-motions",
        type=int,
        default=None,
        help=f"motions of the drift session, one block to {MAX_DRIFT_MOTIONS} (default {d.drift_motions})",
    )
    p.add_argument("--drift-block", type=int, default=None, help=f"motions per block, >= 6 (default {d.drift_block})")
    p.add_argument(
        "--components",
        type=int,
        default=d.components,
        help=f"LLGMN components M, 1..{MAX_LLGMN_COMPONENTS} (default {d.components})",
    )


def settings_from_args(args) -> Settings:
    s = Settings.quick() if args.quick else Settings()
    s = replace(s, seed=args.seed, components=args.components)
    if args.runs is not None:
        s = replace(s, runs=args.runs)
    if args.drift_motions is not None:
        s = replace(s, drift_motions=args.drift_motions)
    if args.drift_block is not None:
        s = replace(s, drift_block=args.drift_block)
    return s


def run(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from teleimpedance.runtime.apps.experiments.cli import checked_settings

    console, settings = checked_settings(args, settings_from_args, "myoelectric")
    if settings is None:
        return 2
    columns = (
        TextColumn("{task.description:>16}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=True) as bar:
        jobs: dict[str, Any] = {}

        def progress(part: str, done: int, total: int) -> None:
            if part not in jobs:
                jobs[part] = bar.add_task(part, total=total)
            bar.update(jobs[part], completed=done, total=total)

        report, traces = run_experiment(settings, progress)
    out = Console()
    table = Table(title="Myoelectric dual arm (Fukuda), simulated operator")
    table.add_column("part")
    table.add_column("result", justify="right")
    table.add_column("acceptance")
    acc = report["acceptance"]
    ok = lambda b: "[green]pass[/green]" if b else "[red]fail[/red]"  # noqa: E731
    d, dr, de, pe = report["discrimination"], report["drift"], report["determination"], report["petri"]
    table.add_row("discrimination (no drift)", f"{d['static']:.1%}", ok(acc["discrimination_at_least_90"]))
    table.add_row("rest → do nothing", f"{d['rest_do_nothing']:.1%}", ok(acc["rest_do_nothing_99"]))
    table.add_row(
        "drift, fixed (per block)", " ".join(f"{r:.0%}" for r in dr["fixed"]), ok(acc["fixed_falls_to_75_or_less"])
    )
    table.add_row(
        "drift, adaptive",
        " ".join(f"{r:.0%}" for r in dr["adaptive"]),
        ok(acc["adaptive_at_least_85_every_block"] and acc["adaptive_ends_10_points_higher"]),
    )
    table.add_row(
        "wrong after switches",
        f"argmax {de['argmax_wrong']} / entropy {de['entropy_wrong']}",
        ok(acc["entropy_halves_wrong_decisions"]),
    )
    table.add_row(
        "bottle task",
        f"{pe['completed']}/{pe['runs']} (spurious {pe['spurious']})",
        ok(acc["task_completes_9_of_10"] and acc["no_spurious_firing"]),
    )
    nc = report["impedance"]["noncontact"]
    table.add_row("biomimetic impedance", "settle, τ/K, ratio", ok(acc["biomimetic_checks"]))
    table.add_row(
        "non-contact impedance",
        f"retreat {nc['static']['retreat_m'] * 1000:.1f} mm (expected {nc['static']['retreat_expected_m'] * 1000:.1f})",
        ok(acc["noncontact_checks"]),
    )
    out.print(table)
    out.print(f"{report['timing']['wall_s']:.0f} s")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        out.print(f"report: {args.json}")
    if args.plots is not None:
        from teleimpedance.runtime.apps.experiments.myo_plots import write_plots

        for path in write_plots(report, traces, args.plots):
            out.print(f"plot: {path}")
    return 0 if all(acc.values()) else 1
