"""The in-flight battery gate against the real PX4 v1.16 SIH: a battery that drains below
``--land-battery-pct`` mid-route makes ``vt-offboard fly`` hand the vehicle over to land
(outcome ``health``, exit 0: handed over and confirmed, the README's exit-code table), and PX4's
own ULog shows why and by whom.

PX4's battery simulator (``battery_simulator``, on in SIH: ``SIM_BAT_ENABLE`` 1) drains 100 %
per ``SIM_BAT_DRAIN`` seconds of PX4's time while armed, never below ``SIM_BAT_MIN_PCT``, and is
full again when disarmed; the ground station (:mod:`tests.px4.gcs`, PARAM_SET on PX4's GCS link)
sets a 15 s drain and a 16 % floor before the flight. 16 % is above PX4's own ``BAT_LOW_THR``
(15 %), so PX4's low-battery reaction (``COM_LOW_BAT_ACT`` 3 in SITL: warn at low, return at
critical, land at emergency) never acts: what lands the vehicle is our gate alone. From 100 %
at arming the battery crosses 20 % at 12 s: 7 s into the route, after the 5 s transfer.

The verdicts, from PX4's ULog (pyulog): ``battery_status.remaining`` (when PX4's battery went
below the threshold, interpolated: it drains linearly), ``vehicle_command`` (our NAV_LAND, from
system 245) and ``vehicle_status`` (OFFBOARD → AUTO_LAND without a failsafe, mid-route). One
flight on PX4 instance 4 at 2× real time, PX4 and the bridge at nice −10 where permitted; about
35 s. Skipped, with the reason, where ``../shared/peers/px4-sitl`` is absent.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog

from tests.px4.gcs import GroundStation
from tests.px4.records import (
    ARMING_ARMED,
    NAV_AUTO_LAND,
    NAV_OFFBOARD,
    px4_commands,
    px4_timeline,
    topic,
)
from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4
from vt_offboard.flightlog import read_flight_log

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_missing_reason() is not None, reason=str(px4_missing_reason())),
]

INSTANCE = 4
SPEED = 2.0
NICE = -10
OURS = 245  # fly's MAVLink system id (its default)
LAND_PCT = 20.0  # fly's --land-battery-pct (its default)
DRAIN_S, FLOOR_PCT = 15.0, 16.0  # SIM_BAT_DRAIN (s of PX4 time), SIM_BAT_MIN_PCT
TAKEOFF_S, DURATION_S = 5.0, 20.0  # fly's default transfer; the route's length
#: from PX4's battery below the threshold to our NAV_LAND (PX4 s): the BATTERY_STATUS (1 Hz
#: asked) or SYS_STATUS (2 Hz) that says so, its way over the link, one loop pass
PROMPT_S = 1.5


def _fly_command(connect: str, log_dir: Path) -> list[str]:
    return [
        *realtime_prefix(NICE),
        sys.executable,
        *("-m", "vt_offboard.cli", "fly", "--connect", connect, "--arm", "--no-plots"),
        *("--trajectory", "paper", "--duration", f"{DURATION_S:g}"),
        # 50 Hz and a 0.2 s wall-time stale limit at 2x, as the other PX4 flights
        *("--rate-hz", "50", "--stale-s", f"{0.2 * SPEED:g}"),
        *("--land-battery-pct", f"{LAND_PCT:g}", "--log", str(log_dir)),
    ]


def test_a_draining_battery_hands_over_to_land_mid_route(tmp_path: Path) -> None:
    log_dir = tmp_path / "fly"
    err_path = tmp_path / "fly.err"
    with start_px4(tmp_path, instance=INSTANCE, speed=SPEED, tries=1, nice=NICE) as px4:
        with GroundStation(px4.instance) as gcs, err_path.open("wb") as err:
            gcs.wait("PX4's HEARTBEAT", lambda h: h.heartbeats > 0, 20.0)
            assert gcs.set_param_px4("SIM_BAT_DRAIN", DRAIN_S) == DRAIN_S
            assert gcs.set_param_px4("SIM_BAT_MIN_PCT", FLOOR_PCT) == FLOOR_PCT
            proc = subprocess.Popen(
                _fly_command(px4.connect, log_dir), stdout=subprocess.DEVNULL, stderr=err
            )
            try:
                end = time.monotonic() + 90.0
                while proc.poll() is None and time.monotonic() < end:
                    gcs.spin(0.05)
            finally:
                if proc.poll() is None:
                    proc.kill()
                returncode = proc.wait(timeout=30)
            if gcs.heard.armed:  # the landing logged a moment (PX4 logs until the disarm)
                gcs.wait_px4_s(1.0, 10.0)
        px4.stop()
        ulogs = px4.ulogs()
    stderr = err_path.read_text(errors="replace")
    assert ulogs, f"PX4 wrote no ULog; fly said:\n{stderr[-3000:]}"
    report = read_flight_log(log_dir).meta["report"]
    assert report["outcome"] == "health", f"{report['outcome']}: {report['reason']}\n{stderr}"
    assert report["reason"].startswith("battery "), report["reason"]
    assert report["reason"].endswith(f"< --land-battery-pct {LAND_PCT:g}"), report["reason"]
    assert returncode == 0, stderr[-3000:]

    u = ULog(str(ulogs[0]), ["battery_status", "vehicle_command", "vehicle_status"])
    tl = px4_timeline(u)
    flying = [
        i
        for i, s in enumerate(tl)
        if s.nav_state == NAV_OFFBOARD and s.arming_state == ARMING_ARMED
    ]
    assert flying, f"PX4 never flew OFFBOARD armed: {tl}"
    t_arm = tl[flying[0]].t_s
    i_out = next((i for i in range(flying[0], len(tl)) if i not in flying), None)
    assert i_out is not None, "PX4's ULog ends in OFFBOARD"
    t_out, after = tl[i_out].t_s, tl[i_out]

    # PX4's battery, as it logged it: when it went below the threshold
    bat = topic(u, "battery_status")
    tb, rem = bat["timestamp"] * 1e-6, bat["remaining"].astype(float)
    armed_b = tb >= t_arm
    below = armed_b & (rem < LAND_PCT / 100)
    assert below.any(), f"PX4's battery never went below {LAND_PCT:g} % (lowest {rem.min():.3f})"
    k = int(np.argmax(below))  # the first sample below; the one before is still above
    t_cross = float(np.interp(LAND_PCT / 100, rem[k - 1 : k + 1][::-1], tb[k - 1 : k + 1][::-1]))
    route0 = t_arm + TAKEOFF_S
    print(
        f"armed {t_arm:.2f} s; battery below {LAND_PCT:g} % at {t_cross:.2f} s "
        f"(route {t_cross - route0:.2f} s); PX4 left OFFBOARD at {t_out:.2f} s for nav_state "
        f"{after.nav_state}; fly: {report['reason']}"
    )
    assert route0 + 2.0 < t_cross < route0 + DURATION_S - 5.0, "the crossing is not mid-route"

    # our command, PX4's reaction
    lands = [
        c
        for c in px4_commands(u)
        if c.source_system == OURS and c.command == mavlink.MAV_CMD_NAV_LAND and c.t_s >= t_arm
    ]
    assert lands, "PX4 received no NAV_LAND from us"
    t_cmd = lands[0].t_s
    assert t_cross <= t_cmd <= t_cross + PROMPT_S, (
        f"our NAV_LAND at {t_cmd:.2f} s, PX4's battery below {LAND_PCT:g} % at {t_cross:.2f} s"
    )
    assert float(np.interp(t_cmd, tb, rem)) < LAND_PCT / 100
    assert after.nav_state == NAV_AUTO_LAND and not after.failsafe, (
        f"PX4 left OFFBOARD into nav_state {after.nav_state} (failsafe {after.failsafe})"
    )
    assert t_cmd <= t_out <= t_cmd + 1.0, f"OFFBOARD left at {t_out:.2f} s, our LAND {t_cmd:.2f} s"
    assert t_out < route0 + DURATION_S, "the hand-over came after the route's end"
    assert not any(s.failsafe for s in tl[flying[0] : i_out]), "a PX4 failsafe while flying"
