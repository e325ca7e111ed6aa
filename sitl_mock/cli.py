"""``sitl-mock``: run the mock autopilot from the command line (Ctrl-C stops it)."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from sitl_mock.autopilot import Flavour
from sitl_mock.endpoint import MockConfig, NoiseConfig, WindConfig
from sitl_mock.mock import SitlMock
from sitl_mock.vehicle import VehicleConfigError, VehicleParams


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from exc
    if not 0 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"port {number} out of range (0..65535) in {text!r}")
    return host or "127.0.0.1", number


def _triple(text: str) -> tuple[float, float, float]:
    try:
        a, b, c = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected three comma-separated numbers, got {text!r}"
        ) from exc
    return a, b, c


def parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    ap = argparse.ArgumentParser(
        prog="sitl-mock",
        description="A mock PX4-like (or ArduPilot-like) autopilot: MAVLink 2 over UDP in front of "
        "a "
        "rigid-body quadrotor simulation. By default it behaves like PX4 SITL's onboard link: it "
        "binds 127.0.0.1:14580 and sends to 127.0.0.1:14540, so 'udpin:0.0.0.0:14540' (pymavlink) "
        "or 'udp://:14540' (MAVSDK) connect with no options.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--autopilot", choices=[f.value for f in Flavour], default="px4", help="flavour to play"
    )
    ap.add_argument(
        "--bind", type=_hostport, default=("127.0.0.1", 14580), help="local HOST:PORT (port 0: any)"
    )
    ap.add_argument(
        "--target",
        type=_hostport,
        default=("127.0.0.1", 14540),
        help="HOST:PORT to send to before anyone talks to the mock",
    )
    ap.add_argument("--no-target", action="store_true", help="send only to peers that talk first")
    ap.add_argument(
        "--serial",
        metavar="PATH",
        help="talk MAVLink over this tty instead of UDP, through a radio paced at baud/10 "
        "bytes per simulated second each way; 'pty': make a pty pair and print the path to "
        "connect to (vt-offboard fly --connect PATH,BAUD)",
    )
    ap.add_argument("--baud", type=int, default=57600, help="the serial link's rate (bits/s, 8N1)")
    ap.add_argument(
        "--radio-fifo-bytes",
        type=int,
        default=1024,
        help="the radio's buffer each way: a frame that does not fit is dropped (as a SiK radio)",
    )
    ap.add_argument("--sysid", type=int, default=1, help="MAVLink system id")
    ap.add_argument(
        "--speedup", type=float, default=1.0, help="simulated seconds per wall-clock second"
    )
    ap.add_argument("--physics-hz", type=float, default=400.0, help="RK4 rate (≥ 400 Hz)")
    ap.add_argument(
        "--lockstep",
        action="store_true",
        help="once a controller streams setpoints, advance time only when it has answered the "
        "latest ATTITUDE_QUATERNION (a SET_ATTITUDE_TARGET stamped with its time_boot_ms): "
        "results independent of machine load, as fast as both sides can go",
    )
    ap.add_argument(
        "--ideal",
        action="store_true",
        help="every realism option off (no drag, the truth reported as the estimate, a stiff "
        "inner loop, the exact hover thrust as MPC_THR_HOVER): for checking a law's exactness",
    )
    ap.add_argument(
        "--stats-json", type=Path, help="at exit, write the clock figures (real-time factor…) here"
    )
    ap.add_argument(
        "--exit-with-parent",
        action="store_true",
        help="stop when the process that started this one is gone (as ArduPilot's SITL does): "
        "a mock in a session of its own outlives a parent killed with SIGKILL otherwise",
    )
    ap.add_argument(
        "--lockstep-timeout-s",
        type=float,
        default=1.0,
        help="wall seconds to wait for an answer before going on (counted as a miss)",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of wind gusts and sensor noise")
    ap.add_argument(
        "--vehicle", type=Path, help="TOML vehicle parameter file (default: PX4 SIH quadrotor)"
    )
    ap.add_argument("--yaw-deg", type=float, default=0.0, help="initial heading (deg, from north)")
    ap.add_argument(
        "--wind",
        type=_triple,
        default=(0.0, 0.0, 0.0),
        metavar="N,E,D",
        help="mean wind (m/s, NED)",
    )
    ap.add_argument("--gusts", type=float, default=0.0, help="gust standard deviation (m/s)")
    ap.add_argument(
        "--drag",
        type=float,
        default=None,
        help="linear drag (N per m/s) overriding the vehicle's; wind needs drag > 0",
    )
    ap.add_argument(
        "--noise", action="store_true", help="add typical estimator noise to the telemetry"
    )
    ap.add_argument("--latency-ms", type=float, default=0.0, help="telemetry latency (ms)")
    ap.add_argument("--truth-log", type=Path, help="write the ground truth to this CSV (50 Hz)")
    ap.add_argument(
        "--duration", type=float, default=0.0, help="stop after this many wall seconds (0: never)"
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="log every STATUSTEXT")
    ap.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex characters): sign like ArduPilot, "
        "refuse unsigned, badly signed and replayed messages",
    )
    ap.add_argument(
        "--battery-pct",
        type=float,
        default=100.0,
        metavar="P",
        help="the battery's level at boot (%%, 0..100), in SYS_STATUS and BATTERY_STATUS",
    )
    ap.add_argument(
        "--battery-drain-s",
        type=float,
        default=None,
        metavar="S",
        help="the battery falls linearly by 100 %% over S simulated seconds, to 0 (default: "
        "it does not drain)",
    )
    ap.add_argument(
        "--ekf-fail-at",
        type=float,
        default=None,
        metavar="S",
        help="from S simulated seconds on, the estimator reports its horizontal velocity and "
        "position invalid (ESTIMATOR_STATUS / EKF_STATUS_REPORT); the position messages keep "
        "coming, as a real EKF's do (default: never)",
    )
    ap.add_argument(
        "--gps-fix",
        type=int,
        default=3,
        metavar="N",
        help="the fix type GPS_RAW_INT reports (GPS_FIX_TYPE 0..8; 3: 3D); below 3 the "
        "estimator has no horizontal position either",
    )
    return ap


def read_signing_key(path: Path) -> bytes:
    """The 32-byte key in ``path`` (raw, or 64 hex characters); ValueError otherwise (the
    message never shows the key)."""
    data = path.read_bytes()
    if len(data) == 32:
        return data
    text = data.strip()
    try:
        key = bytes.fromhex(text.decode("ascii")) if len(text) == 64 else b""
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != 32:
        raise ValueError(
            f"--signing-key {path}: {len(data)} bytes; a MAVLink 2 signing key is 32 raw bytes "
            "or 64 hex characters"
        )
    return key


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sitl-mock``."""
    args = parser().parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration >= 0):
        print(
            f"sitl-mock: --duration must be a finite number of seconds ≥ 0 (0: until Ctrl-C), "
            f"got {args.duration:g}",
            file=sys.stderr,
        )
        return 2
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s"
    )
    try:
        if args.vehicle:
            vehicle = VehicleParams.from_file(args.vehicle)
        else:
            vehicle = VehicleParams.ideal() if args.ideal else VehicleParams()
        if args.drag is not None:
            vehicle = replace(vehicle, linear_drag_n_per_m_s=args.drag)
        make = MockConfig.ideal if args.ideal else MockConfig
        cfg = make(
            flavour=Flavour(args.autopilot),
            bind=args.bind,
            target=None if args.no_target else args.target,
            system_id=args.sysid,
            speedup=args.speedup,
            physics_hz=args.physics_hz,
            lockstep=args.lockstep,
            lockstep_timeout_s=args.lockstep_timeout_s,
            seed=args.seed,
            vehicle=vehicle,
            initial_yaw_deg=args.yaw_deg,
            wind=WindConfig(mean_ned=args.wind, gust_std_m_s=args.gusts),
            noise=NoiseConfig(0.002, 0.005, 0.01, 0.02) if args.noise else NoiseConfig(),
            latency_s=args.latency_ms / 1000.0,
            truth_log=args.truth_log,
            signing_key=read_signing_key(args.signing_key) if args.signing_key else None,
            serial=args.serial,
            baud=args.baud,
            radio_fifo_bytes=args.radio_fifo_bytes,
            battery_pct=args.battery_pct,
            battery_drain_s=args.battery_drain_s,
            ekf_fail_at_s=args.ekf_fail_at,
            gps_fix_type=args.gps_fix,
        )
    except OSError as exc:
        print(f"sitl-mock: {exc}", file=sys.stderr)
        return 2
    except (VehicleConfigError, ValueError) as exc:
        print(f"sitl-mock: {exc}", file=sys.stderr)
        return 2
    try:
        mock = SitlMock(cfg)
        mock.start()
    except OSError as exc:
        where = args.serial if args.serial else f"{args.bind[0]}:{args.bind[1]}"
        print(f"sitl-mock: cannot open {where}: {exc}", file=sys.stderr)
        return 1
    host, port = mock.address
    link = (
        f"serial {host} at {port} baud (radio FIFO {args.radio_fifo_bytes} B)"
        if args.serial
        else f"udp {host}:{port} -> {cfg.target}"
    )
    print(
        f"sitl-mock ({args.autopilot}) on {link}, "
        f"speedup {args.speedup:g}x{', lockstep' if args.lockstep else ''}; Ctrl-C stops",
        flush=True,
    )
    t_end = time.monotonic() + args.duration if args.duration > 0 else None
    next_report = time.monotonic() + 10.0
    parent = os.getppid()
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.2)
            if args.exit_with_parent and os.getppid() != parent:
                print("sitl-mock: the parent process is gone: stopping", flush=True)
                break
            if args.verbose and time.monotonic() >= next_report:
                next_report += 10.0
                print(_clock_line(mock.stats()), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        # stopped first, then read: the simulation thread holds the lock nearly all the time
        # when it runs behind (a busy machine, free-running), and a reader waiting on it could
        # outlast the parent's patience (MockProcess kills after 10 s: no figures at all)
        endpoint = mock.endpoint
        mock.stop()
        stats = endpoint.stats()
        c = endpoint.link.counters.copy()
        print(_clock_line(stats), flush=True)
        if args.serial:
            print(_radio_line(stats), flush=True)
        if args.signing_key or c["setup_signing"]:
            print(
                f"sitl-mock: signing refused {c['rx_unsigned']} unsigned, "
                f"{c['rx_bad_signature']} badly signed, {c['rx_replayed']} replayed messages",
                flush=True,
            )
        if args.stats_json:
            args.stats_json.write_text(json.dumps(stats, indent=1), encoding="utf-8")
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
