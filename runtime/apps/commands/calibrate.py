"""``teleimpedance calibrate emg``: record rest and maximal contraction, write both pipelines' calibration.
``teleimpedance calibrate myoelectric``: both arms' teacher patterns per motion, the LLGMN models (Fukuda)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from teleimpedance.runtime.apps.commands._common import add_command
from teleimpedance.runtime.apps.usage import MAX_LLGMN_COMPONENTS

#: The longest phase a calibration records (s): an operator cannot hold a contraction longer, nor keep still.
MAX_PHASE_S = 600.0
#: A recorded phase's shortest length (s): the envelopes' windows settle and still leave samples to fit.
MIN_RECORDED_S = 1.5
#: Electrodes of the simulated armband (hal_sim's emg driver: ``channels`` <= 16).
MAX_SIM_CHANNELS = 16


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "calibrate",
        "calibrate a device for the current operator",
        "Calibration routines. 'emg' records rest, then maximal voluntary contraction, and writes the "
        "Luo 2019 (u_scale, rho_min, rho_max) and Fukuda (rest mean, MVC per channel) calibration. "
        "'myoelectric' records both arms' rest, MVC and each of the six motions, and trains the LLGMN "
        "motion classifiers of the dual-arm master.",
        [
            "teleimpedance calibrate emg --driver myo --out operator.json",
            "teleimpedance calibrate emg --driver sim --variant amplifier --out sim.json --plot sim.png",
            "teleimpedance calibrate myoelectric --driver sim --out myo-model.json --plot myo.png",
        ],
    )
    csub = p.add_subparsers(dest="calibrate_command", metavar="WHAT", required=True)
    e = csub.add_parser(
        "emg",
        help="rest + maximal-contraction recording for the EMG pipelines",
        description="Follow the prompts: relax for --rest-s, get ready for --prepare-s, contract as hard as you "
        "can for --mvc-s. With --driver sim a simulated operator does it on a virtual clock "
        "(instant) unless --realtime.",
        epilog="examples:\n  teleimpedance calibrate emg --driver myo --address C8:2F:0E:11:22:33 --out me.json\n"
        "  teleimpedance calibrate emg --driver sim --out sim.json --plot sim.png",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    e.add_argument("--driver", choices=["sim", "myo"], default="sim", help="EMG driver (default sim)")
    e.add_argument(
        "--variant",
        choices=["myo", "amplifier"],
        default="myo",
        help="sim only: 200 Hz MYO-like counts or 1 kHz amplifier volts (default myo)",
    )
    e.add_argument("--address", default=None, help="myo only: armband MAC address (default: scan)")
    e.add_argument(
        "--rest-s",
        type=float,
        default=3.0,
        help=f"rest phase in seconds, {MIN_RECORDED_S:g}..{MAX_PHASE_S:g} (default 3)",
    )
    e.add_argument(
        "--prepare-s", type=float, default=1.0, help=f"pause before the contraction, 0..{MAX_PHASE_S:g} s (default 1)"
    )
    e.add_argument(
        "--mvc-s",
        type=float,
        default=3.0,
        help=f"maximal contraction phase in seconds, {MIN_RECORDED_S:g}..{MAX_PHASE_S:g} (default 3)",
    )
    e.add_argument("--beta", type=float, default=-1.0, help="Luo eq. 4 shape, -3 <= beta <= 0 (default -1)")
    e.add_argument("--seed", type=int, default=0, help="sim only: random seed (default 0)")
    e.add_argument("--realtime", action="store_true", help="sim only: run on the real clock")
    e.add_argument("--out", type=Path, default=None, help="write the calibration JSON here")
    e.add_argument("--plot", type=Path, default=None, help="write a PNG of the recorded envelopes here")
    e.set_defaults(func=_emg)
    m = csub.add_parser(
        "myoelectric",
        help="both arms' teacher patterns and LLGMN models for the myoelectric dual arm",
        description="Follow the prompts, one arm after the other: relax, contract every muscle as hard as you "
        "can, then each of the six motions (open, close, close + pronation, open + pronation, pronation, "
        "supination), once at the strength you will use and once as hard as you can. The patterns train one "
        "LLGMN per arm (docs/myoelectric.md); the model file is what [master] myo_model names. With --driver sim "
        "a simulated operator (six-muscle arm) does it on a virtual clock (instant).",
        epilog="examples:\n  teleimpedance calibrate myoelectric --driver sim --out myo-model.json\n"
        "  teleimpedance calibrate myoelectric --driver sim --variant myo --channels 8 --out myo8.json\n"
        "  teleimpedance calibrate myoelectric --driver myo --left-address C8:2F:0E:11:22:33 "
        "--right-address C8:2F:0E:44:55:66 --out me.json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    m.add_argument("--driver", choices=["sim", "myo"], default="sim", help="EMG driver (default sim)")
    m.add_argument(
        "--variant",
        choices=["amplifier", "myo"],
        default="amplifier",
        help="sim only: 1 kHz amplifier (default, the chapter's) or 200 Hz MYO-like armband",
    )
    m.add_argument(
        "--channels",
        type=int,
        default=None,
        help=f"sim only: electrodes per arm, 3..{MAX_SIM_CHANNELS} amplifier, 1..{MAX_SIM_CHANNELS} myo "
        "(default 5 amplifier, 8 myo)",
    )
    m.add_argument("--left-address", default=None, help="myo only: the left armband's MAC address")
    m.add_argument("--right-address", default=None, help="myo only: the right armband's MAC address")
    m.add_argument(
        "--components",
        type=int,
        default=2,
        help=f"Gaussian components per motion, M, 1..{MAX_LLGMN_COMPONENTS} (default 2)",
    )
    m.add_argument(
        "--rest-s",
        type=float,
        default=3.0,
        help=f"rest phase in seconds, {MIN_RECORDED_S:g}..{MAX_PHASE_S:g} (default 3)",
    )
    m.add_argument(
        "--mvc-s",
        type=float,
        default=3.0,
        help=f"maximal co-contraction in seconds, {MIN_RECORDED_S:g}..{MAX_PHASE_S:g} (default 3)",
    )
    m.add_argument(
        "--motion-s",
        type=float,
        default=2.0,
        help=f"each motion's recording in seconds, {MIN_RECORDED_S:g}..{MAX_PHASE_S:g} (default 2)",
    )
    m.add_argument("--pause-s", type=float, default=1.0, help=f"rest between phases, 0..{MAX_PHASE_S:g} s (default 1)")
    m.add_argument("--seed", type=int, default=0, help="sim only: random seed (default 0)")
    m.add_argument("--out", type=Path, default=None, help="write the model JSON here (else to stdout)")
    m.add_argument("--plot", type=Path, default=None, help="write a PNG of the teacher patterns here")
    m.set_defaults(func=_myoelectric)


def _emg(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from teleimpedance.runtime.apps.usage import check_number
    from teleimpedance.runtime.clock import RealClock, VirtualClock
    from teleimpedance.runtime.hal import DeviceError, create

    console = Console(stderr=True)
    _check_recording(args, recorded=("rest_s", "mvc_s"), pauses=("prepare_s",))
    check_number("--beta", args.beta, -3.0, 0.0, unit="(Luo 2019 eq. 4)")
    if args.driver == "sim":
        from teleimpedance.hal_sim.activation import calibration

        clock = RealClock() if args.realtime else VirtualClock()
        sensor = create(
            "emg",
            "sim",
            {"variant": args.variant, "seed": args.seed},
            clock=clock,
            activation=calibration(args.rest_s, args.mvc_s, args.prepare_s),
        )
    else:
        clock = RealClock()
        sensor = create("emg", "myo", {"address": args.address})
    try:
        with console.status(f"connecting to the {args.driver} EMG sensor ..."):
            sensor.configure()
        result = _record_and_fit(sensor, clock, args, console, Progress, TextColumn, BarColumn, TimeRemainingColumn)
    except DeviceError as exc:
        console.print(f"[red]{exc}[/red]")
        return 1
    except ValueError as exc:  # calibration could not separate rest from contraction
        console.print(f"[red]calibration failed: {exc}[/red]")
        return 1
    finally:
        sensor.finalize()
    text = json.dumps(result, indent=2)
    if args.out is not None:
        args.out.write_text(text + "\n")
        console.print(f"calibration written to {args.out}")
    else:
        sys.stdout.write(text + "\n")
    return 0


def _check_recording(args, *, recorded: tuple[str, ...], pauses: tuple[str, ...]) -> None:
    """What both calibrations check before anything is opened or shown: each ``recorded`` phase (an ``args``
    attribute, in s) from :data:`MIN_RECORDED_S` to :data:`MAX_PHASE_S`, each pause from 0 to it, a seed >= 0,
    and ``--out`` and ``--plot`` files that can be written."""
    from teleimpedance.runtime.apps.usage import UsageError, check_number, check_output_file

    for name in recorded:
        check_number(f"--{name.replace('_', '-')}", getattr(args, name), MIN_RECORDED_S, MAX_PHASE_S, unit="s")
    for name in pauses:
        check_number(f"--{name.replace('_', '-')}", getattr(args, name), 0, MAX_PHASE_S, unit="s")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0 (the simulated operator's random seed), got {args.seed}")
    for label, path in (("--out", args.out), ("--plot", args.plot)):
        if path is not None:
            check_output_file(label, path)


def _record_and_fit(sensor, clock, args, console, Progress, TextColumn, BarColumn, TimeRemainingColumn) -> dict:
    from dataclasses import asdict

    import numpy as np

    from teleimpedance.tasks import emg_fukuda, emg_luo
    from teleimpedance.tasks.emg_calibration import record_calibration

    totals = {"rest": args.rest_s, "prepare": args.prepare_s, "mvc": args.mvc_s}
    with Progress(
        TextColumn("{task.description:>10}"),
        BarColumn(),
        TextColumn("{task.completed:.1f} s"),
        TimeRemainingColumn(),
        console=console,
    ) as progress:
        bars = {name: progress.add_task(name, total=total) for name, total in totals.items()}

        def on_progress(phase: str, done: float, total: float) -> None:
            progress.update(bars[phase], completed=done)

        recordings = record_calibration(
            sensor,
            clock,
            rest_s=args.rest_s,
            prepare_s=args.prepare_s,
            mvc_s=args.mvc_s,
            progress=on_progress,
            prompt=lambda msg: progress.console.print(f"[bold]{msg}[/bold]"),
        )
    rest, mvc = recordings.rest.samples, recordings.mvc.samples
    rate = sensor.rate_hz
    scale = rate / 200.0  # Luo's K and M are given for 200 Hz; keep the same durations at other rates
    luo_params = emg_luo.LuoParams(
        window_k=max(1, round(10 * scale)), envelope_m=max(1, round(20 * scale)), beta=args.beta
    )
    luo = emg_luo.calibrate(rest, mvc, luo_params, sensor.channels)
    fk = emg_fukuda.calibrate(
        rest,
        mvc,
        emg_fukuda.FukudaParams(rate_hz=rate, rest_mean=(0.0,) * sensor.channels, mvc=(1.0,) * sensor.channels),
    )
    if args.plot is not None:
        _plot(args.plot, recordings, luo_params, fk, rate)
        console.print(f"plot written to {args.plot}")
    return {
        "driver": args.driver,
        "rate_hz": rate,
        "channels": sensor.channels,
        "recorded": {
            "rest_samples": len(rest),
            "mvc_samples": len(mvc),
            "saturated_samples": recordings.rest.saturated_samples + recordings.mvc.saturated_samples,
        },
        "luo": {"window_k": luo_params.window_k, "envelope_m": luo_params.envelope_m, "beta": args.beta, **asdict(luo)},
        "fukuda": {"cutoff_hz": fk.cutoff_hz, "order": fk.order, "rest_mean": list(fk.rest_mean), "mvc": list(fk.mvc)},
        "rms_per_channel": {
            "rest": np.sqrt((rest**2).mean(axis=0)).tolist(),
            "mvc": np.sqrt((mvc**2).mean(axis=0)).tolist(),
        },
    }


def _plot(path: Path, recordings, luo_params, fk, rate: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from dataclasses import replace

    import matplotlib.pyplot as plt
    import numpy as np

    from teleimpedance.tasks import emg_fukuda, emg_luo

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, rec, offset in (("rest", recordings.rest, 0.0), ("mvc", recordings.mvc, None)):
        x = rec.samples
        t = np.arange(len(x)) / rate + (offset if offset is not None else len(recordings.rest.samples) / rate)
        pipe = emg_luo.LuoPipeline(replace(luo_params, u_scale=1.0), x.shape[1])
        pipe.reset(fill=float(np.abs(x[: luo_params.window_k]).sum(axis=1).mean()))
        axes[0].plot(t, pipe.process_block(x).envelope, label=f"Luo envelope ({label})")
        axes[1].plot(t, emg_fukuda.envelope(x, fk).mean(axis=1), label=f"Fukuda envelope, channel mean ({label})")
    axes[0].set_ylabel("rectified sum, MA + weighted")
    axes[1].set_ylabel("1 Hz envelope")
    axes[1].set_xlabel("recording time (s, phases concatenated)")
    for ax in axes:
        ax.legend(loc="upper left")
        ax.grid(alpha=0.3)
    fig.suptitle("EMG calibration recordings")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _myoelectric(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn

    from teleimpedance.runtime.apps.usage import UsageError, check_count
    from teleimpedance.runtime.clock import RealClock, VirtualClock
    from teleimpedance.runtime.hal import DeviceError, create

    console = Console(stderr=True)
    _check_recording(args, recorded=("rest_s", "mvc_s", "motion_s"), pauses=("pause_s",))
    check_count("--components", args.components, 1, MAX_LLGMN_COMPONENTS)
    if args.driver == "myo" and not (args.left_address and args.right_address):
        raise UsageError("--driver myo needs --left-address and --right-address (one armband per arm)")
    channels = args.channels if args.channels is not None else (5 if args.variant == "amplifier" else 8)
    if args.driver == "sim":  # the amplifier's Fukuda placement: forearm + 2 upper arm
        check_count("--channels", channels, 3 if args.variant == "amplifier" else 1, MAX_SIM_CHANNELS)
    from teleimpedance.hal_sim.motions import MOTIONS, MotionProfile, calibration_script
    from teleimpedance.tasks.myo_calibration import fit_arm, record_arm

    models, report = {}, {}
    script = calibration_script(args.rest_s, args.mvc_s, args.pause_s, args.motion_s)
    total = sum(seg.duration_s for seg in script[:-1])  # the last pause is not recorded
    for k, arm in enumerate(("left", "right")):
        if args.driver == "sim":
            clock = VirtualClock()
            settings = {
                "variant": args.variant,
                "muscles": "six-muscle",
                "placement": "fukuda" if args.variant == "amplifier" else "ring",
                "channels": channels,
                "seed": args.seed + k,
            }
            sensor = create("emg", "sim", settings, clock=clock, activation=MotionProfile(script))
        else:
            clock = RealClock()
            sensor = create("emg", "myo", {"address": args.left_address if arm == "left" else args.right_address})
        console.print(f"[bold]{arm} arm[/bold]: {sensor.channels} channels at {sensor.rate_hz:g} Hz")
        try:
            with console.status(f"connecting to the {arm} arm's {args.driver} EMG sensor ..."):
                sensor.configure()
            with Progress(
                TextColumn("{task.description:>24}"),
                BarColumn(),
                TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
                console=console,
            ) as progress:
                on_progress = _PhaseProgress(progress, progress.add_task(f"{arm}: rest", total=total), arm)
                recordings = record_arm(
                    sensor,
                    clock,
                    MOTIONS,
                    rest_s=args.rest_s,
                    mvc_s=args.mvc_s,
                    pause_s=args.pause_s,
                    motion_s=args.motion_s,
                    progress=on_progress,
                    prompt=lambda msg: progress.console.print(f"[bold]{msg}[/bold]"),
                )
            with console.status(f"training the {arm} arm's LLGMN ..."):
                model = fit_arm(recordings, sensor.rate_hz, components=args.components, seed=args.seed)
        except DeviceError as exc:
            console.print(f"[red]{exc}[/red]")
            return 1
        except ValueError as exc:
            console.print(f"[red]{arm} arm: calibration failed: {exc}[/red]")
            return 1
        finally:
            sensor.finalize()
        models[arm] = model
        train = float((model.net.predict(model.teacher_x) == model.teacher_y).mean())
        report[arm] = {"teacher_accuracy": train, "energy": model.net.report.energy if model.net.report else None}
        console.print(
            f"{arm} arm: {len(model.teacher_y)} teacher patterns, training accuracy {train:.1%}, EMG_k^max "
            + ", ".join(f"{name} {v:.2f}" for name, v in zip(model.motions, model.emg_max, strict=True))
        )
        if train < 0.9:
            console.print(f"[yellow]{arm} arm: the motions overlap; record them again, each more distinctly[/yellow]")
    result = {
        "version": 1,
        "driver": args.driver,
        "motions": list(MOTIONS),
        "components": args.components,
        "report": report,
        "arms": {arm: m.to_dict() for arm, m in models.items()},
    }
    if args.plot is not None:
        _plot_teachers(args.plot, models)
        console.print(f"plot written to {args.plot}")
    text = json.dumps(result)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
        console.print(f"model written to {args.out} (name it in \\[master] myo_model)")
    else:
        sys.stdout.write(text + "\n")
    return 0


class _PhaseProgress:
    """One progress bar over all phases of an arm's recording: the seconds of every phase so far, added up."""

    def __init__(self, progress, bar, arm: str) -> None:
        self.progress, self.bar, self.arm = progress, bar, arm
        self.phase, self.base, self.t = "", 0.0, 0.0

    def __call__(self, phase: str, seconds: float, of: float) -> None:
        if phase != self.phase:
            self.base += self.t
            self.phase = phase
        self.t = seconds
        self.progress.update(self.bar, completed=self.base + seconds, description=f"{self.arm}: {phase}")


def _plot_teachers(path: Path, models: dict) -> None:
    """Each arm's teacher patterns x(n), channel by channel, one colour per motion (the chapter's Fig. 7(c))."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (arm, model) in zip(axes, models.items(), strict=True):
        ch = model.teacher_x.shape[1]
        for k, name in enumerate(model.motions):
            x = model.teacher_x[model.teacher_y == k]
            ax.plot(np.arange(ch) + 0.08 * (k - 2.5), x.T, "o", color=f"C{k}", ms=2, alpha=0.5)
            ax.plot(np.arange(ch), x.mean(axis=0), "-", color=f"C{k}", label=name)
        ax.set(title=f"{arm} arm: teacher patterns x(n)", xlabel="channel", xticks=range(ch))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("x_l (eq. 1, sums to 1)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
