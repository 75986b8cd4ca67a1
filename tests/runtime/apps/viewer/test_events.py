"""Events are said once, on a change, at the message's receive time."""

from __future__ import annotations

from teleimpedance.runtime.apps.viewer.events import OVERRUN_EVERY_NS, EventDetector
from teleimpedance.runtime.transport import wire

S = 1_000_000_000
Z6 = (0.0,) * 6


def state(**kw) -> wire.HandStateMsg:
    return wire.HandStateMsg(Z6, Z6, Z6, **kw)


def texts(det: EventDetector) -> list[tuple[int, str, str]]:
    events, _ = det.take()
    return [(e.t_ns, e.level, e.text) for e in events]


def test_the_follower_mode_is_said_when_it_changes_and_becomes_a_lane():
    det = EventDetector()
    safe = dict(mode=wire.FollowerMode.SAFE, safe_reason=wire.SafeReason.NO_COMMAND_YET)
    det.follower_state(1, state(**safe))
    det.follower_state(2, state(**safe))  # no change: nothing
    det.follower_state(3, state(mode=wire.FollowerMode.ACTIVE, safe_reason=wire.SafeReason.NONE))
    det.follower_state(4, state(mode=wire.FollowerMode.SAFE, safe_reason=wire.SafeReason.STALE, watchdog_trips=1))
    events, modes = det.take()
    assert [(e.t_ns, e.level, e.text) for e in events] == [
        (1, "WARN", "follower safe (no command yet)"),
        (3, "INFO", "follower safe (no command yet) → active"),
        (4, "WARN", "follower active → safe (stale)"),
        (4, "WARN", "follower watchdog tripped (total 1)"),
    ]
    assert [(m.t_ns, m.entity, m.state) for m in modes] == [
        (1, "modes/follower", "safe (no command yet)"),
        (3, "modes/follower", "active"),
        (4, "modes/follower", "safe (stale)"),
    ]


def test_a_watchdog_trip_is_said_with_its_total_and_a_restarted_counter_is_not():
    det = EventDetector()
    det.follower_state(1, state(watchdog_trips=2))  # the first value: a state, not an event
    det.follower_state(2, state(watchdog_trips=3))
    det.follower_state(3, state(watchdog_trips=0))  # the follower restarted
    det.follower_state(4, state(watchdog_trips=1))
    trips = [t for t in texts(det) if "watchdog" in t[2]]
    assert trips == [
        (2, "WARN", "follower watchdog tripped (total 3)"),
        (4, "WARN", "follower watchdog tripped (total 1)"),
    ]


def test_contact_onsets_and_releases_name_the_fingers():
    det = EventDetector()
    det.follower_state(1, state(contact=0))
    det.follower_state(2, state(contact=0b01000))  # bit 3: index
    det.follower_state(3, state(contact=0b11000))  # index and thumb
    det.follower_state(4, state(contact=0))
    said = [t[2] for t in texts(det) if "contact" in t[2]]
    assert said == ["contact: index", "contact: index, thumb", "contact released"]


def test_vibration_events_are_said_per_location_when_its_counter_moves():
    det = EventDetector()
    counts = [0] * wire.N_VIB
    det.feedback(1, wire.FeedbackMsg((0.0,) * 5, vib_count=tuple(counts)))
    counts[1] = 1
    amp = [0.0] * wire.N_VIB
    amp[1] = 0.6
    det.feedback(2, wire.FeedbackMsg((0.0,) * 5, vib_count=tuple(counts), vib_amplitude=tuple(amp)))
    det.feedback(3, wire.FeedbackMsg((0.0,) * 5, vib_count=tuple(counts), vib_amplitude=tuple(amp)))
    assert texts(det) == [(2, "INFO", "vibration at index_tip (amplitude 0.60)")]


def test_overruns_are_said_at_most_once_a_second_with_how_many():
    det = EventDetector()
    det.follower_state(0, state(overruns=5))  # the first value: no event
    for k in range(1, 11):  # one more overrun every 0.2 s
        det.follower_state(k * S // 5, state(overruns=5 + k))
    said = [t for t in texts(det) if "overran" in t[2]]
    assert [t[0] for t in said] == [S // 5, S // 5 + OVERRUN_EVERY_NS]
    assert said[0][2] == "follower loop overran 1× (total 6)"
    assert said[1][2] == "follower loop overran 5× (total 11)"


def test_the_master_mode_presence_and_control_mode():
    det = EventDetector()
    det.status(1, "master", wire.StatusMsg(role=wire.Role.MASTER, mode=wire.MasterMode.RUNNING))
    det.status(2, "master", wire.StatusMsg(role=wire.Role.MASTER, mode=wire.MasterMode.ERROR))
    det.presence(3, "master", True)
    det.presence(4, "master", True)
    det.presence(5, "master", False)
    det.command(6, wire.HandCommandMsg(Z6, mode=wire.ControlMode.ADAPTIVE_IMPEDANCE))
    det.command(7, wire.HandCommandMsg(Z6, mode=wire.ControlMode.ADAPTIVE_IMPEDANCE))
    assert texts(det) == [
        (1, "INFO", "master running"),
        (2, "ERROR", "master running → error"),
        (3, "INFO", "master joined"),
        (5, "WARN", "master left"),
        (6, "INFO", "master commands adaptive impedance (FL-DCP)"),
    ]
