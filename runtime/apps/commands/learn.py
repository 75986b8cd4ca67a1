"""``teleimpedance learn skill|motion``: learn from recorded demonstrations (docs/learning.md).

``skill``: tele-impedance demos (MCAP recordings, or spans ``FILE@START:END``) → DTW → LWR (or ELM) of the
slave's trajectory and the operator's stiffness → a ``.npz`` skill the master plays (``teleimpedance master
--skill``). ``motion``: joint-space demos (``.npz``/``.csv`` of ``t`` and joints) → DTW → ELM ``ṡ = f(s)``.
Both print the fit's errors, write plots and save a model file that records its inputs and settings.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from teleimpedance.runtime.apps.commands._common import add_command
from teleimpedance.runtime.apps.usage import MAX_BANDWIDTH_S2, MAX_ELM_SEEDS, MAX_HIDDEN_NODES

#: The fastest resampling rate of a skill demo (Hz): the daemons' 1 kHz loop; faster only interpolates.
MAX_RATE_HZ = 1000.0


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "learn",
        "learn a skill or a motion from recorded demonstrations",
        "Learning from demonstration. 'learn skill' aligns tele-impedance recordings with DTW and learns the "
        "slave's trajectory and the operator's stiffness over time (Luo 2019: LWR; --model elm for an ELM); the "
        "master plays the result with 'teleimpedance master --skill FILE'. 'learn motion' learns joint-space "
        "demonstrations as a dynamical system with an extreme learning machine (the Kinect paper). Run "
        "'teleimpedance learn skill --help' for the options.",
        [
            "teleimpedance learn skill --demos A.mcap B.mcap C.mcap --out skill.npz --plots plots/",
            "teleimpedance learn skill --demos run.mcap@2:12.5 run.mcap@15:25 demos/ --out skills/",
            "teleimpedance learn motion --demos pushdown/ --out motion.npz --hidden 12",
        ],
    )
    lsub = p.add_subparsers(dest="what", metavar="WHAT", required=True)
    s = lsub.add_parser(
        "skill",
        help="tele-impedance demos (MCAP) → DTW → LWR of trajectory and stiffness → skill.npz",
        description="Align tele-impedance demonstrations (MCAP files from 'teleimpedance record', a folder of "
        "them, or spans FILE@START:END in seconds since the file's first message) with DTW to the medoid, fit "
        "LWR of [x, y, z, ā] on the aligned time base (bandwidth by leave-one-demo-out CV unless --bandwidth), "
        "print the errors, write plots and save the skill.",
        epilog="examples:\n"
        "  teleimpedance learn skill --demos A.mcap B.mcap C.mcap --out skill.npz --plots plots/\n"
        "  teleimpedance learn skill --demos demos/ --out skill.npz --bandwidth 2.0   # the paper's ϑ\n"
        "  teleimpedance learn skill --demos demos/ --out skill_elm.npz --model elm --hidden 150",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--demos", nargs="+", required=True, metavar="DEMO", help="MCAP files, FILE@START:END, folders")
    s.add_argument("--out", required=True, metavar="FILE|DIR", help="skill file (.npz) or a folder for skill.npz")
    s.add_argument("--model", choices=("lwr", "elm"), default="lwr", help="the learner (default lwr)")
    s.add_argument("--alignment", choices=("dtw", "linear"), default="dtw", help="time alignment (default dtw)")
    s.add_argument(
        "--bandwidth",
        type=float,
        default=None,
        metavar="S2",
        help=f"LWR ϑ in s², > 0 and <= {MAX_BANDWIDTH_S2:g} (default: by CV)",
    )
    s.add_argument("--reference", type=int, default=None, metavar="K", help="reference demo (default: the medoid)")
    s.add_argument(
        "--rate",
        type=float,
        default=200.0,
        metavar="HZ",
        help=f"resampling rate, > 0 and <= {MAX_RATE_HZ:g} Hz (default 200)",
    )
    s.add_argument(
        "--hidden", type=int, default=100, metavar="L", help=f"ELM hidden nodes, 1..{MAX_HIDDEN_NODES} (default 100)"
    )
    s.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots here")
    s.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the fit's report as JSON here")
    s.set_defaults(func=_skill)

    m = lsub.add_parser(
        "motion",
        help="joint-space demos (t, joints) → DTW → ELM ṡ = f(s) → motion.npz",
        description="Align joint-space demonstrations (.npz with t and joints, .csv with a t,<joint>... header, "
        "skeleton recordings: .mcap files of the skeleton daemons, each span of control on one demo, or folders "
        "of them) with DTW, learn ṡ = f(s) with an ELM of --hidden nodes (or search --search L ... "
        "over several --seeds and keep the best), reproduce it by RK4 from the mean start and report its RMS "
        "against the DTW mean.",
        epilog="examples:\n"
        "  teleimpedance learn motion --demos pushdown/ --out motion.npz --hidden 12 --plots plots/\n"
        "  teleimpedance learn motion --demos pushdown/ --out motion.npz --search 1 2 5 8 12 16 30 100\n"
        "  teleimpedance learn motion --model elm --demos runs/posture/ --skeleton-joints right --out motion.npz",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    m.add_argument(
        "--demos", nargs="+", required=True, metavar="DEMO", help=".npz/.csv joint demos, skeleton .mcap, or folders"
    )
    m.add_argument("--model", choices=["elm"], default="elm", help="the model of ṡ = f(s): the ELM (Kinect paper §5.3)")
    m.add_argument(
        "--skeleton-joints",
        choices=["right", "left", "both", "angles"],
        default="right",
        help="from skeleton recordings: the robot right arm's joints (default; driven by the operator's left arm), "
        "the left's, both, or the operator's space-vector angles",
    )
    m.add_argument("--out", required=True, metavar="FILE", help="motion model file (.npz)")
    m.add_argument(
        "--hidden",
        type=int,
        default=12,
        metavar="L",
        help=f"ELM hidden nodes, 1..{MAX_HIDDEN_NODES} (default 12, the paper's)",
    )
    m.add_argument(
        "--search",
        type=int,
        nargs="+",
        default=None,
        metavar="L",
        help=f"node counts to search, each 1..{MAX_HIDDEN_NODES}",
    )
    m.add_argument(
        "--seeds", type=int, default=5, help=f"seeds per node count in --search, 1..{MAX_ELM_SEEDS} (default 5)"
    )
    m.add_argument("--seed", type=int, default=0, help="ELM seed of the saved model (default 0)")
    m.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots here")
    m.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON here")
    m.set_defaults(func=_motion)


def _check_outputs(args, *, out: str | Path) -> None:
    """``out`` (the model file), ``--json`` and ``--plots`` can be written: checked before any demo is loaded."""
    from teleimpedance.runtime.apps.usage import check_output_dir, check_output_file

    check_output_file("--out", out)
    if args.json is not None:
        check_output_file("--json", args.json)
    if args.plots is not None:
        check_output_dir("--plots", args.plots)


def _out_file(out: str, name: str) -> Path:
    p = Path(out)
    return p / name if p.is_dir() or p.suffix != ".npz" else p


def _skill(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from teleimpedance.runtime.apps.demos import load_skill_demos
    from teleimpedance.runtime.apps.learning import describe_inputs, skill_plots
    from teleimpedance.runtime.apps.usage import (
        MAX_BANDWIDTH_S2,
        UsageError,
        check_count,
        check_number,
    )
    from teleimpedance.tasks.skill import OUTPUTS, learn_skill

    check_number("--rate", args.rate, 0, MAX_RATE_HZ, low_open=True, unit="Hz")
    if args.bandwidth is not None:
        check_number("--bandwidth", args.bandwidth, 0, MAX_BANDWIDTH_S2, low_open=True, unit="s²")
    if args.reference is not None and args.reference < 0:
        raise UsageError(f"--reference is a demo's index (0 is the first), got {args.reference}")
    check_count("--hidden", args.hidden, 1, MAX_HIDDEN_NODES)
    _check_outputs(args, out=_out_file(args.out, "skill.npz"))
    demos = load_skill_demos(args.demos, args.rate)
    try:
        fit = learn_skill(
            [d.rows for d in demos],
            1.0 / args.rate,
            model=args.model,
            alignment=args.alignment,
            reference=args.reference,
            bandwidth=args.bandwidth,
            hidden=args.hidden,
        )
    except ValueError as exc:
        raise UsageError(f"learn skill: {exc}") from None
    fit.skill.metadata.update(
        {"inputs": describe_inputs(demos, args.demos), "rate_hz": args.rate, "command": "teleimpedance learn skill"}
    )
    path = fit.skill.save(_out_file(args.out, "skill.npz"))
    out = Console()
    errors = fit.errors()
    table = Table(title=f"skill: {len(demos)} demos, {args.alignment} to demo {fit.reference}, {args.model}")
    table.add_column("")
    for name in OUTPUTS:
        table.add_column(name, justify="right")
    table.add_row("mean |model − demo|", *(f"{errors['fit'][n]:.4f}" for n in OUTPUTS))
    table.add_row("mean |model − demo mean|", *(f"{errors['mean'][n]:.4f}" for n in OUTPUTS))
    out.print(table)
    band = "" if fit.bandwidth is None else f"ϑ = {fit.bandwidth:.4g} s² ({'CV' if fit.cv else 'given'}); "
    out.print(f"{band}duration {fit.skill.duration:.2f} s; skill: {path}")
    if args.plots is not None:
        for p in skill_plots(fit, demos, args.plots):
            out.print(f"plot: {p}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"skill": str(path), **fit.skill.metadata}, indent=2) + "\n")
    return 0


def _motion(args) -> int:
    from rich.console import Console

    from teleimpedance.runtime.apps.demos import load_joint_demos
    from teleimpedance.runtime.apps.learning import describe_inputs, motion_plots, node_search, save_motion
    from teleimpedance.runtime.apps.usage import (
        MAX_ELM_SEEDS,
        UsageError,
        check_count,
        check_node_counts,
    )
    from teleimpedance.tasks.dtw import align
    from teleimpedance.tasks.motion_ds import fit_motion

    check_count("--hidden", args.hidden, 1, MAX_HIDDEN_NODES)
    if args.search is not None:
        check_node_counts("--search", args.search)
    check_count("--seeds", args.seeds, 1, MAX_ELM_SEEDS)
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0 (the ELM's random seed), got {args.seed}")
    _check_outputs(args, out=args.out)
    demos = load_joint_demos(args.demos, args.skeleton_joints)
    widths = {d.rows.shape[1] for d in demos}
    if len(widths) != 1:
        raise UsageError(f"learn motion: every demo needs the same joints, got widths {sorted(widths)}")
    warped = align([d.rows for d in demos])
    times = demos[warped.reference].t
    search = None
    hidden = args.hidden
    out = Console()
    if args.search:
        search = node_search(times, warped.aligned, sorted(set(args.search)), list(range(args.seeds)))
        hidden = search["best_hidden_nodes"]
        out.print(
            "L:   "
            + " ".join(f"{L:>8d}" for L in search["hidden_nodes"])
            + "\nRMS: "
            + " ".join(f"{r:8.4f}" for r in search["rms_rad"])
        )
    fit = fit_motion(times, warped.aligned, hidden, seed=args.seed)
    meta = {
        "command": "teleimpedance learn motion",
        "inputs": describe_inputs(demos, args.demos),
        "joints": list(demos[0].names),
        "reference": warped.reference,
        "hidden": hidden,
        "seed": args.seed,
        "rms_rad": fit.rms,
        "train_rms": fit.train_rms,
        "search": search,
    }
    path = save_motion(Path(args.out), fit, times, meta)
    out.print(f"L = {hidden}: reproduction RMS vs the DTW mean {fit.rms:.4f} rad ({len(demos)} demos); model: {path}")
    if args.plots is not None:
        shown = search or {"hidden_nodes": [hidden], "rms_rad": [fit.rms], "best_hidden_nodes": hidden}
        for p in motion_plots(shown, times, warped.aligned, fit, demos[0].names, args.plots, demos):
            out.print(f"plot: {p}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"model": str(path), **meta}, indent=2) + "\n")
    return 0
