"""``sitl-mock``: run the mock autopilot from the command line (Ctrl-C stops it).

Its options are declared once, typed and bounded (:class:`MockSettings`, with the machinery of
:mod:`sitl_mock.declare` that ``vt-offboard`` uses too): a bad value is one line naming the
option and exit 2, before anything starts.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from sitl_mock import __version__
from sitl_mock.config import MockConfig, NoiseConfig, WindConfig
from sitl_mock.declare import (
    Checked,
    SettingError,
    add_group_options,
    group_from_sources,
    setting,
)
from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from sitl_mock.radio import DEFAULT_FIFO_BYTES
from sitl_mock.vehicle import VehicleConfigError, VehicleParams

#: the longest run, the latest fault times (s): far beyond any test, and no overflow later
MAX_S = 1e7


def _hostport(text: str, option: str, low_port: int = 0) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise SettingError(f"{option}: expected HOST:PORT, got {text!r}") from None
    if not low_port <= number <= 65535:
        raise SettingError(f"{option}: port {number} out of range ({low_port}..65535) in {text!r}")
    return host or "127.0.0.1", number


def _output_file(path: str | None, option: str) -> None:
    """A file the mock writes: refused now (exit 2), not when it opens it (a bind error) or at
    exit (a traceback), when it is a directory or its directory does not exist."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise SettingError(f"{option} {path}: is a directory (give a file name)")
    if not p.parent.is_dir():
        raise SettingError(f"{option} {path}: no directory {p.parent}")


@dataclass(frozen=True)
class MockSettings(Checked):
    """Every option of ``sitl-mock``, declared once (:mod:`sitl_mock.declare`): the command line,
    the ``--config`` TOML keys and ``--help`` are made from these fields."""

    autopilot: Literal["px4", "ardupilot"] = setting("px4", "flavour to play")
    bind: str = setting("127.0.0.1:14580", "local address (port 0: any)", metavar="HOST:PORT")
    target: str = setting(
        "127.0.0.1:14540", "where to send before anyone talks to the mock", metavar="HOST:PORT"
    )
    no_target: bool = setting(False, "send only to peers that talk first")
    serial: str | None = setting(
        None,
        "talk MAVLink over this tty instead of UDP, through a radio paced at baud/10 bytes per "
        "simulated second each way; 'pty': make a pty pair and print the path to connect to "
        "(vt-offboard fly --connect PATH,BAUD)",
        metavar="PATH",
        default_text="UDP",
    )
    baud: int = setting(57600, "the serial link's rate (8N1)", "bit/s", ge=300, le=4_000_000)
    radio_fifo_bytes: int = setting(
        DEFAULT_FIFO_BYTES,
        "the radio's buffer each way: a frame that does not fit is dropped (as a SiK radio)",
        "B",
        ge=1,
        le=1 << 20,
    )
    sysid: int = setting(1, "MAVLink system id", ge=1, le=255)
    speedup: float = setting(1.0, "simulated seconds per wall-clock second", gt=0, le=1000)
    physics_hz: float = setting(400.0, "RK4 rate (a whole number of Hz)", "Hz", ge=400, le=20000)
    lockstep: bool = setting(
        False,
        "once a controller streams setpoints, advance time only when it has answered the "
        "latest ATTITUDE_QUATERNION (a SET_ATTITUDE_TARGET stamped with its time_boot_ms): "
        "results independent of machine load, as fast as both sides can go",
    )
    lockstep_timeout_s: float = setting(
        1.0,
        "wall time to wait for an answer before going on (counted as a miss)",
        "s",
        gt=0,
        le=3600,
    )
    ideal: bool = setting(
        False,
        "every realism option off (no drag, the truth reported as the estimate, a stiff inner "
        "loop, the exact hover thrust as MPC_THR_HOVER): for checking a law's exactness",
    )
    stats_json: str | None = setting(
        None, "at exit, write the clock figures (real-time factor…) to this file", metavar="FILE"
    )
    exit_with_parent: bool = setting(
        False,
        "stop when the process that started this one is gone (as ArduPilot's SITL does): a "
        "mock in a session of its own outlives a parent killed with SIGKILL otherwise",
    )
    seed: int = setting(0, "seed of wind gusts and sensor noise", ge=0, le=2**32 - 1)
    vehicle: str | None = setting(
        None,
        "TOML vehicle parameter file",
        metavar="FILE",
        default_text="PX4 SIH's quadrotor; with --ideal, the ideal one",
    )
    yaw_deg: float = setting(0.0, "initial heading (from north)", "deg", ge=-360, le=360)
    wind: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        "mean wind (NED); acts through the linear drag",
        "m/s",
        metavar="N,E,D",
        ge=-100,
        le=100,
    )
    gusts: float = setting(0.0, "gust standard deviation", "m/s", ge=0, le=50)
    drag: float | None = setting(
        None,
        "linear drag overriding the vehicle's; wind needs drag > 0",
        "N per m/s",
        ge=0,
        le=100,
        default_text="the vehicle's",
    )
    noise: bool = setting(False, "add typical estimator noise to the telemetry")
    latency_ms: float = setting(0.0, "telemetry latency", "ms", ge=0, le=5000)
    truth_log: str | None = setting(
        None, "write the ground truth to this CSV (50 Hz)", metavar="FILE"
    )
    duration: float = setting(
        0.0, "stop after this many wall seconds (0: at Ctrl-C)", "s", ge=0, le=MAX_S
    )
    verbose: bool = setting(False, "log every STATUSTEXT", aliases=("-v",))
    signing_key: str | None = setting(
        None,
        "MAVLink 2 signing key (32 raw bytes or 64 hex characters, not all zero): sign like "
        "ArduPilot, refuse unsigned, badly signed and replayed messages",
        metavar="FILE",
    )
    battery_pct: float = setting(
        100.0,
        "the battery's level at boot, in SYS_STATUS and BATTERY_STATUS",
        "percent",  # not "%": argparse formats the help
        metavar="P",
        ge=0,
        le=100,
    )
    battery_drain_s: float | None = setting(
        None,
        "the battery falls linearly by 100 percent over this much simulated time, to 0",
        "s",
        metavar="S",
        gt=0,
        le=MAX_S,
        default_text="it does not drain",
    )
    ekf_fail_at: float | None = setting(
        None,
        "from this simulated time on, the estimator reports its horizontal velocity and "
        "position invalid (ESTIMATOR_STATUS / EKF_STATUS_REPORT); the position messages keep "
        "coming, as a real EKF's do",
        "s",
        metavar="S",
        ge=0,
        le=MAX_S,
        default_text="never",
    )
    gps_fix: int = setting(
        3,
        "the fix type GPS_RAW_INT reports (GPS_FIX_TYPE; 3: 3D); below 3 the estimator has no "
        "horizontal position either",
        metavar="N",
        ge=0,
        le=8,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        # the relations and the files, each refused with the option's name (exit 2)
        _hostport(self.bind, "--bind")
        _hostport(self.target, "--target", low_port=1)
        if not float(self.physics_hz).is_integer():
            raise SettingError(f"--physics-hz must be a whole number, got {self.physics_hz:g}")
        _output_file(self.stats_json, "--stats-json")
        _output_file(self.truth_log, "--truth-log")

    def mock_config(self) -> MockConfig:
        """The :class:`~sitl_mock.config.MockConfig` of these settings (reads the vehicle and
        key files: SettingError, VehicleConfigError or ValueError, one line each)."""
        if self.vehicle:
            vehicle = VehicleParams.from_file(Path(self.vehicle))
        else:
            vehicle = VehicleParams.ideal() if self.ideal else VehicleParams()
        if self.drag is not None:
            vehicle = replace(vehicle, linear_drag_n_per_m_s=self.drag)
        make = MockConfig.ideal if self.ideal else MockConfig
        return make(
            flavour=Flavour(self.autopilot),
            bind=_hostport(self.bind, "--bind"),
            target=None if self.no_target else _hostport(self.target, "--target", 1),
            system_id=self.sysid,
            speedup=self.speedup,
            physics_hz=self.physics_hz,
            lockstep=self.lockstep,
            lockstep_timeout_s=self.lockstep_timeout_s,
            seed=self.seed,
            vehicle=vehicle,
            initial_yaw_deg=self.yaw_deg,
            wind=WindConfig(mean_ned=self.wind, gust_std_m_s=self.gusts),
            noise=NoiseConfig(0.002, 0.005, 0.01, 0.02) if self.noise else NoiseConfig(),
            latency_s=self.latency_ms / 1000.0,
            truth_log=Path(self.truth_log) if self.truth_log else None,
            signing_key=read_signing_key(Path(self.signing_key)) if self.signing_key else None,
            serial=self.serial,
            baud=self.baud,
            radio_fifo_bytes=self.radio_fifo_bytes,
            battery_pct=self.battery_pct,
            battery_drain_s=self.battery_drain_s,
            ekf_fail_at_s=self.ekf_fail_at,
            gps_fix_type=self.gps_fix,
        )


def parser() -> argparse.ArgumentParser:
    """The command line: every option made from :class:`MockSettings`; ``--config`` and
    ``--version`` are added here."""
    ap = argparse.ArgumentParser(
        prog="sitl-mock",
        description="A mock PX4-like (or ArduPilot-like) autopilot: MAVLink 2 over UDP in front of "
        "a rigid-body quadrotor simulation. By default it behaves like PX4 SITL's onboard link: "
        "it binds 127.0.0.1:14580 and sends to 127.0.0.1:14540, so 'udpin:0.0.0.0:14540' "
        "(pymavlink) or 'udp://:14540' (MAVSDK) connect with no options. Bad options: one line, "
        "exit 2.",
    )
    add_group_options(ap, MockSettings)
    ap.add_argument(
        "--config",
        metavar="FILE.toml",
        help="settings file: the long options as keys (speedup = 4, wind = [1, 0, 0]); the "
        "command line overrides it",
    )
    ap.add_argument("--version", action="version", version=f"sitl-mock {__version__}")
    return ap


def read_signing_key(path: Path) -> bytes:
    """The 32-byte key in ``path`` (raw, or 64 hex characters, not all zero, as ``fly`` wants
    it); SettingError (a ValueError) otherwise; the message never shows the key."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SettingError(
            f"--signing-key {path}: cannot read it ({exc.strerror or exc})"
        ) from None
    if len(data) == 32:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 64 else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != 32:
            raise SettingError(
                f"--signing-key {path}: {len(data)} bytes; a MAVLink 2 signing key is 32 raw "
                "bytes or 64 hex characters"
            )
    if key == bytes(32):  # SETUP_SIGNING with it disables signing: fly refuses it too
        raise SettingError(f"--signing-key {path}: an all-zero key (it means no signing)")
    return key


def _read_toml(path: str) -> dict[str, Any]:
    import tomllib  # noqa: PLC0415

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SettingError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SettingError(f"--config {path}: not TOML ({exc})") from None


#: the signals that stop the mock: a terminal's Ctrl-C, a supervisor's SIGTERM, a closed terminal
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[threading.Event]:
    """An event set by any of :data:`STOP_SIGNALS`, installed explicitly (the old handlers
    restored at the end). Why explicitly: a process started with SIGINT ignored (a background
    job of a non-interactive shell, and every process it starts) keeps it ignored, Python then
    raises no KeyboardInterrupt, and the mock did not stop on its parent's SIGINT (killed after
    30 s, no figures written). Outside the main thread (an embedding) nothing is installed."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {sig: signal.signal(sig, lambda _sig, _frame: stop.set()) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sitl-mock``: exit 2 with one line for a bad option, before anything
    starts; SIGINT, SIGTERM or SIGHUP at any moment stops it, its figures written."""
    # the parent --exit-with-parent watches, read first: read after the start-up line, it was
    # already init when the parent was killed as soon as it had read that line (CI: the mock
    # outlived a parent killed at once, under load)
    parent = os.getppid()
    with _stop_on_signals() as stop:  # before anything else
        return _run(argv, parent, stop)


def _run(argv: Sequence[str] | None, parent: int, stop: threading.Event) -> int:
    """``sitl-mock`` from its options to its exit code; ``stop`` set: stop."""
    args = parser().parse_args(argv)
    try:
        toml = _read_toml(args.config) if args.config else None
        opts: MockSettings = group_from_sources(
            MockSettings, vars(args), toml, args.config or "settings"
        )
        cfg = opts.mock_config()
    except (OSError, VehicleConfigError, ValueError) as exc:  # SettingError is a ValueError
        print(f"sitl-mock: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=logging.INFO if opts.verbose else logging.WARNING, format="%(message)s"
    )
    try:
        mock = SitlMock(cfg)
        mock.start()
    except OSError as exc:
        where = opts.serial if opts.serial else opts.bind
        print(f"sitl-mock: cannot open {where}: {exc}", file=sys.stderr)
        return 1
    host, port = mock.address
    link = (
        f"serial {host} at {port} baud (radio FIFO {opts.radio_fifo_bytes} B)"
        if opts.serial
        else f"udp {host}:{port} -> {cfg.target}"
    )
    print(
        f"sitl-mock ({opts.autopilot}) on {link}, "
        f"speedup {opts.speedup:g}x{', lockstep' if opts.lockstep else ''}; Ctrl-C stops",
        flush=True,
    )
    t_end = time.monotonic() + opts.duration if opts.duration > 0 else None
    next_report = time.monotonic() + 10.0
    try:
        while (t_end is None or time.monotonic() < t_end) and not stop.wait(0.2):
            if opts.exit_with_parent and os.getppid() != parent:
                print("sitl-mock: the parent process is gone: stopping", flush=True)
                break
            if opts.verbose and time.monotonic() >= next_report:
                next_report += 10.0
                print(_clock_line(mock.stats()), flush=True)
    finally:
        # stopped first, then read: the simulation thread holds the lock nearly all the time
        # when it runs behind (a busy machine, free-running), and a reader waiting on it could
        # outlast the parent's patience (MockProcess kills after 10 s: no figures at all)
        endpoint = mock.endpoint
        mock.stop()
        stats = endpoint.stats()
        c = endpoint.link.counters.copy()
        print(_clock_line(stats), flush=True)
        if opts.serial:
            print(_radio_line(stats), flush=True)
        if opts.signing_key or c["setup_signing"]:
            print(
                f"sitl-mock: signing refused {c['rx_unsigned']} unsigned, "
                f"{c['rx_bad_signature']} badly signed, {c['rx_replayed']} replayed messages",
                flush=True,
            )
        if opts.stats_json:
            try:
                Path(opts.stats_json).write_text(json.dumps(stats, indent=1), encoding="utf-8")
            except OSError as exc:  # checked at the start; the disk can change since
                print(f"sitl-mock: cannot write --stats-json: {exc}", file=sys.stderr)
    return 0


def _radio_line(st: dict[str, float]) -> str:
    """One line of the radio's figures, both ways."""
    return (
        f"sitl-mock: radio {st['link_bytes_per_s']:.0f} B/s each way; down "
        f"{st['radio_down_bytes_per_s']:.0f} B/s carried, {st['radio_down_frames_dropped']:.0f} "
        f"frames dropped; up {st['radio_up_bytes_per_s']:.0f} B/s carried, "
        f"{st['radio_up_frames_dropped']:.0f} frames dropped"
    )


def _clock_line(st: dict[str, float]) -> str:
    """One line of clock figures: what a user reads to know whether the mock kept up."""
    line = (
        f"sitl-mock: simulated {st['sim_s']:.1f} s at {st['real_time_factor']:.2f}x real time "
        f"(asked {st['speedup']:g}x; recent {st['recent_factor']:.2f}x)"
    )
    if st["behind_events"]:
        line += f", fell behind {st['behind_events']:.0f} times ({st['behind_s']:.2f} s given up)"
    if st["lockstep_answers"] or st["lockstep_misses"]:
        line += (
            f"; lockstep {st['lockstep_answers']:.0f} answers, {st['lockstep_misses']:.0f} misses,"
            f" answer latency p50 {st['answer_latency_p50_ms']:.2f} ms"
            f" / p99 {st['answer_latency_p99_ms']:.2f} ms"
        )
    return line


if __name__ == "__main__":
    sys.exit(main())
