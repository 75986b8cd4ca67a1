"""The follower hand step: modes, identification → DCP → impedance, force ceiling, the scheduler task."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from teleimpedance.hal_sim.memory import MemoryGlove, MemoryHand
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import HandState
from teleimpedance.runtime.ports import FixedAuthority, Port
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.tasks.contact import HAND
from teleimpedance.tasks.dcp import Dcp, DcpParams
from teleimpedance.tasks.hand_control import HandControl, HandTarget
from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams
from teleimpedance.tasks.impedance import ImpedanceParams
from teleimpedance.tasks.vibrotactile import HAND_FINGER_LOCATION, ContactFeedback, GloveHaptics

MS = 1_000_000
LOWER = np.zeros(6)
UPPER = np.deg2rad([157.7, 157.7, 157.7, 157.7, 66.6, 75.0])


def pipeline(dcp, mode="adaptive", torque=True, **kw) -> HandPipeline:
    return HandPipeline(LOWER, UPPER, HandPipelineParams(mode=mode, **kw), torque_capable=torque, dcp=dcp)


def state(k: int, q=None, forces=None, v=None) -> HandState:
    z = np.zeros(6)
    return HandState(
        z.copy() if q is None else np.asarray(q, float),
        z.copy() if v is None else np.asarray(v, float),
        z.copy() if forces is None else np.asarray(forces, float),
        k * MS,
    )


# ---------------------------------------------------------------------------------------- position mode
def test_position_mode_filters_clips_and_holds_bad_targets(dcp):
    p = pipeline(dcp, "position")
    first = np.full(6, 0.5)
    r = p.update(state(0), first, 0, 1e-3)
    assert r.command.torques is None and r.command.max_forces is None
    assert r.command.positions == pytest.approx(first)  # the first target starts the filter, no transient
    target = np.array([1.0, 1.0, 1.0, 1.0, 9.0, -1.0])  # beyond the limits on the thumb DOFs
    out = [p.update(state(k), target, k * MS, 1e-3).command.positions.copy() for k in range(1, 101)]
    clipped = np.clip(target, LOWER, UPPER)
    tau = 1.0 / (2 * math.pi * 20.0)
    expected_after_8ms = clipped + (first - clipped) * math.exp(-8e-3 / tau)
    assert out[7] == pytest.approx(expected_after_8ms, abs=1e-12)
    assert out[-1] == pytest.approx(clipped, abs=1e-4)
    before = out[-1].copy()
    held = p.update(state(101), np.array([np.nan] * 6), 101 * MS, 1e-3).command.positions
    assert p.bad_targets == 1 and held == pytest.approx(before + (clipped - before) * (1 - math.exp(-1e-3 / tau)))


# ------------------------------------------------------------------------------------------ fixed mode
@pytest.mark.parametrize("period_s", [1e-3, 0.05, 0.3, 0.5, 1.0, 10.0])
def test_commanded_positions_never_pass_the_limits(dcp, period_s):
    """The low-pass q_f += a·(q_t − q_f) stays between clipped targets in exact arithmetic; with a gain near 1
    (a slow loop) its rounded value used to land an ulp past a limit (e.g. from 14 % of the stroke to the
    closed limit in one 0.5 s step). The command must lie in [lower, upper] at every step."""
    for start in np.linspace(0.0, 1.0, 101):
        for target in (UPPER, LOWER, UPPER + 1.0, LOWER - 1.0):
            p = pipeline(dcp, "position")
            p.update(state(0), LOWER + (UPPER - LOWER) * start, 0, 1e-3)
            for k in range(1, 4):
                q = p.update(state(k), target, k * MS, period_s).command.positions
                assert (q >= LOWER).all() and (q <= UPPER).all(), (start, q - np.clip(target, LOWER, UPPER))


def test_fixed_mode_torque_law(dcp):
    p = pipeline(dcp, "fixed")
    target = np.full(6, 0.4)
    for k in range(300):  # let the target filter settle: q̇_d → 0
        r = p.update(state(k, q=np.full(6, 0.1), v=np.full(6, 0.5)), target, k * MS, 1e-3)
    # K = 5 × 0.1 N·m/rad, D = 0.004 N·m·s/rad: τ = 0.5·0.3 + 0.004·(0 − 0.5) = 0.148 N·m
    assert r.command.torques == pytest.approx(np.full(6, 0.148), abs=1e-6)
    r = p.update(state(300, q=np.full(6, -3.0)), target, 300 * MS, 1e-3)
    assert r.command.torques == pytest.approx(np.full(6, 0.5))  # saturated at the torque limit


# --------------------------------------------------------------------------------------- adaptive mode
def contact_trace(n=3000, touch_ms=100, release_ms=2600, fingers=(0, 1, 2, 3, 4), level=3.0, slope=20.0):
    t = np.arange(n) * 1e-3
    f = np.clip((t - touch_ms * 1e-3) * slope, 0.0, level)
    f[t >= release_ms * 1e-3] = 0.0
    forces = np.zeros((n, 6))
    for i in fingers:
        forces[:, i] = f
    return forces


def test_adaptive_sequence_open_loop(dcp):
    """Forces pressed on four fingers (ring stays free), then released: fixed gain, identification after
    the 1 s window, K_s sliding from K_0 to K_r on the fingers in contact, the torque ceiling, and reset."""
    p = pipeline(dcp, "adaptive")
    forces = contact_trace(fingers=(0, 2, 3, 4), slope=10.0)
    target = np.full(6, 1.2)
    q = np.full(6, 0.6)
    log = []
    for k in range(forces.shape[0]):
        r = p.update(state(k, q=q, forces=forces[k]), target, k * MS, 1e-3)
        log.append((k, r.events, r.identified, r.F_r, r.K_r, r.k_s.copy(), r.command.torques.copy(), r.identification))
    onsets = [(k, e.finger) for k, events, *_ in log for e in events if e.kind == "onset"]
    onset_k = onsets[0][0]
    assert {f for _, f in onsets} == {0, 2, 3, 4, HAND}
    done = [(k, ident) for k, *_, ident in log if ident is not None]
    assert len(done) == 1 and done[0][0] == onset_k + 1000
    k_id, ident = done[0]
    assert ident.force_N == pytest.approx(3.0) and ident.rate_N_per_s == pytest.approx(10.0, rel=1e-6)
    f_r, k_r = p.identification.identifier.identify(3.0, 10.0)
    assert (ident.F_r, ident.K_r) == pytest.approx((f_r, k_r))
    # before identification: fixed gain everywhere, F_r unknown
    _, _, identified, F_r, _, k_s, torques, _ = log[k_id - 1]
    assert not identified and math.isnan(F_r) and (k_s == 5.0).all()
    # after: the contact fingers' K_s follows the DCP from K_0 to K_r; the free ring finger keeps K_0
    k_after = np.array([entry[5] for entry in log[k_id:2500]])
    steps = np.arange(1, k_after.shape[0] + 1) * 1e-3
    expected = np.clip(dcp.profile(5.0, k_r, steps / dcp.params.duration_s), k_r, 5.0)  # K_s stays in [K_r, K_0]
    for dof in (0, 2, 3, 4, 5):  # thumb rotation (5) follows the thumb (4)
        assert k_after[:, dof] == pytest.approx(expected, abs=1e-9)
    assert k_after.min() >= k_r and k_after.max() <= 5.0
    assert (k_after[:, 1] == 5.0).all()
    assert k_after[-1, 3] == pytest.approx(k_r, abs=1e-3)
    # the ceiling: closing torque of contact fingertips <= F_r·r; thumb rotation and the ring keep 0.5 N·m
    _, _, _, F_r, _, k_s, torques, _ = log[2500]
    arm = p.params.impedance.moment_arm_m
    assert F_r == pytest.approx(f_r)
    for dof in (0, 2, 3, 4):
        assert torques[dof] == pytest.approx(min(k_s[dof] * 0.1 * 0.6, F_r * arm))
    assert torques[1] == pytest.approx(0.5 * 0.6) and torques[5] == pytest.approx(k_s[5] * 0.1 * 0.6)
    # release: F_r forgotten, K back to K_0
    _, _, identified, F_r, K_r, k_s, _, _ = log[-1]
    assert not identified and math.isnan(F_r) and math.isnan(K_r) and (k_s == 5.0).all()


def _press_until_identified(p, fingers=(0, 2, 3, 4)):
    """Forces pressed on ``fingers`` under a fixed target and pose (ε = 0.6 rad) for 2.5 s (identified at about
    1.1 s); returns the per-step log of (identified, F_r, torques or max_forces, K_s) and the identifying step."""
    forces = contact_trace(n=2500, fingers=fingers, slope=10.0)
    log, k_id = [], None
    for k in range(forces.shape[0]):
        r = p.update(state(k, q=np.full(6, 0.6), forces=forces[k]), np.full(6, 1.2), k * MS, 1e-3)
        cmd = r.command.torques if r.command.torques is not None else r.command.max_forces
        log.append((r.identified, r.F_r, cmd.copy(), r.k_s.copy()))
        if r.identification is not None:
            k_id = k
    return log, k_id


@pytest.mark.parametrize("tc", [0.03, 0.01])
def test_the_adaptive_ceiling_falls_first_order_from_the_torque_in_effect(dcp, tc):
    """At identification the closing torque is K_0·ε = 0.3 N·m, well above F_r·r: the ceiling starts there and
    falls to F_r·r with the time constant (a torque that drops in one step lifts a fingertip off a stiff wall,
    docs/algorithms.md "Force ceiling"); thumb rotation and the free ring finger keep the plain limit."""
    p = pipeline(dcp, "adaptive", impedance=ImpedanceParams(ceiling_time_constant_s=tc))
    log, k_id = _press_until_identified(p)
    arm = 0.05
    before = log[k_id - 1][2]
    eps = np.minimum(1.2, UPPER) - 0.6  # the thumb bend's target is clipped at its 66.6° limit
    assert before == pytest.approx(0.5 * eps)  # the fixed gain: 5 × 0.1 N·m/rad × ε
    f_r = log[k_id][1]
    capped = 0
    for j in range(0, 300):
        _, _, torques, k_s = log[k_id + j]
        for dof in (0, 2, 3, 4):  # the DCP lowers K_s meanwhile: the torque is the smaller of K_s·ε and the ceiling
            ceiling = f_r * arm + (before[dof] - f_r * arm) * math.exp(-(j + 1) * 1e-3 / tc)
            assert torques[dof] == pytest.approx(min(k_s[dof] * 0.1 * eps[dof], ceiling), rel=1e-9), (j, dof)
            capped += k_s[dof] * 0.1 * eps[dof] > ceiling
        assert torques[1] == pytest.approx(0.3) and torques[5] < 0.5
    assert capped > 4 * 20  # the ceiling, not K_s, set the torque for at least the first 20 ms
    assert log[-1][2][3] == pytest.approx(min(log[-1][3][3] * 0.06, f_r * arm), rel=1e-6)


def test_a_zero_time_constant_is_the_ceiling_in_one_step(dcp):
    p = pipeline(dcp, "adaptive", impedance=ImpedanceParams(ceiling_time_constant_s=0.0))
    log, k_id = _press_until_identified(p)
    assert log[k_id - 1][2][3] == pytest.approx(0.3)
    assert log[k_id][2][3] == pytest.approx(log[k_id][1] * 0.05)


def test_a_finger_that_touches_after_identification_gets_the_ceiling_at_once(dcp):
    """Only the fingers pressing when the ceiling switches on ease into it; a finger whose contact begins later
    is capped at F_r·r from its onset (at 0.15 N it does not press against anything yet)."""
    p = pipeline(dcp, "adaptive")
    forces = contact_trace(n=3000, fingers=(3,), slope=10.0)
    late = np.clip((np.arange(3000) * 1e-3 - 1.5) * 10.0, 0.0, 3.0)  # the ring finger from 1.5 s
    forces[:, 1] = late
    onset_k, k_id = None, None
    for k in range(3000):
        r = p.update(state(k, q=np.full(6, 0.6), forces=forces[k]), np.full(6, 1.2), k * MS, 1e-3)
        if r.identification is not None:
            k_id = k
        if onset_k is None and any(e.finger == 1 and e.kind == "onset" for e in r.events):
            onset_k = k
            assert k_id is not None and onset_k > k_id + 300
            assert r.command.torques[1] == pytest.approx(min(r.k_s[1] * 0.1 * 0.6, r.F_r * 0.05))
            assert r.command.torques[1] < 0.3 - 0.05


def test_after_position_mode_the_ceiling_starts_at_its_target(dcp):
    """Position mode commands no torque, so there is none in effect to start from: a switch to adaptive after
    identification puts the ceiling at F_r·r at once."""
    p = pipeline(dcp, "position")
    forces = contact_trace(n=1500, fingers=(3,), slope=10.0)
    for k in range(1500):
        r = p.update(state(k, q=np.full(6, 0.6), forces=forces[k]), np.full(6, 1.2), k * MS, 1e-3)
    assert r.identified
    p.set_mode("adaptive")
    r = p.update(state(1500, q=np.full(6, 0.6), forces=forces[1499]), np.full(6, 1.2), 1500 * MS, 1e-3)
    assert r.command.torques[3] == pytest.approx(r.F_r * 0.05)


def test_the_force_limited_threshold_eases_into_its_cap_the_same_way(dcp):
    p = pipeline(dcp, "adaptive", torque=False)
    log, k_id = _press_until_identified(p, fingers=(3,))
    before = log[k_id - 1][2][3]
    assert before == pytest.approx(6.0)  # K_0·ε/r = 0.5·0.6/0.05
    f_r = log[k_id][1]
    for j in (0, 10, 30, 100):
        expected = f_r + (6.0 - f_r) * math.exp(-(j + 1) * 1e-3 / 0.03)
        assert log[k_id + j][2][3] == pytest.approx(expected, rel=1e-9), j
    assert log[-1][2][3] == pytest.approx(f_r, rel=1e-6)


def test_the_ceiling_time_constant_is_checked():
    for bad in (-0.01, math.inf, math.nan):
        with pytest.raises(ValueError, match="ceiling_time_constant_s"):
            ImpedanceParams(ceiling_time_constant_s=bad)


def test_torqueless_hand_gets_force_limited_position_commands(dcp):
    p = pipeline(dcp, "adaptive", torque=False)
    forces = contact_trace(fingers=(3,))
    target = np.full(6, 1.5)
    q = np.full(6, 0.5)
    caps = []
    for k in range(2000):
        r = p.update(state(k, q=q, forces=forces[k]), target, k * MS, 1e-3)
        assert r.command.torques is None
        caps.append(r.command.max_forces.copy())
        assert (r.command.speeds == 3.5).all()
    # before identification: K·ε/r = 0.5·1.0/0.05 = 10 N (the cap); after: the index finger capped at F_r
    assert caps[500][3] == pytest.approx(10.0, abs=1e-3)
    assert caps[-1][3] == pytest.approx(p.result.F_r)
    assert caps[-1][2] == pytest.approx(10.0, abs=1e-3)


def test_a_k0_below_k_r_ramps_the_adaptive_stiffness_up(dcp):
    """K_0 is configurable (our default 5 is the top of the K_r range, so K_s normally ramps down): with
    K_0 = fixed gain = 1.5 the pipeline presses at 1.5 before identification and then K_s rises to K_r along
    the DCP profile."""
    k0 = 1.5
    model = Dcp.from_sigmoid(DcpParams(k_initial=k0, k_demo_final=5.0))
    params = HandPipelineParams(mode="adaptive", dcp=model.params, impedance=ImpedanceParams(k_fixed=k0))
    p = HandPipeline(LOWER, UPPER, params, dcp=model)
    forces = contact_trace(fingers=(3,), slope=10.0)
    k_s, ident_k = [], None
    for k in range(2500):
        r = p.update(state(k, q=np.full(6, 0.6), forces=forces[k]), np.full(6, 1.2), k * MS, 1e-3)
        k_s.append(r.k_s[3])
        if r.identification is not None:
            ident_k = k
    k_r = p.result.K_r
    assert ident_k is not None and k_r > k0 + 1.0
    k_s = np.array(k_s)
    assert (k_s[:ident_k] == k0).all()
    steps = np.arange(1, k_s.size - ident_k + 1) * 1e-3
    expected = np.clip(model.profile(k0, k_r, steps / model.params.duration_s), k0, k_r)
    assert k_s[ident_k:] == pytest.approx(expected, abs=1e-9)
    assert k_s[-1] == pytest.approx(k_r, abs=1e-3) and k_s.min() >= k0 and k_s.max() <= k_r


def test_mode_switch_resets_the_dcp(dcp):
    p = pipeline(dcp, "adaptive")
    forces = contact_trace(fingers=(3,))
    for k in range(1500):
        r = p.update(state(k, forces=forces[k]), np.full(6, 1.0), k * MS, 1e-3)
    assert r.k_s[3] < 5.0
    p.set_mode("fixed")
    r = p.update(state(1500, forces=forces[1500]), np.full(6, 1.0), 1500 * MS, 1e-3)
    assert (r.k_s == 5.0).all() and r.identified  # identification survives the switch
    with pytest.raises(ValueError):
        p.set_mode("torque")


def test_inconsistent_parameters_are_refused():
    with pytest.raises(ValueError, match="k_initial"):
        HandPipelineParams(impedance=ImpedanceParams(k_fixed=3.0))
    with pytest.raises(ValueError):
        HandPipelineParams(mode="impedance")


# ------------------------------------------------------------------------------- closed loop on a plant
R_ARM = 0.05
Q_CONTACT = 0.6


def grasp(dcp, mode: str, k_obj: float, seconds: float = 2.5) -> tuple[float, float]:
    """Five fingers closing onto an object of stiffness k_obj (N/m) at the fingertips, 5 cm from the joint.
    Torque mode: I q̈ = τ − F·r − b q̇ (2 sub-steps per 1 ms control step); position mode: an ideal position
    servo (q = target). The operator closes to 0.6 rad past contact over 0.5 s. Returns (mean force over the
    last 0.5 s, F_r)."""
    p = pipeline(dcp, mode)
    inertia, viscous, sub = 2e-4, 1e-2, 2  # hal_sim's armature and joint damping
    q = np.zeros(6)
    qd = np.zeros(6)
    n = int(seconds * 1000)
    hist = []
    for k in range(n):
        t = k * 1e-3
        target = np.full(6, min(1.0, t / 0.5) * (Q_CONTACT + 0.6))
        f = k_obj * R_ARM * np.clip(q - Q_CONTACT, 0.0, None)
        f[5] = 0.0
        r = p.update(HandState(q.copy(), qd.copy(), f, k * MS), target, k * MS, 1e-3)
        if mode == "position":
            q = r.command.positions.copy()
            qd = np.zeros(6)
        else:
            tau = r.command.torques
            h = 1e-3 / sub
            for _ in range(sub):
                f_now = k_obj * R_ARM * np.clip(q - Q_CONTACT, 0.0, None)
                f_now[5] = 0.0
                qd += (tau - f_now * R_ARM - viscous * qd) / inertia * h
                q += qd * h
        hist.append(f[3])
    return float(np.mean(hist[-500:])), p.result.F_r


def test_closed_loop_force_ordering_and_ceiling(dcp):
    objects = {"sponge": 300.0, "soft_bottle": 1000.0, "hard_bottle": 4000.0}
    forces = {m: {o: grasp(dcp, m, k) for o, k in objects.items()} for m in ("position", "fixed", "adaptive")}
    for obj in objects:
        pos, fix, ada = forces["position"][obj][0], forces["fixed"][obj][0], forces["adaptive"][obj]
        assert pos > fix > ada[0], (obj, pos, fix, ada)
        assert ada[0] <= ada[1] + 0.05  # at or under F_r (static ceiling), small dynamic margin
    for mode in forces:
        values = [forces[mode][o][0] for o in objects]
        assert all(b >= a - 1e-9 for a, b in itertools.pairwise(values)), (mode, values)


# ------------------------------------------------------------------------------- the scheduler task
def run_task(torque: bool):
    clock = VirtualClock()
    hand = MemoryHand(clock=clock.now_ns)
    if not torque:
        hand.capabilities = frozenset({"position", "force_limited_position"})
    glove = MemoryGlove(clock=clock.now_ns)
    for dev in (hand, glove):
        dev.configure()
        dev.activate()
    authority = FixedAuthority()
    target = Port("target", HandTarget(np.full(6, 1.0), "adaptive"))
    pipeline = HandPipeline(
        hand.limits.lower,
        hand.limits.upper,
        HandPipelineParams(mode="adaptive"),
        torque_capable="torque" in hand.capabilities,
    )
    task = HandControl(hand, pipeline, target=target, authority=authority, clock=clock.now_ns)
    contact = ContactFeedback(task.result)  # every tick: a glove write per tick
    haptics = GloveHaptics(glove, contact.feedback, authority=authority, clock=clock.now_ns)
    results = []
    seen = task.result.reader()

    def record(now_ns, period_s):
        r = seen.take()
        results.append((r.events, r.contact.copy()))

    forces = contact_trace(n=2500, touch_ms=200, release_ms=2000, fingers=(1, 3))
    tick = {"k": 0}

    def physics(now_ns):  # the lockstep "simulator": next tick's fingertip forces
        tick["k"] += 1
        if tick["k"] < forces.shape[0]:
            hand.inject(forces=forces[tick["k"]])

    hand.inject(forces=forces[0])
    sched = Scheduler(1000.0, clock=clock)
    sched.add_task(task)
    sched.add_task(contact)
    sched.add_task(haptics)
    sched.add_task(record, name="record")
    sched.add_hook(physics)
    sched.run(cycles=2400)
    assert not authority.failures
    return hand, glove, task, forces, results


@pytest.mark.parametrize("torque", [True, False])
def test_task_on_the_scheduler_writes_every_tick_and_vibrates_once_per_onset(torque):
    hand, glove, task, forces, _results = run_task(torque)
    assert len(hand.sent) == 2400 and len(glove.sent) == 2400
    sent = hand.sent[-1500]
    if torque:
        assert sent.torques is not None and sent.max_forces is None
    else:
        assert sent.torques is None and sent.max_forces is not None
    pulses = [(k, loc) for k, cmd in enumerate(glove.sent) for loc in cmd.vibration]
    fn = np.convolve(forces[:, 3], np.ones(3) / 3)[: forces.shape[0]]
    cross = int(np.argmax(fn > 0.15))
    # ring and index touch together: one pulse each, in the period where F_n crosses 0.15 N
    assert sorted(pulses) == sorted([(cross, HAND_FINGER_LOCATION[1]), (cross, HAND_FINGER_LOCATION[3])])
    assert task.pipeline.identification.completed == 1


def test_update_is_fast_enough_for_1khz(dcp):
    """Generous bound; benchmarks/bench_hand_step.py measures the real figure."""
    p = pipeline(dcp, "adaptive")
    forces = contact_trace()
    states = [state(k, forces=forces[k]) for k in range(1500)]
    target = np.full(6, 1.0)
    times = []
    for k, s in enumerate(states):
        t0 = time.perf_counter()
        p.update(s, target, k * MS, 1e-3)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 1e-3
