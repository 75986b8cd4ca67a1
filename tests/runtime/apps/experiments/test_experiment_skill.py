"""``teleimpedance experiment skill``: the whole learning-from-demonstration workflow in lockstep (the full
configuration: three demos of the sweep, about 35 s), with the acceptance figures of issue #12, and the same
demo recordings learned again through ``teleimpedance learn skill``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.experiments import EXPERIMENTS
from teleimpedance.runtime.apps.experiments.skill_exp import PAPER_TABLE1, Settings, run_experiment, write_plots
from teleimpedance.tasks.skill import Skill

KEYS = ("x_m", "y_m", "z_m", "stiffness")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    keep = tmp_path_factory.mktemp("skill")
    report, artefacts = run_experiment(Settings(keep=str(keep)))
    return report, artefacts, keep


def test_table1_meets_the_acceptance_figures(run):
    report, _, _ = run
    t1 = report["table1"]
    assert set(t1) == set(KEYS) and report["paper_table1"] == PAPER_TABLE1
    for axis in ("x_m", "y_m", "z_m"):
        assert 0 < t1[axis] <= 0.035, (axis, t1)
    for axis in ("x_m", "z_m"):
        assert t1[axis] <= 3 * PAPER_TABLE1[axis], (axis, t1)
    assert 0 < t1["stiffness"] <= 0.037
    s = report["start_activation"]
    assert s["paper"] == 0.1502 and 0.05 <= s["learned"] <= 0.25
    # the demos start at different stiffness, as in the paper's Fig. 8d (0.406, 0.134, 0.011)
    np.testing.assert_allclose(s["demos"], [0.406, 0.134, 0.011], atol=0.06)
    assert all(report["claims"].values()), report["claims"]


def test_lwr_after_dtw_beats_linear_time_normalisation(run):
    report, _, _ = run
    dtw, linear = report["alignment"]["dtw"], report["alignment"]["linear"]
    assert set(dtw) == set(linear) == set(KEYS)
    assert report["alignment_normalised_error"]["dtw"] < report["alignment_normalised_error"]["linear"]
    assert dtw["y_m"] < linear["y_m"] and dtw["stiffness"] < linear["stiffness"]  # the stroke axis and ā


def test_demos_differ_in_timing_and_the_replay_ran_without_faults(run):
    report, _, _ = run
    durations = [d["duration_s"] for d in report["demos"]]
    assert len(durations) == 3 and max(durations) - min(durations) > 0.3  # each with its own timing
    assert report["replay"]["switches"] == 0 and report["replay"]["saturated_steps"] == 0
    assert report["model"]["bandwidth_s2"] > 0 and report["model"]["bandwidth_cv"]["score"]
    paper = report["paper_bandwidth"]  # ϑ = 2 s² (the paper's value read as s²) smooths the strokes away
    assert paper["alignment"]["y_m"] > 3 * report["alignment"]["dtw"]["y_m"]
    json.dumps(report)  # the report is plain JSON


def test_plots_and_the_learn_command_on_the_same_recordings(run, tmp_path):
    report, artefacts, keep = run
    paths = write_plots(report, artefacts, tmp_path / "plots")
    names = {p.name for p in paths}
    assert {"demos_raw.png", "demos_aligned.png", "learned.png", "replay.png", "bandwidth_cv.png"} <= names
    assert all(p.stat().st_size > 10_000 for p in paths)
    spans = artefacts["skill"].metadata["inputs"]  # demo0.mcap@1.5:11.6 …: the marked spans
    args = [str(keep / s) for s in spans]
    assert (
        main(["learn", "skill", "--demos", *args, "--out", str(tmp_path / "out"), "--json", str(tmp_path / "l.json")])
        == 0
    )
    again = Skill.load(tmp_path / "out" / "skill.npz")
    t = np.linspace(0, again.duration, 50)
    np.testing.assert_allclose(again.predict(t), artefacts["skill"].predict(t), atol=1e-12)
    meta = json.loads((tmp_path / "l.json").read_text())
    assert len(meta["inputs"]["sha256"]) == 3 and all(len(h) == 64 for h in meta["inputs"]["sha256"].values())
    assert meta["bandwidth_s2"] == report["model"]["bandwidth_s2"]


def test_listed_and_bad_options_are_usage_errors(capsys):
    assert "skill" in EXPERIMENTS and "elm" in EXPERIMENTS
    assert main(["experiment", "skill", "--demos", "1"]) == 2
    assert "--demos must be an integer from 2 to 50" in capsys.readouterr().err
