"""benchmarks/bench_demo.py's figures from a demo summary and /proc, and the rule that every per-task benchmark
reports its cold figure beside the hot one through the shared helper."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time

import pytest

from tests.conftest import REPO_ROOT

_spec = importlib.util.spec_from_file_location("bench_demo", REPO_ROOT / "benchmarks" / "bench_demo.py")
bench_demo = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_demo)

#: Benchmarks that time a whole loop or the whole demo, not a task's call: no hot/cold per call applies.
WHOLE_LOOP = {"bench_scheduler.py", "bench_viewer.py", "bench_demo.py", "bench_physics_process.py"}


def summary() -> dict:
    def loop(ticks, overruns, skipped, p99):
        return {
            "tick": {"rate_hz": 1000.0, "exec_p99_us": p99},
            "_loop": {"ticks": ticks, "overruns": overruns, "skipped_periods": skipped, "missed_deadlines": 10},
        }

    return {
        "ok": True,
        "timing": {"follower": loop(19_000, 19, 1_000, 480.0), "master": loop(20_000, 0, 0, 250.0)},
        "latency_ms": {"one_way_p50": 0.3, "one_way_p99": 1.2, "command_age_p50": 0.34, "command_age_p99": 1.3},
        "pids": {"follower": 11, "master": 12, "recorder": 13},
        "rt": {"follower": ["SCHED_FIFO: applied — priority 80", "mlockall: not applied — refused (enable: x)"]},
    }


def test_figures_from_a_summary():
    f = bench_demo.figures(summary(), {11: 40.0, 12: 20.0, 13: 5.0, 10: 9.0}, supervisor=10)
    assert f["follower_overrun_pct"] == pytest.approx(0.1) and f["master_overrun_pct"] == 0.0
    assert f["follower_loop_hz"] == pytest.approx(950.0) and f["master_loop_hz"] == 1000.0  # 1000 skipped of 20000
    assert (f["follower_tick_p99_us"], f["master_tick_p99_us"]) == (480.0, 250.0)
    assert f["follower_missed_per_min"] == pytest.approx(30.0)  # 10 late wake-ups in 20 000 periods (20 s)
    assert (f["one_way_p50_ms"], f["command_age_p99_ms"]) == (0.3, 1.3)
    assert (f["cpu_follower_pct"], f["cpu_master_pct"], f["cpu_recorder_pct"], f["cpu_supervisor_pct"]) == (
        40.0,
        20.0,
        5.0,
        9.0,
    )
    assert f["rt_applied"] == {"follower": 1}
    empty = bench_demo.figures({"ok": False}, {}, supervisor=1)  # a run that wrote no timing
    assert empty["follower_overrun_pct"] is None and empty["cpu_follower_pct"] is None


def test_medians_and_ranges_per_variant():
    runs = [{"variant": "rt", "ok": True, "follower_overrun_pct": v, "load_1min": 2.0} for v in (0.1, 0.0, 0.3)] + [
        {"variant": "no-rt", "ok": False, "follower_overrun_pct": None, "load_1min": 3.0}
    ]
    table = bench_demo.aggregate(runs, ["rt", "no-rt"])
    assert table["rt"]["follower_overrun_pct"] == "0.10 [0.00–0.30]" and table["rt"]["runs"] == "3/3"
    assert table["no-rt"]["follower_overrun_pct"] == "-" and table["no-rt"]["runs"] == "0/1"


def test_cpu_share_of_a_child_from_proc():
    busy = subprocess.Popen(
        [sys.executable, "-c", "import time\nend = time.time() + 2.5\nwhile time.time() < end: pass"]
    )
    idle = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(2.5)"])
    samplers = [bench_demo.CpuSampler(p.pid, interval_s=0.2).start() for p in (busy, idle)]
    busy.wait()
    idle.wait()
    time.sleep(0.3)
    (b,), (i,) = (list(s.stop().values()) for s in samplers)
    assert b > 20.0 and i < 5.0  # a spinning child uses a CPU (shared with other jobs); a sleeping one does not


def test_every_per_task_benchmark_reports_the_cold_figure_through_the_shared_helper():
    for path in sorted((REPO_ROOT / "benchmarks").glob("bench_*.py")):
        if path.name in WHOLE_LOOP:
            continue
        assert "runtime.apps.hot_cold import" in path.read_text(), f"{path.name} reports no cold figure"


def test_the_noalign_variant_is_the_shipped_demo_with_phase_alignment_off(tmp_path):
    import tomllib

    from teleimpedance.runtime.apps.config import load_rig

    path = bench_demo.rig_without_alignment(tmp_path)
    shipped = tomllib.loads((REPO_ROOT / "deploy" / "demo.toml").read_text())
    changed = tomllib.loads(path.read_text())
    assert changed["scheduler"].pop("phase_align") is False
    assert changed == shipped  # nothing else differs
    assert load_rig(str(path)).scheduler.phase_align is False
    assert load_rig(str(REPO_ROOT / "deploy" / "demo.toml")).scheduler.phase_align is True  # the default


def test_the_floor_variant_is_the_c_loop_with_its_own_loop_rate_and_stalls(tmp_path):
    import shutil

    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    exe = bench_demo.build_c_floor(tmp_path)
    got = bench_demo.run_floor(exe, seconds=1.0, load_us=100.0)
    # SCHED_FIFO needs root (CAP_SYS_NICE): without it the run is not the follower's setting, and says so
    assert isinstance(got["ok"], bool)
    assert 0.0 < got["follower_loop_hz"] <= 1000.0
    assert 0.0 <= got["follower_overrun_pct"] <= 100.0
    assert got["follower_missed_per_min"] >= 0.0
    # a load longer than the period overruns every tick and skips the next period: at most one tick per 2 ms
    slow = bench_demo.run_floor(exe, seconds=0.5, load_us=1500.0)
    assert slow["follower_overrun_pct"] == 100.0 and slow["follower_loop_hz"] <= 500.0 + 1e-6


def test_steal_is_read_from_proc_stat_and_never_decreases():
    a = bench_demo.steal_ticks()
    b = bench_demo.steal_ticks()
    assert 0 <= a <= b
