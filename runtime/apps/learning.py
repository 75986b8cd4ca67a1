"""What ``teleimpedance learn`` and the learning experiments share: plots of demonstrations and learned models,
the ELM node search, and the report of a fit.

Plots (matplotlib, Agg), as the papers show them:
- ``demos_raw.png``: each demo over its own time (Luo Fig. 7);
- ``demos_aligned.png``: the demos on the reference time base after DTW (Luo Fig. 8 a-d);
- ``learned.png``: the learned trajectory and stiffness (bold) over the aligned demos (Luo Fig. 9 a-d);
- ``bandwidth_cv.png``: the leave-one-demo-out score over ϑ (when it was searched);
- ``replay.png``: executed vs learned position during a replay;
- ``motion.png`` / ``node_search.png``: joint-space demos with the ELM reproduction (Kinect Fig. 14) and the
  reproduction error over the number of hidden nodes (Kinect §6.3).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

LABELS = ("x (m)", "y (m)", "z (m)", "stiffness ā")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(title: str, n: int = 4, labels: Sequence[str] = LABELS):
    plt = _plt()
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.9 * n + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, label in zip(axes, labels, strict=False):
        ax.set_ylabel(label)
    fig.suptitle(title)
    return plt, fig, axes


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def skill_plots(fit, demos, out_dir: Path, *, linear=None) -> list[Path]:
    """The Luo-style figures of one :class:`~teleimpedance.tasks.skill.SkillFit` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    plt, fig, axes = _panels("Demonstrations over their own time (before alignment)")
    for d in demos:
        for k, ax in enumerate(axes):
            ax.plot(d.t, d.rows[:, k], lw=0.9, label=d.source)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    paths.append(_save(plt, fig, out_dir / "demos_raw.png"))

    t = fit.times
    plt, fig, axes = _panels(f"Demonstrations after DTW (reference: demo {fit.reference})")
    for j, d in enumerate(fit.aligned):
        for k, ax in enumerate(axes):
            ax.plot(t, d[:, k], lw=0.9, label=demos[j].source if j < len(demos) else None)
    if linear is not None:
        for d in linear.aligned:
            for k, ax in enumerate(axes):
                ax.plot(t, d[:, k], lw=0.5, ls=":", color="0.5")
        axes[0].plot([], [], ls=":", color="0.5", label="linear time normalisation")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("reference time (s)")
    paths.append(_save(plt, fig, out_dir / "demos_aligned.png"))

    errors = fit.errors()["fit"]
    plt, fig, axes = _panels(f"Learned trajectory and stiffness ({fit.skill.kind}), bold, over the aligned demos")
    for d in fit.aligned:
        for k, ax in enumerate(axes):
            ax.plot(t, d[:, k], lw=0.7, color="0.6")
    for k, (ax, name) in enumerate(zip(axes, ("x_m", "y_m", "z_m", "a"), strict=True)):
        ax.plot(t, fit.fitted[:, k], lw=2.2, color="C2", label=f"learned (mean |error| vs demos {errors[name]:.4f})")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    paths.append(_save(plt, fig, out_dir / "learned.png"))

    if fit.cv:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.semilogx(fit.cv["bandwidth_s2"], fit.cv["score"], "o-")
        ax.axvline(fit.bandwidth, color="C3", ls="--", label=f"chosen ϑ = {fit.bandwidth:.3g} s²")
        ax.set(xlabel="ϑ (s²)", ylabel="leave-one-demo-out error (normalised)", title="LWR bandwidth")
        ax.legend(fontsize=8)
        paths.append(_save(plt, fig, out_dir / "bandwidth_cv.png"))
    return paths


def replay_plot(traces: dict, skill, table1: dict, out_dir: Path) -> Path:
    plt, fig, axes = _panels("Replay of the learned skill: executed (arm) vs learned (command)")
    for k, (ax, name) in enumerate(zip(axes[:3], ("x_m", "y_m", "z_m"), strict=True)):
        ax.plot(traces["t"], traces["target"][:, k], "k--", lw=0.8, label="learned P̂")
        ax.plot(traces["t"], traces["position"][:, k], lw=1.0, label=f"arm (mean |error| {table1[name]:.4f} m)")
        ax.legend(fontsize=7, loc="upper right")
    axes[3].plot(traces["t"], traces["a"], lw=1.0, label="ā̂ sent")
    axes[3].legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    return _save(plt, fig, out_dir / "replay.png")


# ------------------------------------------------------------------------------------------- motion (ELM)
def node_search(times, aligned, hidden: Sequence[int], seeds: Sequence[int], progress=None) -> dict[str, Any]:
    """RMS of the reproduction against the DTW mean for every L in ``hidden`` and every seed (Kinect §6.3)."""
    from teleimpedance.tasks.motion_ds import fit_motion

    rms = np.zeros((len(hidden), len(seeds)))
    for i, L in enumerate(hidden):
        for j, seed in enumerate(seeds):
            rms[i, j] = fit_motion(times, aligned, int(L), seed=int(seed)).rms
        if progress is not None:
            progress(i + 1, len(hidden))
    finite = np.where(np.isfinite(rms), rms, np.nan)
    mean = np.nanmean(finite, axis=1)
    diverged = (~np.isfinite(rms)).sum(axis=1)
    mean = np.where(diverged > 0, np.inf, mean)  # a seed that diverged makes that L unusable
    best = int(np.argmin(mean))
    return {
        "hidden_nodes": [int(h) for h in hidden],
        "rms_rad": [float(m) for m in mean],
        "rms_rad_by_seed": rms.tolist(),
        "diverged": [int(d) for d in diverged],
        "best_hidden_nodes": int(hidden[best]),
        "best_rms_rad": float(mean[best]),
    }


def motion_plots(search: dict, times, aligned, best_fit, names: Sequence[str], out_dir: Path, demos=None) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    paths = []
    fig, ax = plt.subplots(figsize=(7, 3.8))
    rms = np.array(search["rms_rad"])
    ax.semilogy(search["hidden_nodes"], np.where(np.isfinite(rms), rms, np.nan), "o-", ms=3)
    ax.axvline(search["best_hidden_nodes"], color="C3", ls="--", label=f"best L = {search['best_hidden_nodes']}")
    ax.set(
        xlabel="hidden nodes L",
        ylabel="reproduction RMS vs DTW mean (rad)",
        title="ELM node search (mean over seeds)",
    )
    ax.legend(fontsize=8)
    paths.append(_save(plt, fig, out_dir / "node_search.png"))

    d = aligned.shape[2]
    plt, fig, axes = _panels(
        f"Demos (DTW-aligned, grey) and the ELM reproduction, L = {best_fit.elm.n_hidden}",
        d,
        [f"{n} (rad)" for n in names],
    )
    for demo in aligned:
        for k, ax in enumerate(axes):
            ax.plot(times, demo[:, k], lw=0.5, color="0.65")
    for k, ax in enumerate(axes):
        ax.plot(times, best_fit.mean[:, k], "k--", lw=1.0, label="DTW mean")
        ax.plot(times, best_fit.reproduction[:, k], lw=2.0, color="C2", label="ELM: integrated ṡ = f(s)")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    paths.append(_save(plt, fig, out_dir / "motion.png"))
    if demos is not None:
        plt, fig, axes = _panels("Joint-space demonstrations over their own time", d, [f"{n} (rad)" for n in names])
        for demo in demos:
            for k, ax in enumerate(axes):
                ax.plot(demo.t, demo.rows[:, k], lw=0.6)
        axes[-1].set_xlabel("time (s)")
        paths.append(_save(plt, fig, out_dir / "motion_demos.png"))
    return paths


# ------------------------------------------------------------------------------------------- model files
def describe_inputs(demos, args: Sequence[str]) -> dict[str, Any]:
    """What a model file records of its inputs: the arguments, each demo's source, samples and the file's SHA-256."""
    import hashlib

    digests: dict[str, str] = {}
    files = []
    for d in demos:
        name = d.source.partition("@")[0].partition("#")[0]  # FILE@SPAN, FILE#N (a recording's N-th engaged span)
        files.append({"source": d.source, "samples": int(d.rows.shape[0]), "duration_s": float(d.t[-1])})
        digests.setdefault(name, "")
    for a in args:
        p = Path(str(a).partition("@")[0])
        for f in sorted(p.iterdir()) if p.is_dir() else [p]:
            if f.name in digests and f.is_file():
                digests[f.name] = hashlib.sha256(f.read_bytes()).hexdigest()
    return {"arguments": [str(a) for a in args], "demos": files, "sha256": digests}


MOTION_FORMAT = "teleimpedance-motion/1"


def save_motion(path: Path, fit, times, metadata: dict) -> Path:
    """A learned ``ṡ = f(s)`` (ELM weights, normalisation, start, time base) and its metadata, as ``.npz``."""
    import json

    path = path if path.suffix == ".npz" else path / "motion.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        format=np.array(MOTION_FORMAT),
        input_weights=fit.elm.input_weights,
        biases=fit.elm.biases,
        output_weights=fit.elm.output_weights,
        s_mean=fit.s_mean,
        s_scale=fit.s_scale,
        v_scale=fit.v_scale,
        start=fit.start,
        dt=np.array(fit.dt),
        times=np.asarray(times),
        reproduction=fit.reproduction,
        metadata=np.array(json.dumps(metadata, default=str)),
    )
    return path
