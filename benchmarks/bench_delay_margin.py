"""The delay margin of the flight preset (issue 20): how much loop delay the law takes before it
stops tracking the paper route, measured on the mock in lockstep; prints the table.

Each flight: ``sitl_mock`` in this process, in lockstep (its clock waits for every answer: the
numbers are the same on a quiet or a loaded machine), PX4 SIH's vehicle (drag), PX4 v1.16's
rate loop and its ~70 ms from a rate command to the rate, the truth reported (no estimator
errors: they would mask the delay's share of the error, and do not depend on it) but
``--latency-ms`` old; the bridge flies the ``flight`` preset on the paper route at ``--rate-hz``
(the mock streams its samples at that rate, so the sample period is a delay too: a sample is
on average half a period old when it is answered, and the answer is held a period).

Figures: the RMS of SIH-like truth − reference over the route's 15–25 s (the mock's truth log
against the reference the bridge logged), the largest tilt, the outcome. A flight *tracks* when
it completes and that RMS stays below 25 cm (the issue's goal for PX4 over a 57600 link). The
delay margin at a rate is the largest latency that tracks, plus half a period (the setpoint's
sample-and-hold); the loop's total delay there adds the rate loop's own (~70 ms). Measured:
85 ms at 100 Hz, 80 at 50 Hz and at 25 Hz (80 taken: ``DELAY_MARGIN_S`` in
:mod:`vt_offboard.mavlink.budget`, where the table is).

    python benchmarks/bench_delay_margin.py [--rates 100,50,25] [--latencies-ms 0,50,...]

(21 lockstep flights, ~4 min on one core.)
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import parser

from sitl_mock.endpoint import MockConfig
from sitl_mock.estimator import EstimatorConfig
from sitl_mock.mock import SitlMock
from vt_offboard.bridge import Bridge
from vt_offboard.config import FlightSettings, FlyCommand, LawSettings, LinkSettings
from vt_offboard.flightlog import read_flight_log

DURATION_S = 27.0  # the route's clock starts slow (the ramp): 25 s of it is reached in 27
WINDOW_S = (15.0, 25.0)
TRACKS_M = 0.25


@dataclass(frozen=True)
class Result:
    rate_hz: float
    latency_ms: float
    outcome: str
    rms_truth_m: float
    max_tilt_deg: float
    fallbacks: int

    @property
    def tracks(self) -> bool:
        return self.outcome == "completed" and self.rms_truth_m < TRACKS_M


def fly_once(
    rate_hz: float, latency_ms: float, tmp: Path, law: LawSettings | None = None
) -> Result:
    """One lockstep flight of the paper route at ``rate_hz`` with ``latency_ms`` of telemetry
    latency (``law``: the flight preset unless given); its truth RMS over the window."""
    truth_csv = tmp / "truth.csv"
    cfg = MockConfig(
        bind=("127.0.0.1", 0),
        target=None,
        lockstep=True,
        latency_s=latency_ms / 1000.0,
        estimator=EstimatorConfig.off(),
        local_origin_offset_ned=(0.0, 0.0, 0.0),  # the truth and the reported frame coincide
        truth_log=truth_csv,
    )
    with SitlMock(cfg) as mock:
        host, port = mock.address
        cmd = FlyCommand(
            law=law or LawSettings(preset="flight", gravity=9.80665),
            link=LinkSettings(connect=f"udpout:{host}:{port}"),
            flight=FlightSettings(
                arm=True,
                duration=DURATION_S,
                rate_hz=rate_hz,
                log_dir=str(tmp / "log"),
                lockstep=True,
            ),
        )
        bridge = Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build())
        try:
            rep = bridge.run()
            outcome = rep.outcome
        except Exception as exc:  # an abort (exit 6) is a figure here, not a crash
            rep = bridge.report
            outcome = f"{type(exc).__name__}: {exc}"[:60]
    log = read_flight_log(Path(rep.log_path) if rep.log_path else tmp / "log")
    c = log.columns
    tr = np.loadtxt(truth_csv, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3, 7, 8, 9, 10))
    sel = (c["t_traj_s"] >= WINDOW_S[0]) & (c["t_traj_s"] <= WINDOW_S[1])
    t = c["t_s"][sel]
    if t.size < 10:
        return Result(rate_hz, latency_ms, outcome, math.nan, math.nan, rep.fallback_cycles)
    ned = np.stack([np.interp(t, tr[:, 0], tr[:, i]) for i in (1, 2, 3)], axis=1)
    enu = np.stack([ned[:, 1], ned[:, 0], -ned[:, 2]], axis=1)  # NED → ENU, as frames.py
    ref = np.stack([c[f"p_ref_{k}"][sel] for k in "xyz"], axis=1)
    rms = float(np.sqrt(np.mean(np.sum((enu - ref) ** 2, axis=1))))
    qx, qy = tr[:, 5], tr[:, 6]
    flying = (tr[:, 0] >= t[0] - WINDOW_S[0]) & (tr[:, 0] <= t[-1])
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (qx**2 + qy**2), -1, 1)))[flying]
    return Result(rate_hz, latency_ms, outcome, rms, float(tilt.max()), rep.fallback_cycles)


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--rates", default="100,50,25")
    ap.add_argument("--latencies-ms", default="0,50,60,70,80,90,100")
    ap.add_argument("--gains-xy", help="k_p,k_v,σ_p,σ_v over the flight preset's (2,2.5,1,1)")
    ap.add_argument("--gains-z", help="k_p,k_v,σ_p,σ_v over the flight preset's (2,2.5,0.5,0.5)")
    args = ap.parse_args()

    def gains(text: str | None) -> tuple[float, float, float, float] | None:
        if text is None:
            return None
        k_p, k_v, s_p, s_v = (float(x) for x in text.split(","))
        return (k_p, k_v, s_p, s_v)

    law = LawSettings(
        preset="flight", gravity=9.80665, gains_xy=gains(args.gains_xy), gains_z=gains(args.gains_z)
    )
    rates = [float(x) for x in args.rates.split(",")]
    lats = [float(x) for x in args.latencies_ms.split(",")]
    results: list[Result] = []
    for r in rates:
        for lat in lats:
            with tempfile.TemporaryDirectory() as tmp:
                res = fly_once(r, lat, Path(tmp), law)
            results.append(res)
            print(
                f"{r:g} Hz, {lat:g} ms: {res.outcome}, RMS {res.rms_truth_m * 100:.1f} cm, "
                f"tilt {res.max_tilt_deg:.1f}°, fallbacks {res.fallbacks}",
                flush=True,
            )
    print("\n| rate | latency | outcome | RMS vs truth (15–25 s) | max tilt | tracks |")
    print("|---|---|---|---|---|---|")
    for res in results:
        print(
            f"| {res.rate_hz:g} Hz | {res.latency_ms:g} ms | {res.outcome} | "
            f"{res.rms_truth_m * 100:.1f} cm | {res.max_tilt_deg:.1f}° | "
            f"{'yes' if res.tracks else 'no'} |"
        )
    print("\ndelay margin (the largest latency that tracks; + half a period, the sample-and-hold):")
    for r in rates:
        ok = [x.latency_ms for x in results if x.rate_hz == r and x.tracks]
        if ok:
            m = max(ok)
            print(f"  {r:g} Hz: {m:g} ms of latency, {m + 500 / r:.0f} ms with the hold")
        else:
            print(f"  {r:g} Hz: none tracks")


if __name__ == "__main__":
    main()
