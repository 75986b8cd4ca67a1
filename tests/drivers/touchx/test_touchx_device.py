"""TouchX through the real binding and device host against the stub libHD (compiled from C at test time)."""

from __future__ import annotations

import ctypes.util
import math
import os
import signal
import time

import numpy as np
import pytest

from teleimpedance.drivers.touchx import TouchX
from teleimpedance.hal_sim.stubs.build import build_stub
from teleimpedance.hal_sim.stubs.hd_control import HdStubControl
from teleimpedance.runtime.hal import DeviceFault, DeviceNotActive, DeviceUnavailable, InvalidSettings, create
from teleimpedance.runtime.hal import flags as F


@pytest.fixture(scope="module")
def lib():
    path = build_stub("hd")
    HdStubControl.check_layout(path)
    return str(path)


@pytest.fixture
def stub(tmp_path, monkeypatch):
    ctl = HdStubControl(tmp_path / "hd-control")
    ctl.block.nominal_max_force = 3.0
    for key, value in ctl.environ().items():
        monkeypatch.setenv(key, value)
    yield ctl
    ctl.close()


@pytest.fixture
def touchx(lib, stub):
    # Generous timeouts: a busy CI machine may pause this process for tens of ms.
    dev = TouchX(TouchX.Settings(library=lib, stale_timeout_s=0.3, force_timeout_s=1.0))
    yield dev
    dev.finalize()


def fresh(dev: TouchX, stub: HdStubControl, ticks: int = 3, timeout_s: float = 5.0):
    """A reading taken after ``ticks`` more servo ticks and once the host has published a state: the host writes
    its state after the stub's tick, so on a paused machine the stub's count can lead the first state."""
    stub.wait_ticks(ticks)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = dev._layout.state.read()
        if got is not None and got[1][0] != 0:  # tick 0: nothing published yet
            break
        time.sleep(0.001)
    return dev.read()


def test_pose_is_converted_to_metres_and_a_rotation_matrix(touchx, stub):
    # 90° about z, translation (12.5, -40, 80) mm, as OpenHaptics' column-major 4 × 4 (translation at 12..14).
    transform = [0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1, 0, 12.5, -40, 80, 1]
    stub.set_pose(position_mm=[12.5, -40.0, 80.0], velocity_mm_s=[100.0, 0.0, -50.0], transform=transform)
    touchx.configure()
    state = fresh(touchx, stub)
    np.testing.assert_allclose(state.position, [0.0125, -0.040, 0.080], rtol=0, atol=1e-15)
    np.testing.assert_allclose(state.velocity, [0.1, 0.0, -0.05], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(state.rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert abs(state.stamp_ns - time.monotonic_ns()) < 1e9
    stub.set_pose(position_mm=[-1.0, 2.0, -3.0])
    np.testing.assert_allclose(fresh(touchx, stub).position, [-0.001, 0.002, -0.003], atol=1e-15)


def test_buttons_are_the_hd_bitmask(touchx, stub):
    touchx.configure()
    for mask in (0b01, 0b10, 0b11, 0):
        stub.set_pose(buttons=mask)
        assert fresh(touchx, stub).buttons == mask


def test_reads_between_servo_ticks_are_flagged_stale(touchx, stub):
    touchx.configure()
    stub.wait_ticks(2)
    stub.block.stall = 1  # no new servo tick from here on
    time.sleep(0.005)
    first = touchx.read()
    second = touchx.read()
    assert first.flags & F.STALE == 0
    assert second.flags & F.STALE and second.stamp_ns == first.stamp_ns


def test_force_is_clamped_to_the_nominal_max_read_at_startup(touchx, stub):
    touchx.configure()
    assert touchx.max_force == 3.0 and touchx.info["nominal_max_force"] == 3.0
    touchx.activate()
    sent = touchx.write([3.0, 4.0, 0.0])  # 5 N, direction kept
    np.testing.assert_allclose(sent, [1.8, 2.4, 0.0])
    stub.wait_ticks(5)
    _, _, forces, _ = stub.forces()
    np.testing.assert_allclose(forces[-1], [1.8, 2.4, 0.0])
    sent = touchx.write([0.5, -1.0, 0.25])
    np.testing.assert_array_equal(sent, [0.5, -1.0, 0.25])
    stub.wait_ticks(5)
    np.testing.assert_allclose(stub.forces()[2][-1], [0.5, -1.0, 0.25])
    assert stub.block.exceeded_max_force == 0
    assert stub.block.force_output_enabled == 1


def test_max_force_setting_caps_below_the_nominal(lib, stub):
    dev = TouchX(TouchX.Settings(library=lib, max_force=2.0, force_timeout_s=1.0))
    try:
        dev.configure()
        dev.activate()
        np.testing.assert_allclose(dev.write([0.0, 0.0, -10.0]), [0.0, 0.0, -2.0])
        stub.wait_ticks(5)
        np.testing.assert_allclose(stub.forces()[2][-1], [0.0, 0.0, -2.0])
    finally:
        dev.finalize()


def test_nan_force_sends_zero_and_counts(touchx, stub):
    touchx.configure()
    touchx.activate()
    touchx.write([1.0, 0.0, 0.0])
    np.testing.assert_array_equal(touchx.write([np.nan, 0.0, 0.0]), [0.0, 0.0, 0.0])
    assert touchx.faults["command_rejected"] == 1
    stub.wait_ticks(5)
    np.testing.assert_array_equal(stub.forces()[2][-1], [0.0, 0.0, 0.0])


def test_comm_error_zeroes_forces_and_raises_device_unavailable(touchx, stub):
    touchx.configure()
    touchx.activate()
    touchx.write([1.0, 0.0, 0.0])
    stub.wait_ticks(5)
    assert stub.forces()[2][-1][0] == 1.0
    stub.inject_error(0x0302, internal=42)
    stub.wait_for(lambda: stub.block.inject_handled == stub.block.inject_seq, what="error injected")
    with pytest.raises(DeviceUnavailable) as info:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            touchx.read()
            touchx.write([1.0, 0.0, 0.0])  # keeps commanding a force: the host must ignore it
            time.sleep(0.002)
    assert "HD_COMM_ERROR" in str(info.value) and "0x0302" in str(info.value) and "internal 42" in str(info.value)
    assert touchx.state == "error"
    assert touchx.faults["HD_COMM_ERROR"] == 1
    with pytest.raises(DeviceNotActive):
        touchx.write([1.0, 0.0, 0.0])
    _, _, _, count = stub.forces()
    stub.wait_ticks(10)
    _, _, after, _ = stub.forces(since=count)
    assert len(after) >= 9 and not after.any()
    # configure() from the error state starts a fresh host; the device works again.
    touchx.configure()
    touchx.activate()
    touchx.write([0.0, 0.5, 0.0])
    stub.wait_ticks(5)
    np.testing.assert_allclose(stub.forces()[2][-1], [0.0, 0.5, 0.0])


def test_force_error_raises_device_fault(touchx, stub):
    touchx.configure()
    stub.inject_error(0x0203)
    stub.wait_for(lambda: stub.block.inject_handled == stub.block.inject_seq, what="error injected")
    stub.wait_ticks(3)
    with pytest.raises(DeviceFault, match="HD_EXCEEDED_MAX_VELOCITY"):
        touchx.read()
    assert touchx.state == "error"


def test_failed_init_is_a_typed_error_and_leaves_no_host(touchx, stub):
    stub.block.fail_init = 0x0302
    with pytest.raises(DeviceUnavailable) as info:
        touchx.configure()
    assert "hdInitDevice(HD_DEFAULT_DEVICE) failed" in str(info.value) and "HD_COMM_ERROR" in str(info.value)
    assert touchx.state == "error" and touchx._proc is None
    stub.block.fail_init = 0
    touchx.configure()
    assert touchx.state == "inactive"


def test_missing_library_names_the_setting_and_what_to_do(tmp_path):
    dev = TouchX(TouchX.Settings(library=str(tmp_path / "libHD.so")))
    with pytest.raises(DeviceUnavailable) as info:
        dev.configure()
    text = str(info.value)
    assert "`library`" in text and str(tmp_path / "libHD.so") in text and "install OpenHaptics" in text
    assert dev.state == "error"
    dev.finalize()


def test_library_without_hd_symbols_is_refused():
    dev = TouchX(TouchX.Settings(library=ctypes.util.find_library("m")))
    with pytest.raises(DeviceUnavailable, match="lacks hdInitDevice"):
        dev.configure()
    dev.finalize()


def test_stalled_servo_loop_becomes_unavailable(touchx, stub):
    touchx.configure()
    fresh(touchx, stub)
    stub.block.stall = 1
    time.sleep(0.01)
    touchx.read()  # may still see a tick that was in flight
    stale = touchx.read()
    assert stale.flags & F.STALE
    time.sleep(0.5)
    with pytest.raises(DeviceUnavailable, match="no servo tick"):
        touchx.read()
    assert touchx.state == "error"


def test_killed_host_becomes_unavailable(touchx, stub):
    touchx.configure()
    fresh(touchx, stub)
    os.kill(touchx._layout.host_pid, signal.SIGKILL)
    touchx._proc.wait(timeout=5)
    # the host may have published one more tick between the read above and the kill: that one is still new, so
    # the read that follows it returns it; every read after that finds no tick for longer than the stale timeout
    deadline = time.monotonic() + 5.0
    with pytest.raises(DeviceUnavailable, match="device host exited"):
        while time.monotonic() < deadline:
            time.sleep(0.5)
            touchx.read()


def _command_behind_the_hal(dev: TouchX, fx: float, fy: float, fz: float) -> None:
    """Put a force command in the shared block directly, as a corrupted or foreign writer could."""
    assert dev._layout is not None
    dev._layout.command.write(time.monotonic_ns(), fx, fy, fz)


def test_host_clamp_keeps_the_norm_within_the_nominal_max(touchx, stub):
    """The host's own clamp, the last one before HD_CURRENT_FORCE: these commands (3 N nominal) scale by
    3/|f| to a norm of 3.0000000000000004; what reaches the device must be at most 3 N, same direction."""
    touchx.configure()
    touchx.activate()
    for f in ([-5.313, 9.913, -0.595], [-8.719, 5.165, 1.822], [-0.545, 4.376, 7.576]):
        _command_behind_the_hal(touchx, *f)
        stub.wait_ticks(3)
        fx, fy, fz = stub.forces()[2][-1].tolist()
        assert math.sqrt(fx * fx + fy * fy + fz * fz) <= 3.0, f
        np.testing.assert_allclose([fx, fy, fz], np.array(f) * (3.0 / np.linalg.norm(f)), rtol=1e-12)
    assert stub.block.exceeded_max_force == 0


def test_host_zeroes_a_non_finite_command(touchx, stub):
    """A NaN or infinite component has a non-finite norm; scaling it by 0 would still send NaN."""
    touchx.configure()
    touchx.activate()
    for f in ((math.nan, 0.0, 0.0), (0.0, math.inf, 1.0), (-math.inf, 0.0, 0.0)):
        _command_behind_the_hal(touchx, 1.0, 0.0, 0.0)
        stub.wait_ticks(3)
        _command_behind_the_hal(touchx, *f)
        stub.wait_ticks(3)
        np.testing.assert_array_equal(stub.forces()[2][-1], [0.0, 0.0, 0.0])


def test_host_zeroes_a_stale_force_command(lib, stub):
    dev = TouchX(TouchX.Settings(library=lib, force_timeout_s=0.15))
    try:
        dev.configure()
        dev.activate()
        dev.write([0.0, 0.0, 1.0])
        stub.wait_ticks(5)
        assert stub.forces()[2][-1][2] == 1.0
        time.sleep(0.3)
        stub.wait_ticks(3)
        np.testing.assert_array_equal(stub.forces()[2][-1], [0.0, 0.0, 0.0])
        stub.wait_ticks(70)  # the host publishes its counters every 64 ticks
        assert dev.host_stats()["stale_commands"] == 1
        dev.write([0.0, 0.0, 1.0])
        stub.wait_ticks(3)
        assert stub.forces()[2][-1][2] == 1.0
    finally:
        dev.finalize()


def test_servo_runs_in_another_process_on_a_foreign_thread(touchx, stub):
    touchx.configure()
    fresh(touchx, stub)
    assert touchx._layout.host_pid not in (0, os.getpid())
    assert stub.block.callback_on_foreign_thread == 1
    assert stub.block.calls_outside_frame == 0  # every servo read is inside hdBeginFrame/hdEndFrame
    assert stub.block.frame_errors == 0


def test_deactivate_and_finalize_zero_the_force_and_release_the_device(touchx, stub):
    touchx.configure()
    touchx.activate()
    touchx.write([0.0, 1.0, 0.0])
    stub.wait_ticks(5)
    touchx.deactivate()
    stub.wait_ticks(5)
    np.testing.assert_array_equal(stub.forces()[2][-1], [0.0, 0.0, 0.0])
    touchx.activate()
    touchx.write([0.0, 1.0, 0.0])
    stub.wait_ticks(5)
    proc = touchx._proc
    touchx.finalize()
    assert proc.poll() == 0
    np.testing.assert_array_equal(stub.forces()[2][-1], [0.0, 0.0, 0.0])
    assert stub.block.initialized == 0 and stub.block.scheduler_running == 0
    assert not [n for n in os.listdir("/dev/shm") if n.startswith("teleimpedance-touchx-")]


def test_registry_builds_an_unconfigured_touchx(lib):
    dev = create("stylus", "touchx", {"library": lib, "stale_timeout_s": 0.5})
    assert isinstance(dev, TouchX) and dev.state == "unconfigured" and dev.library == lib
    with pytest.raises(InvalidSettings, match="stylus driver 'touchx': setting 'libary': unknown setting"):
        create("stylus", "touchx", {"libary": lib})
