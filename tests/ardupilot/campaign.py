"""The runs of ``vt-offboard fly`` that the ArduCopter tests judge, on one ArduCopter boot.

:func:`fly_campaign` boots ArduCopter (instance 3, ``-s 4``) and, in this order (the one the
GUID_OPTIONS verdicts need: the boot's default first, then the fix, which persists):

1. ``refused``: the hover without ``--fix-guid-options`` (GUID_OPTIONS 0: fly must refuse);
2. ``hover``: ``--fix-guid-options --trajectory hover --duration 10``;
3. ``paper``: ``--trajectory paper --duration 20``;
4. ``pilot``: the paper's route again, which the ground station takes over mid-route with BRAKE
   (:func:`pilot_brakes_mid_route`);
5. ``soft``: the paper's route on a vehicle with softer input shaping: the ground station sets
   ATC_ACCEL_R_MAX and ATC_ACCEL_P_MAX to :data:`SOFT_ACCEL_CDSS` first (a large frame's
   tuning), so ArduCopter's reported rate target lags our larger steps for a few of its steps.

The ground station reads GUID_OPTIONS (PARAM_VALUE) at boot and after runs 1 and 2. Then
ArduCopter is stopped (SIGTERM) and its dataflash log read. The tests' (``test_arducopter.py``);
the benchmark, ``benchmarks/bench_ardupilot.py``, flies fresh boots of its own.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.ardupilot.flights import INSTANCE, SPEED, Flight, fly, wait_armed_guided
from tests.ardupilot.gcs import BRAKE, LAND, GroundStation
from tests.ardupilot.records import Dataflash, read_dataflashes
from tests.ardupilot.sitl import start_arducopter

HOVER = ("--trajectory", "hover", "--duration", "10")
PAPER = ("--trajectory", "paper", "--duration", "20")
HOVER_S, PAPER_S = 10.0, 20.0
#: ATC_ACCEL_R_MAX / ATC_ACCEL_P_MAX of the ``soft`` run (cdeg/s²; the default is 110000,
#: ArduPilot's documented "Slow" 72000): 3.14 rad/s², 7.9 mrad/s per 400 Hz step, so that
#: every flight has reports between our commands (2-20 of ~225 in 6 flights; 0-2 at 110000)
SOFT_ACCEL_CDSS = 18000.0
SOFT_PARAMS = ("ATC_ACCEL_R_MAX", "ATC_ACCEL_P_MAX")
#: when the pilot acts: ArduPilot seconds after arming (fly's 5 s transfer, then 5 s of route)
PILOT_AT_S = 10.0


@dataclass
class Campaign:
    """Everything one ArduCopter boot flew, and what the ground station read around it."""

    flights: dict[str, Flight] = field(default_factory=dict)
    #: GUID_OPTIONS as ArduCopter's PARAM_VALUE gave it: (value, param_type), by when read
    guid_options: dict[str, tuple[float, int]] = field(default_factory=dict)
    #: the ``soft`` run's parameters as ArduCopter's PARAM_VALUE gave them back
    soft_params: dict[str, float] = field(default_factory=dict)
    dataflash: Dataflash | None = None
    console: str = ""

    def flight(self, name: str) -> Flight:
        """The run called ``name``."""
        return self.flights[name]


def pilot_brakes_mid_route(gcs: GroundStation, proc: subprocess.Popen[bytes], f: Flight) -> None:
    """Mid-route the ground station switches ArduCopter to BRAKE (DO_SET_MODE 1, 17), as a
    pilot flipping a switch; fly must still be flying then. When fly has exited, the vehicle is
    the pilot's for 2 s of ArduPilot time, then the ground station lands it (LAND).

    BRAKE rather than LOITER: this SITL's RC throttle sits at 1000 µs (the log's RCIN.C3), so
    in LOITER the pilot's stick would command the full descent rate; BRAKE holds position
    without a stick, and it is not a mode the bridge ever asks for by default (LAND)."""
    t_arm = wait_armed_guided(gcs, proc, 60.0 / SPEED + 30.0)
    t_act = t_arm + PILOT_AT_S
    gcs.wait_flying(
        proc,
        "the route",
        lambda h: h.time_boot_ms / 1000 >= t_act,
        2 * PILOT_AT_S / SPEED + 20.0,
        before="the pilot acted",
    )
    f.events["pilot"] = gcs.ap_time_s()
    f.acks["pilot"] = gcs.set_mode(BRAKE)
    gcs.wait_exit(proc, 30.0)
    gcs.wait_ap_s(2.0, 2.0 / SPEED + 10.0)
    f.events["gcs_land"] = gcs.ap_time_s()
    f.acks["gcs_land"] = gcs.set_mode(LAND)


def fly_campaign(workdir: Path, instance: int = INSTANCE, speed: float = SPEED) -> Campaign:
    """One ArduCopter boot in ``workdir``, the five runs in their order, ArduCopter stopped
    (SIGTERM) and its dataflash log read."""
    c = Campaign()
    with start_arducopter(workdir / "sitl", instance, speed) as sitl:
        gcs = sitl.gcs
        assert gcs is not None
        c.guid_options["boot"] = gcs.read_param("GUID_OPTIONS")
        c.flights["refused"] = fly(sitl, "refused", HOVER, workdir / "refused")
        c.guid_options["after refusal"] = gcs.read_param("GUID_OPTIONS")
        c.flights["hover"] = fly(sitl, "hover", ("--fix-guid-options", *HOVER), workdir / "hover")
        c.guid_options["after fix"] = gcs.read_param("GUID_OPTIONS")
        c.flights["paper"] = fly(sitl, "paper", PAPER, workdir / "paper")
        c.flights["pilot"] = fly(
            sitl, "pilot", PAPER, workdir / "pilot", pilot=pilot_brakes_mid_route
        )
        for name in SOFT_PARAMS:
            got = gcs.param_set(name, SOFT_ACCEL_CDSS, mavlink.MAV_PARAM_TYPE_REAL32)
            c.soft_params[name] = float(got.param_value)
        c.flights["soft"] = fly(sitl, "soft", PAPER, workdir / "soft")
        sitl.stop()
        c.console = sitl.console_text()
        c.dataflash = read_dataflashes(sitl.dataflash_logs())
    return c
