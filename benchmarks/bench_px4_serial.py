"""PX4 SIH over a paced serial link: ``vt-offboard fly`` on the paper route through a telemetry
radio's pacing, scored from PX4's ULog (issue 20: 5 of 5 complete at 57600 with RMS < 25 cm;
at 921600 < 10 cm, as over UDP).

For each run: a fresh PX4 v1.16 SIH (instance 4, real time: the radio paces in wall time, as a
real one does), a pty radio (:mod:`tests.px4.pty_radio`: ``baud / 10`` B/s each way, a 1 kB
FIFO), PX4's MAVLink started on its autopilot end (``mavlink start -d PTY -b BAUD -m onboard``:
PX4's own serial data rate, ``baud / 20`` by default), and ``fly --connect PTY,BAUD --autopilot
px4 --arm --trajectory paper --duration 30`` on the other end (its Bridge in a subprocess,
:mod:`tests.px4.fly_bridge`). PX4 is stopped after the hand-over to close its ULog.

Figures, from PX4's ULog over the route's 15–25 s (:func:`tests.px4.flights.ulog_figures`):
RMS against PX4's estimate and against SIH's truth, max true tilt; and from the ULog, the rate
at which PX4 received our setpoints (``vehicle_rates_setpoint``) and the attitude it streamed;
from the bridge's report, the planned rate, the loop's output rate and its fallbacks; from the
radio, the bytes each way and the frames it dropped.

    python benchmarks/bench_px4_serial.py [--runs-57600 5] [--runs-921600 2]
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from pyulog import ULog

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import parser

from tests.px4.flights import Flight, ulog_figures
from tests.px4.pty_radio import PtyRadio
from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4
from vt_offboard.flight import Anchor

INSTANCE = 4
NICE = -10
DURATION_S = 30.0
WINDOW_S = (15.0, 25.0)


def _rate_in_ulog(ulog: Path, topic: str, t0_s: float, t1_s: float) -> float:
    """Samples per second of ``topic`` logged in [t0, t1] (PX4 s)."""
    u = ULog(str(ulog), [topic])
    d = next((x.data for x in u.data_list if x.name == topic), None)
    if d is None:
        return float("nan")
    t = d["timestamp"] * 1e-6
    return float(((t >= t0_s) & (t <= t1_s)).sum() / (t1_s - t0_s))


def fly_serial(workdir: Path, baud: int, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """One flight on a fresh PX4 over a pty radio at ``baud``; its figures."""
    workdir.mkdir(parents=True, exist_ok=True)
    row: dict[str, Any] = {"baud": baud}
    with start_px4(workdir, instance=INSTANCE, speed=1.0, tries=1, nice=NICE) as px4:
        radio = PtyRadio(baud, workdir / "radio.json", prefix=tuple(realtime_prefix(NICE)))
        try:
            px4.command("mavlink", "start", "-d", radio.autopilot, "-b", str(baud), "-m", "onboard")
            out = workdir / "fly.json"
            cmd = [
                *realtime_prefix(NICE),
                sys.executable,
                *("-m", "tests.px4.fly_bridge", str(out)),
                *("--connect", f"{radio.client},{baud}", "--autopilot", "px4", "--arm"),
                *("--trajectory", "paper", "--duration", f"{DURATION_S:g}", *extra),
            ]
            with (workdir / "fly.err").open("wb") as err:
                r = subprocess.run(
                    cmd, stdout=subprocess.DEVNULL, stderr=err, timeout=240, check=False
                )
            row["returncode"] = r.returncode
        finally:
            px4.stop()
            row["radio"] = radio.stop()
        logs = px4.ulogs()
    data = json.loads(out.read_text(encoding="utf-8")) if out.is_file() else {}
    rep = data.get("report", {})
    row["outcome"] = rep.get("outcome", "?")
    row["reason"] = rep.get("reason", (workdir / "fly.err").read_text(errors="replace")[-400:])
    row["report"] = rep
    err_text = (workdir / "fly.err").read_text(errors="replace")
    planned = re.search(r"SET_ATTITUDE_TARGET (\d+(?:\.\d+)?) Hz", err_text)
    row["planned_hz"] = float(planned.group(1)) if planned else float("nan")
    if not logs or not data.get("anchor"):
        return row
    a = data["anchor"]
    flight = Flight(
        Anchor(tuple(a["origin_enu"]), a["yaw_enu"], a["t0_s"]),
        data["trajectory"],
        float(data["flight"]["takeoff_s"]),
        float(data["flight"]["ramp_s"]),
        logs[-1],
        WINDOW_S,
        rep,
    )
    fig = ulog_figures(flight)
    w0, w1 = (w + flight.anchor.t0_s + flight.takeoff_s for w in WINDOW_S)
    row.update(
        rms_est_m=fig.rms_estimate_m,
        rms_truth_m=fig.rms_truth_m,
        max_tilt_deg=fig.max_tilt_deg,
        px4_setpoint_hz=_rate_in_ulog(flight.ulog, "vehicle_rates_setpoint", w0, w1),
    )
    return row


def _transit(way: dict[str, Any]) -> str:
    t = way.get("transit_after_20s_ms", {})
    return f"{t.get('p50', np.nan):.0f}, {t.get('p99', np.nan):.0f}"


def _print(rows: list[dict[str, Any]]) -> None:
    print(
        "| baud | run | outcome | RMS vs estimate | vs truth | max tilt | planned Hz | loop Hz |"
        " PX4's rate setpoints (ULog, ≤ 50 Hz logged) | fallbacks | radio down B/s, frames"
        " dropped | up B/s, dropped | transit down / up p50, p99 in flight |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for i, r in enumerate(rows):
        rep, rad = r.get("report", {}), r.get("radio", {})
        dn, up = rad.get("down", {}), rad.get("up", {})
        print(
            f"| {r['baud']} | {i + 1} | {r['outcome']} | {r.get('rms_est_m', np.nan) * 100:.1f} cm"
            f" | {r.get('rms_truth_m', np.nan) * 100:.1f} cm | {r.get('max_tilt_deg', np.nan):.1f}°"
            f" | {r.get('planned_hz', np.nan):g} | {rep.get('output_rate_hz', np.nan):.1f}"
            f" | {r.get('px4_setpoint_hz', np.nan):.1f} | {rep.get('fallback_cycles', '?')}"
            f" | {dn.get('bytes_per_s', np.nan):.0f}, {dn.get('frames_dropped', '?')}"
            f" | {up.get('bytes_per_s', np.nan):.0f}, {up.get('frames_dropped', '?')}"
            f" | {_transit(dn)} / {_transit(up)} ms |"
        )
    for r in rows:
        if r["outcome"] != "completed":
            print(f"  {r['baud']}: {r['outcome']}: {r['reason']}")


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--runs-57600", type=int, default=5)
    ap.add_argument("--runs-921600", type=int, default=2)
    ap.add_argument("--keep", type=Path, help="keep the runs' files here")
    args = ap.parse_args()
    reason = px4_missing_reason()
    if reason:
        sys.exit(reason)
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        rows = []
        plan = [57600] * args.runs_57600 + [921600] * args.runs_921600
        for i, baud in enumerate(plan):
            rows.append(fly_serial(base / f"run{i + 1}-{baud}", baud))
            r = rows[-1]
            print(
                f"run {i + 1} ({baud}): {r['outcome']}, RMS {r.get('rms_est_m', np.nan) * 100:.1f}"
                f" cm",
                flush=True,
            )
        _print(rows)
        (base / "rows.json").write_text(json.dumps(rows, default=str), encoding="utf-8")


if __name__ == "__main__":
    main()
