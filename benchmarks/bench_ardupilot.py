"""Benchmark against the real ArduCopter 4.7-dev SITL: the figures of the tests' flights.

Prints its figures (not a test; nothing in it can fail on a number). Flies the same runs as
``tests/ardupilot`` on one ArduCopter boot (:func:`tests.ardupilot.campaign.fly_campaign`: the
GUID_OPTIONS refusal, the hover with ``--fix-guid-options``, the paper's route, the paper's route
taken over by a ground station's BRAKE) and measures them from ArduCopter's dataflash log only:
RMS error against EKF3's estimate (XKF1 core 0) and the simulator's truth (SIM2), the
estimate's own error, the hover thrust against ArduCopter's throttle out (CTUN.ThO) in the
still hover, and the setpoints GUIDED took (GUIA).

    .venv/bin/python benchmarks/bench_ardupilot.py [--speed 4] [--instance 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.ardupilot.campaign import HOVER_S, PAPER_S, fly_campaign  # noqa: E402
from tests.ardupilot.flights import INSTANCE, SPEED, armed_at, route_figures  # noqa: E402
from tests.ardupilot.sitl import ardupilot_missing_reason  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=SPEED, help="ArduCopter's -s (default 4)")
    ap.add_argument("--instance", type=int, default=INSTANCE, help="ArduCopter's -I (default 3)")
    args = ap.parse_args()
    reason = ardupilot_missing_reason()
    if reason:
        print(f"skipped: {reason}")
        return 0
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench-ardupilot-") as tmp:
        c = fly_campaign(Path(tmp), args.instance, args.speed)
        df = c.dataflash
        assert df is not None
        print(f"ArduCopter -s {args.speed:g}: {time.monotonic() - t0:.0f} s of wall time")
        print(f"GUID_OPTIONS read: {c.guid_options}")
        for f in c.flights.values():
            r = f.report
            print(
                f"{f.name}: exit {f.returncode}, outcome {r.get('outcome')!r} "
                f"({r.get('reason', '')}); {f.notes}"
            )
        for name, route_s in (("hover", HOVER_S), ("paper", PAPER_S)):
            f = c.flight(name)
            if f.returncode != 0:
                continue
            t_arm = armed_at(df, f)
            for label, w in (("route", (0.0, route_s)), ("last 5 s", (route_s - 5, route_s))):
                fig = route_figures(f, df, t_arm, w)
                print(
                    f"  {name} {label}: RMS {fig.rms_estimate_m * 100:.1f} cm vs XKF1, "
                    f"{fig.rms_truth_m * 100:.1f} cm vs SIM2; estimate vs truth RMS "
                    f"{fig.rms_estimate_vs_truth_m * 100:.1f} cm, max "
                    f"{fig.max_estimate_vs_truth_m * 100:.1f} cm"
                )
            a = f.anchor()
            w1 = a.t0_s + f.takeoff_s() + route_s
            ctun = df.msg("CTUN", w1 - 5.0, w1)
            guia = df.msg("GUIA", t_arm, w1)["t_s"]
            print(
                f"  {name}: hover thrust {f.report.get('hover_thrust', np.nan):.4f} (ArduCopter's "
                f"ThO {np.mean(ctun['ThO']):.4f} over the last 5 s); {guia.size} GUIA, largest "
                f"gap {np.max(np.diff(guia)) * 1e3:.0f} ms"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
