"""Wire messages in, Rerun entities out: what the viewer logs, read back from a Rerun file.

Every test drives a real :class:`RigView` with encoded payloads (the way zenoh or an MCAP file hands them over)
into a real Rerun recording saved to a file, and reads that file back."""

from __future__ import annotations

import json
import math

import pytest
import rerun as rr
from rerun.chunk import RrdReader

from teleimpedance.runtime.apps.recorder import McapSink
from teleimpedance.runtime.apps.viewer.playback import feed_recording, payload_from_json
from teleimpedance.runtime.apps.viewer.rig_view import CONTACT_N, RigView
from teleimpedance.runtime.transport import wire
from tests.runtime.apps.viewer.conftest import read_rrd

T0 = 1_790_000_000_000_000_000  # ns since the epoch: a wall-clock receive time
MS = 1_000_000
RIG = "teleimpedance/r1"


def encode(msg, seq: int, send_ns: int = 0, source: int = 7) -> bytes:
    return wire.encode(msg, source=source, seq=seq, send_ns=send_ns)


def hand_state(i: int, **kw) -> wire.HandStateMsg:
    forces = (0.01 * i, 0.2, 0.0, 0.5, 1.0, 0.0)
    positions = (0.1, 0.2, 0.3, 0.4 + 0.001 * i, 0.5, 0.6)
    return wire.HandStateMsg(positions, (0.0,) * 6, forces, **kw)


def open_view(tmp_path, name="v.rrd", **kw) -> tuple[RigView, rr.RecordingStream, object]:
    rec = rr.RecordingStream("test")
    path = tmp_path / name
    rec.save(path)
    return RigView(rec, **kw), rec, path


def close(rec) -> None:
    rec.flush()
    rec.disconnect()


def timed(rows: list[dict]) -> list[tuple[int, list]]:
    return [(r["time"], r["Scalars:scalars"]) for r in rows if r.get("time") is not None]


def test_hand_states_become_force_position_and_identification_series_at_their_receive_times(tmp_path):
    view, rec, path = open_view(tmp_path)
    for i in range(40):
        f_ref = (1.5,) * 6 if i >= 20 else None  # identified after 20 states
        msg = hand_state(i, f_ref=f_ref, k_ref=(3.0,) * 6 if f_ref else None)
        assert view.write_sample(f"{RIG}/follower/state", encode(msg, i + 1), T0 + i * 5 * MS)
        if i % 10 == 9:
            view.flush()
    close(rec)
    rows = read_rrd(path)
    forces = timed(rows["/forces/fingertip"])
    assert [t for t, _ in forces] == [T0 + i * 5 * MS for i in range(40)]
    assert forces[7][1] == pytest.approx([0.07, 0.2, 0.0, 0.5, 1.0], abs=1e-6)  # little .. thumb, float32 on the wire
    measured = timed(rows["/positions/measured"])
    assert measured[-1][1] == pytest.approx([0.1, 0.2, 0.3, 0.439, 0.5, 0.6], abs=1e-6)
    f_r = timed(rows["/identification/F_r"])  # live: sent when it changes (it holds through a grasp)
    assert [t for t, _ in f_r] == [T0, T0 + 19 * 5 * MS, T0 + 20 * 5 * MS]  # a step: the old value to the change
    assert all(math.isnan(v) for v in f_r[0][1] + f_r[1][1]) and f_r[2][1] == pytest.approx([1.5] * 5)
    contact = timed(rows["/forces/contact"])  # a constant line, sampled every half second of stream time
    assert contact[0] == (T0, [CONTACT_N]) and len(contact) == 1
    styles = next(r for r in rows["/forces/fingertip"] if r.get("SeriesLines:names"))
    assert styles["SeriesLines:names"] == ["little", "ring", "middle", "index", "thumb"]
    assert view.summary()["device"] == "hand" and view.summary()["messages"] == 40
    assert len(RrdReader(path).blueprints()) == 1  # the hand layout was sent with the first state


def test_the_3d_hand_is_posed_at_most_pose_hz_and_a_touching_fingertip_turns_hot(tmp_path):
    view, rec, path = open_view(tmp_path, pose_hz=20.0)
    for i in range(200):  # 1 s of states at 200 Hz
        view.write_sample(f"{RIG}/follower/state", encode(hand_state(i), i + 1), T0 + i * 5 * MS)
    view.flush()
    close(rec)
    rows = read_rrd(path)
    capsules = [r for r in rows["/follower/model/capsules"] if "time" in r]
    assert len(capsules) == view.poses == 20  # every 50 ms of stream time
    static = [r for r in rows["/follower/model/capsules"] if "time" not in r]
    assert len(static[0]["Capsules3D:lengths"]) == 10  # 4 fingers × 2 phalanges + 2 thumb phalanges
    green = [(c >> 16) & 0xFF for c in capsules[-1]["Capsules3D:colors"]]  # RGBA packed as 0xRRGGBBAA
    # capsule order: little prox, little dist, ring prox, ring dist, middle .., index .., thumb prox, thumb dist.
    # The last state's forces: little 1.99 N, ring 0.2, middle 0, index 0.5, thumb 1.0; a hot tip loses green.
    base = green[0]
    assert green[4] == green[5] == base  # the middle fingertip reads 0 N: the model's own grey
    assert green[1] < green[9] < green[7] < green[3] < base  # 1.99 N hottest, then 1.0, 0.5, 0.2 (≥ 0.15 N)


def test_a_payload_that_does_not_decode_is_counted_and_dropped(tmp_path):
    view, rec, _ = open_view(tmp_path)
    assert not view.write_sample(f"{RIG}/follower/state", b"TI\x01\x02 not a state", T0)
    assert not view.write_sample(f"{RIG}/follower/state", encode(wire.PingMsg(), 1), T0)  # another type
    assert not view.write_sample("someone/else/key", b"x", T0)
    assert view.write_sample(f"{RIG}/follower/state", encode(hand_state(0), 1), T0)
    view.flush()
    close(rec)
    s = view.summary()
    assert s["keys"][f"{RIG}/follower/state"] == {"messages": 1, "invalid": 2}
    assert s["foreign"] == 1


def test_the_live_lag_is_the_clock_at_hand_over_minus_the_send_time(tmp_path):
    now = {"ns": 0}
    view, rec, path = open_view(tmp_path, lag_clock=lambda: now["ns"])
    for i in range(10):
        view.write_sample(f"{RIG}/follower/state", encode(hand_state(i), i + 1, send_ns=1_000 * MS + i * 5 * MS), T0)
    now["ns"] = 1_000 * MS + 60 * MS  # handed over 60 ms after the first state was sent
    view.flush()
    view.flush()  # the lag series itself goes out with the next batch
    close(rec)
    lag = view.summary()["lag_ms"]
    assert lag["count"] == 10
    assert lag["max"] == pytest.approx(60.0, abs=0.1) and lag["p50"] == pytest.approx(40.0, abs=5.1)
    values = [v[0] for _, v in timed(read_rrd(path)["/latency/viewer"])]
    assert values == pytest.approx([60.0 - 5.0 * i for i in range(10)])


def test_an_arm_rig_shows_the_arm_its_target_stiffness_and_emg(tmp_path):
    import mujoco

    from teleimpedance.runtime.apps.viewer.geometry import arm_model

    model = arm_model()
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    mujoco.mj_forward(model, d)
    site = model.site("ee").id
    pos, rot = tuple(d.site_xpos[site]), tuple(map(tuple, d.site_xmat[site].reshape(3, 3)))
    view, rec, path = open_view(tmp_path)
    k = (800.0, 800.0, 800.0, 30.0, 30.0, 30.0)
    state = wire.ArmStateMsg(pos, rot, (0.0,) * 6, (0.0, 0.0, 4.0, 0, 0, 0), k, mode=wire.FollowerMode.ACTIVE)
    view.write_sample(f"{RIG}/follower/arm_state", encode(state, 1), T0)
    view.write_sample(f"{RIG}/master/arm_command", encode(wire.ArmCommandMsg(pos, k, activation=0.4), 1), T0 + MS)
    view.write_sample(f"{RIG}/master/emg_stiffness", encode(wire.EmgStiffnessMsg(0.4, k), 1), T0 + 2 * MS)
    view.flush()
    close(rec)
    rows = read_rrd(path)
    assert view.summary()["device"] == "arm"
    assert timed(rows["/arm/stiffness/applied"]) == [(T0, [800.0, 800.0, 800.0])]
    assert timed(rows["/arm/stiffness/commanded"])[0][1] == [800.0, 800.0, 800.0]
    assert timed(rows["/emg/activation"])[0][1] == pytest.approx([0.4])
    assert timed(rows["/arm/wrench/force"])[0][1] == [0.0, 0.0, 4.0]
    assert "/follower/model/capsules" in rows and "/follower/target" in rows


def test_a_recording_in_either_encoding_shows_the_same(tmp_path):
    payloads = []
    for i in range(30):
        payloads.append((f"{RIG}/follower/state", encode(hand_state(i, k_s=(2.0,) * 6), i + 1), T0 + i * 5 * MS))
        cmd = wire.HandCommandMsg((0.3,) * 6, mode=wire.ControlMode.ADAPTIVE_IMPEDANCE, max_forces=(4.0,) * 6)
        payloads.append((f"{RIG}/master/command", encode(cmd, i + 1, source=9), T0 + i * 5 * MS + MS))
    status = wire.StatusMsg(role=wire.Role.FOLLOWER, rtt_p50=250.0, rtt_p99=900.0)  # age_*: NaN (no samples yet)
    payloads.append((f"{RIG}/follower/status", encode(status, 1), T0 + 200 * MS))
    series = {}
    for encoding in ("wire", "json"):
        sink = McapSink(tmp_path / f"{encoding}.mcap", encoding)
        for key, payload, t in payloads:
            assert sink.write_sample(key, payload, t)
        sink.write_presence("r1", "master", True, T0)
        sink.close()
        view, rec, path = open_view(tmp_path, f"{encoding}.rrd", live=False)
        summary = feed_recording(tmp_path / f"{encoding}.mcap", view)
        close(rec)
        assert summary["read"] == len(payloads) + 1 and summary["problem"] is None and summary["bad_json"] == 0
        rows = read_rrd(path)
        series[encoding] = {
            e: timed(r)
            for e, r in rows.items()
            if e.startswith(("/forces", "/positions", "/identification", "/latency"))
        }
        assert any(e.get("TextLog:text") == ["master joined"] for e in rows["/events"])
    assert json.dumps(series["wire"]) == json.dumps(series["json"])  # the same values, NaN (not identified) too
    assert series["wire"]["/latency/follower"][0][1][:2] == pytest.approx([0.25, 0.9])


def test_json_messages_turn_back_into_their_wire_payloads():
    msgs = [
        wire.HandStateMsg((0.1,) * 6, (0.2,) * 6, (0.3,) * 6, f_ref=(1.0, math.nan, 2.0, 3.0, 4.0, 5.0)),
        wire.HandCommandMsg((0.5,) * 6, speeds=(1.0,) * 6),
        wire.ArmStateMsg((0.4, 0, 0.1), ((1, 0, 0), (0, 1, 0), (0, 0, 1)), (0,) * 6, (0,) * 6, (300.0,) * 6),
        wire.StatusMsg(role=wire.Role.MASTER),
    ]
    for m in msgs:
        payload = encode(m, 3, send_ns=42)
        d = wire.message_dict(*wire.decode_any(payload))
        assert payload_from_json(d) == payload


def test_a_recording_cut_short_is_read_as_far_as_it_goes(tmp_path):
    sink = McapSink(tmp_path / "full.mcap")
    for i in range(500):
        sink.write_sample(f"{RIG}/follower/state", encode(hand_state(i), i + 1), T0 + i * 5 * MS)
    sink.close()
    data = (tmp_path / "full.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    view, rec, _ = open_view(tmp_path)
    summary = feed_recording(tmp_path / "cut.mcap", view)
    close(rec)
    assert summary["problem"] is not None and summary["problem"].startswith(f"read {summary['read']} messages")
    assert view.summary()["messages"] == summary["read"]


def test_live_plots_keep_one_sample_per_period_and_the_lag_of_every_state(tmp_path):
    view, rec, path = open_view(tmp_path, series_hz=50.0, lag_clock=lambda: 0)
    for i in range(100):  # 0.5 s at 200 Hz
        view.write_sample(f"{RIG}/follower/state", encode(hand_state(i), i + 1), T0 + i * 5 * MS)
        view.write_sample(f"{RIG}/master/command", encode(wire.HandCommandMsg((0.1,) * 6), i + 1), T0 + i * 5 * MS)
    view.flush()
    close(rec)
    rows = read_rrd(path)
    assert [t for t, _ in timed(rows["/forces/fingertip"])] == [T0 + k * 20 * MS for k in range(25)]
    assert len(timed(rows["/positions/commanded"])) == 25
    assert view.lag.count == 100  # measured for every state, plotted or not


def test_a_short_hold_of_the_identified_figures_draws_a_segment_not_a_lone_point(tmp_path):
    view, rec, path = open_view(tmp_path)
    for i in range(60):  # identified from 10 to 40 (0.15 s, shorter than the once-a-second repeat), NaN after
        msg = hand_state(i, f_ref=(2.0,) * 6 if 10 <= i < 40 else None)
        view.write_sample(f"{RIG}/follower/state", encode(msg, i + 1), T0 + i * 5 * MS)
    view.flush()
    close(rec)
    f_r = timed(read_rrd(path)["/identification/F_r"])
    held = [t for t, v in f_r if v[0] == pytest.approx(2.0)]
    assert held == [T0 + 10 * 5 * MS, T0 + 39 * 5 * MS]  # from identification to the last state that had it
