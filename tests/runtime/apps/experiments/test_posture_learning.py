"""Learning from tracked demonstrations: lockstep trials of teleoperation by posture recorded as MCAP (the
daemons' tasks in one process), their engaged spans as joint demos, DTW + ELM through ``teleimpedance learn
motion``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleimpedance.hal_sim.skeleton import teach_script
from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.demos import DemoError, DemoSource, load_joint_demos, load_skeleton_demos
from teleimpedance.runtime.apps.experiments.posture import record_trial, record_trials


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    return record_trials(tmp_path_factory.mktemp("posture"), 4, seed=2)


def test_a_trial_switches_on_and_off_at_the_scripted_sequences_scaled_in_time(tmp_path):
    script = teach_script()
    for scale in (0.8, 1.25):
        r = record_trial(tmp_path / f"t{scale}.mcap", time_scale=scale, seed=5)
        assert [e for _, e in r.events] == ["on", "off"]
        for (t, _), (t_script, _) in zip(r.events, script.events, strict=True):
            assert scale * t_script < t < scale * t_script + 0.5
        assert r.frames == pytest.approx(30 * r.duration_s, abs=2)


def test_each_engaged_span_is_a_demo_of_the_robots_measured_joints(trials):
    demos = load_joint_demos([str(trials[0].path.parent)])
    assert len(demos) == 4 and [d.source for d in demos] == [f"trial_{k:02d}.mcap#1" for k in range(4)]
    for d, r in zip(demos, trials, strict=True):
        (t_on, _), (t_off, _) = r.events
        assert d.t[-1] == pytest.approx(t_off - t_on, abs=0.1)  # the span of control on
        assert d.names[:3] == ("right_base_yaw", "right_shoulder_pitch", "right_elbow_pitch") and d.rows.shape[1] == 6
        assert np.ptp(d.rows[:, 2]) > 1.0  # the elbow moved: from the arm's home to the operator's push-down
    assert len({d.rows.shape[0] for d in demos}) > 1  # different durations: what DTW aligns
    both = load_joint_demos([str(trials[1].path)], "both")[0]
    angles = load_joint_demos([str(trials[1].path)], "angles")[0]
    assert both.rows.shape[1] == 12 and angles.rows.shape[1] == 12 and angles.names[0] == "human_left_shoulder_pitch"


def test_a_recording_without_control_on_is_refused(trials, tmp_path):
    with pytest.raises(DemoError, match="span of control on"):
        load_skeleton_demos(DemoSource(trials[0].path, 0.0, 0.5))


def test_learn_motion_elm_on_skeleton_recordings(trials, tmp_path):
    folder = trials[0].path.parent
    out = tmp_path / "motion.npz"
    report = tmp_path / "report.json"
    code = main(["learn", "motion", "--model", "elm", "--demos", str(folder), "--out", str(out), "--json", str(report)])
    assert code == 0 and out.exists()
    meta = json.loads(report.read_text())
    assert meta["hidden"] == 12 and meta["joints"][0] == "right_base_yaw"
    assert len(meta["inputs"]["demos"]) == 4
    assert sorted(meta["inputs"]["sha256"]) == [f"trial_{k:02d}.mcap" for k in range(4)]
    assert all(len(h) == 64 for h in meta["inputs"]["sha256"].values())  # each recording's SHA-256
    assert np.isfinite(meta["rms_rad"]) and np.isfinite(meta["train_rms"])
