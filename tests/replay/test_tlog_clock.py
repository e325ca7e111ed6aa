"""The autopilot's clock in a ``.tlog`` (issue 23, 5): hand-made logs whose every time is chosen
here, so the expected placement of each HEARTBEAT is worked out by hand, not by the reader.

Each log is pymavlink-encoded frames behind the tlog's 8-byte big-endian UNIX µs wall stamp
(pymavlink's format, as :mod:`vt_offboard.mavlink.tlog` writes it). Wall stamps are whole µs:
a placement interpolated at a pace of 3 autopilot s per wall s is exact to 3 µs, hence the
tolerance ``ATOL_S`` below.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as m

from vt_offboard.replay.readers import read_log

#: 1 µs of wall-stamp rounding, times the fastest pace in these logs (3), with margin
ATOL_S = 1e-5
UNIX0_S = 1_700_000_000.0
PX4_MODE = {"LOITER": (4 << 16) | (3 << 24), "OFFBOARD": 6 << 16, "LAND": (4 << 16) | (6 << 24)}


class _Log:
    """Frames of one autopilot (system 1, component 1) and their wall stamps, in file order."""

    def __init__(self) -> None:
        self.mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
        self.frames: list[bytes] = []

    def add(self, wall_s: float, msg: m.MAVLink_message) -> None:
        stamp = struct.pack(">Q", round((UNIX0_S + wall_s) * 1e6))
        self.frames.append(stamp + msg.pack(self.mav))

    def attitude(self, wall_s: float, t_boot_s: float, position: bool = True) -> None:
        """ATTITUDE_QUATERNION (and LOCAL_POSITION_NED) stamped ``t_boot_s`` (whole ms)."""
        t_ms = round(t_boot_s * 1000) % 2**32
        self.add(wall_s, self.mav.attitude_quaternion_encode(t_ms, 1.0, 0, 0, 0, 0, 0, 0))
        if position:
            self.add(wall_s, self.mav.local_position_ned_encode(t_ms, 0, 0, -1.0, 0, 0, 0))

    def heartbeat(self, wall_s: float, mode: str) -> None:
        self.add(wall_s, self.mav.heartbeat_encode(2, 12, 129, PX4_MODE[mode], 4))

    def write(self, path: Path) -> Path:
        path.write_bytes(b"".join(self.frames))
        return path


def test_heartbeats_at_a_3x_speedup_are_interpolated_exactly(tmp_path: Path) -> None:
    """The autopilot runs 3× faster than the wall from boot time 10 s: stamps every 0.3 s of
    autopilot time, 0.1 s of wall apart. HEARTBEATs at wall times between stamps are placed at
    10 + 3 (wall − wall₀); one before the first stamp is extrapolated at the same pace (3).
    The fixed offset of the former reader (boot time of the first stamp − its wall time) put
    them at 10 + (wall − wall₀): the LAND heartbeat at 11.02 s instead of 13.06 s."""
    log = _Log()
    log.heartbeat(0.0, "LOITER")  # 0.02 s of wall before the first stamp: 10 − 3 · 0.02
    for k in range(11):  # boot time 10.0 … 13.0 s, at wall 0.02 … 1.02 s
        log.attitude(0.02 + 0.1 * k, 10.0 + 0.3 * k)
        if k == 3:  # wall 0.35 s: 0.03 after the stamp at 0.32 s → 10.9 + 3 · 0.03
            log.heartbeat(0.35, "OFFBOARD")
        if k == 9:  # wall 0.96 s: 0.04 after the stamp at 0.92 s → 12.7 + 3 · 0.04
            log.heartbeat(0.96, "LAND")
    d = read_log(log.write(tmp_path / "speedup.tlog"))
    assert [name for _, name in d.modes] == ["LOITER", "OFFBOARD", "LAND"]
    want = [10.0 - 3 * 0.02, 10.9 + 3 * 0.03, 12.7 + 3 * 0.04]
    np.testing.assert_allclose([t for t, _ in d.modes], want, rtol=0, atol=ATOL_S)
    # the stamped messages keep their own stamps
    assert d.attitude is not None
    np.testing.assert_allclose(d.attitude.t_s, 10.0 + 0.3 * np.arange(11), rtol=0, atol=1e-9)


def test_an_irregular_pace_is_followed_piecewise(tmp_path: Path) -> None:
    """Lockstep: the autopilot's clock runs at 1×, then 10×, then stands still while the wall
    runs (it waits for the offboard computer), then 0.5×. Each HEARTBEAT is interpolated on
    its own stretch (slopes worked out per stretch below); a single fixed ratio cannot give
    them all. Several stamps share a wall stamp (a burst): a HEARTBEAT among or behind them
    takes the time of the stamp before it in the file (the order the autopilot sent them)."""
    log = _Log()
    log.attitude(0.0, 5.0)
    log.heartbeat(0.4, "OFFBOARD")  # 1×: (0, 5) → (1, 6): 5 + 0.4
    log.attitude(1.0, 6.0)
    log.heartbeat(1.15, "LAND")  # 10×: (1, 6) → (1.2, 8): 6 + 10 · 0.15
    log.attitude(1.2, 8.0)
    log.heartbeat(1.7, "OFFBOARD")  # still: (1.2, 8) → (2, 8): 8
    log.attitude(2.0, 8.0)
    log.heartbeat(3.0, "LAND")  # 0.5×: (2, 8) → (4, 9): 8 + 0.5 · 1
    log.attitude(4.0, 9.0)
    log.attitude(4.0, 9.01)  # a burst: three stamps at one wall time
    log.heartbeat(4.0, "LOITER")  # inside the burst: the stamp before it in the file, 9.01
    log.attitude(4.0, 9.02)
    log.heartbeat(4.0, "OFFBOARD")  # behind the burst: 9.02
    log.attitude(4.5, 9.25)
    d = read_log(log.write(tmp_path / "lockstep.tlog"))
    want = [5.0 + 0.4, 6.0 + 10.0 * 0.15, 8.0, 8.0 + 0.5 * 1.0, 9.01, 9.02]
    names = ["OFFBOARD", "LAND", "OFFBOARD", "LAND", "LOITER", "OFFBOARD"]
    assert [name for _, name in d.modes] == names
    np.testing.assert_allclose([t for t, _ in d.modes], want, rtol=0, atol=ATOL_S)


def test_unix_time_usec_is_not_a_boot_time(tmp_path: Path) -> None:
    """SYSTEM_TIME (time_unix_usec UNIX, time_boot_ms boot) and HIGHRES_IMU / ODOMETRY whose
    time_usec is UNIX time at every stamp: the boot clock is time_boot_ms and the boot-relative
    time_usec only. An ODOMETRY with a UNIX time_usec has no time of its own: it is placed like
    a HEARTBEAT, by its wall time (2×: boot 20 + 2 (wall − 0)); taken as a boot time it would
    sit 1.7e9 s away."""
    log = _Log()
    mav = log.mav
    q = [1.0, 0.0, 0.0, 0.0]
    cov = [0.0] * 21
    for k in range(6):  # boot 20.0 … 21.0 s at wall 0 … 0.5 s: 2×
        w, t = 0.1 * k, 20.0 + 0.2 * k
        unix_us = round((UNIX0_S + w) * 1e6)
        log.add(w, mav.system_time_encode(unix_us, round(t * 1000)))
        log.add(w, mav.highres_imu_encode(unix_us, *([0.0] * 13), 0))
        log.attitude(w, t, position=False)  # the position is ODOMETRY's
        if k == 2:
            odo = (1.0, 2.0, -3.0, q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cov, cov)
            log.add(w + 0.05, mav.odometry_encode(unix_us + 50_000, 1, 1, *odo))
            log.heartbeat(w + 0.07, "OFFBOARD")
    d = read_log(log.write(tmp_path / "unix.tlog"))
    np.testing.assert_allclose([t for t, _ in d.modes], [20.4 + 2 * 0.07], rtol=0, atol=ATOL_S)
    assert d.position is not None
    np.testing.assert_allclose(d.position.t_s, [20.4 + 2 * 0.05], rtol=0, atol=ATOL_S)
    np.testing.assert_allclose(d.position.cols["position_ned"], [[1.0, 2.0, -3.0]])


def test_a_reboot_starts_a_segment_that_follows_the_first(tmp_path: Path) -> None:
    """Boot 1 runs 100.0 … 101.0 s (wall 0 … 1 s); the link is silent 5 s of wall; boot 2
    starts at 2.0 s (wall 6 … 7 s). Boot 2's times follow boot 1's last by the 5 s of wall:
    t = 101 + 5 + (boot − 2). Its HEARTBEAT (LAND, wall 6.5 s) is placed in boot 2, not in
    boot 1's map (where it would sit at 101 + 5.5 at 1×, or be clamped to 101)."""
    log = _Log()
    for k in range(11):
        log.attitude(0.1 * k, 100.0 + 0.1 * k)
        if k == 5:
            log.heartbeat(0.52, "OFFBOARD")
    for k in range(11):
        log.attitude(6.0 + 0.1 * k, 2.0 + 0.2 * k)  # boot 2 at 2×
        if k == 5:
            log.heartbeat(6.52, "LAND")
    d = read_log(log.write(tmp_path / "reboot.tlog"))
    assert d.attitude is not None
    boot2 = 106.0 + 0.2 * np.arange(11)
    want = np.concatenate([100.0 + 0.1 * np.arange(11), boot2])
    np.testing.assert_allclose(d.attitude.t_s, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        [t for t, _ in d.modes], [100.5 + 0.02, 107.0 + 2 * 0.02], rtol=0, atol=ATOL_S
    )
    assert any("rebooted 1 time" in n for n in d.notes)


def test_a_clock_stepping_back_without_a_reboot_keeps_its_stamps(tmp_path: Path) -> None:
    """As in the ArduPlane SITL log of ../shared/logs: the boot time goes back 1.4 s (611.9 →
    610.5 s) while the wall runs on 0.25 s, far from a restart at 0: no reboot, the stamps
    stay as they are, and a HEARTBEAT after the step is placed on the stepped clock."""
    log = _Log()
    for k in range(10):
        log.attitude(0.25 * k, 609.65 + 0.25 * k)  # … 611.9 at wall 2.25
    for k in range(10):
        log.attitude(2.5 + 0.25 * k, 610.5 + 0.25 * k)
        if k == 2:
            log.heartbeat(3.1, "LAND")  # 0.1 s after the stamp 611.0 at wall 3.0
    d = read_log(log.write(tmp_path / "step.tlog"))
    assert d.attitude is not None
    want = np.concatenate([609.65 + 0.25 * np.arange(10), 610.5 + 0.25 * np.arange(10)])
    np.testing.assert_allclose(d.attitude.t_s, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose([t for t, _ in d.modes], [611.1], rtol=0, atol=ATOL_S)
    assert any("stepped back 1 time" in n for n in d.notes)


def test_time_boot_ms_wrapping_at_2_32_ms_is_unwrapped(tmp_path: Path) -> None:
    """time_boot_ms is a uint32: after 2³² ms (49.7 days) it starts again at 0. Stamps from
    2³² ms − 0.5 s to 2³² ms + 0.5 s (encoded modulo 2³²) read as one clock; a HEARTBEAT
    between the two sides of the wrap is interpolated across it."""
    wrap_s = 2**32 / 1000
    log = _Log()
    for k in range(11):
        log.attitude(0.1 * k, wrap_s - 0.5 + 0.1 * k)
        if k == 4:  # between wrap − 0.1 and wrap + 0.0
            log.heartbeat(0.45, "LAND")
    d = read_log(log.write(tmp_path / "wrap.tlog"))
    assert d.attitude is not None
    # whole ms: the encoded stamps are round((wrap − 0.5 + 0.1 k) · 1000)
    want = np.round((wrap_s - 0.5 + 0.1 * np.arange(11)) * 1000) / 1000
    np.testing.assert_allclose(d.attitude.t_s, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose([t for t, _ in d.modes], [wrap_s - 0.05], rtol=0, atol=ATOL_S)
    assert not d.notes or not any("reboot" in n or "stepped" in n for n in d.notes)


def test_a_stale_stamp_does_not_move_the_clock(tmp_path: Path) -> None:
    """A HOME_POSITION-like stamp far in the past (and one far in the future) among regular
    ones: not the clock (outliers, said in a note); the HEARTBEAT right behind the stale one is
    placed between the regular stamps around it."""
    log = _Log()
    mav = log.mav
    for k in range(11):
        log.attitude(0.1 * k, 50.0 + 0.1 * k)
        if k == 5:
            log.add(0.51, mav.attitude_encode(1_000, 0, 0, 0, 0, 0, 0))  # boot 1 s: stale
            log.add(0.52, mav.attitude_encode(900_000, 0, 0, 0, 0, 0, 0))  # boot 900 s
            log.heartbeat(0.53, "OFFBOARD")
    d = read_log(log.write(tmp_path / "stale.tlog"))
    np.testing.assert_allclose([t for t, _ in d.modes], [50.53], rtol=0, atol=ATOL_S)
    assert any("2 autopilot time stamp(s)" in n for n in d.notes)


def test_heartbeats_before_any_stamp_are_extrapolated_but_not_before_boot(
    tmp_path: Path,
) -> None:
    """HEARTBEATs before the first stamp (boot 0.5 s at wall 10 s, then 1×): one 0.2 s of wall
    earlier is extrapolated at the pace to 0.3 s; one 10 s earlier would be at −9.5 s, before
    the boot: placed at 0."""
    log = _Log()
    log.heartbeat(0.0, "LOITER")
    log.heartbeat(9.8, "OFFBOARD")
    for k in range(5):
        log.attitude(10.0 + 0.1 * k, 0.5 + 0.1 * k)
    d = read_log(log.write(tmp_path / "early.tlog"))
    np.testing.assert_allclose([t for t, _ in d.modes], [0.0, 0.3], rtol=0, atol=ATOL_S)
