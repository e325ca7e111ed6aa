"""``[flight]``: how ``fly`` and ``demo`` fly (:class:`FlightSettings`): arming, rates, logs, the
health gates, the flight extensions (named deviations from the paper, :mod:`vt_offboard.flight`)."""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import ClassVar, Literal

from sitl_mock.declare import setting
from vt_offboard.control.presets import EXTENSIONS
from vt_offboard.errors import ConfigError
from vt_offboard.settings.base import MAX_FLY_S, Checked

if typing.TYPE_CHECKING:
    from vt_offboard.flight import FlightConfig
    from vt_offboard.mavlink.health import HealthOptions


@dataclass(frozen=True)
class FlightSettings(Checked):
    """How ``fly`` and ``demo`` fly: :class:`vt_offboard.bridge.FlyConfig` and
    :class:`vt_offboard.flight.FlightConfig`."""

    TITLE: ClassVar[str] = "flight"

    arm: bool = setting(False, "arm the vehicle (otherwise it must be armed)")
    autopilot: Literal["auto", "px4", "ardupilot"] = setting(
        "auto", "autopilot flavour (auto: from the HEARTBEAT)"
    )
    duration: float = setting(
        20.0,
        "time on the route, after the --takeoff-s transfer (autopilot clock)",
        "s",
        gt=0,
        le=MAX_FLY_S,
    )
    rate_hz: float = setting(
        100.0,
        "minimum setpoint rate (20..500); setpoints also follow each attitude sample",
        "Hz",
        ge=20,
        le=500,
    )
    log_dir: str | None = setting(
        None,
        "directory for flight.npz (columnar log) and flight.tlog (all MAVLink traffic); never "
        "overwritten: when it already holds a flight, DIR-2, DIR-3, … is used; checked writable "
        "and with room for the flight before anything is sent (exit 2). Default: a new "
        "logs/YYYY-MM-DD/HH-MM-SS/ under the current directory, as PX4 and ArduPilot log every "
        "flight",
        option="--log",
        aliases=("--out",),
    )
    no_log: bool = setting(False, "write no log at all (said at the start and the end)")
    no_plots: bool = setting(
        False, "after the flight, no plots and no replay report in the log directory"
    )
    dry_run: bool = setting(
        False,
        "connect, read the parameters, run every pre-flight check, plan the link, check the "
        "route where the vehicle stands, print what would be flown, and exit (0, or the "
        "refusal's code) having sent nothing that changes the vehicle: no mode, arming, "
        "parameter write or setpoint",
    )
    quiet: bool = setting(False, "no live status line", option="--quiet", aliases=("-q",))
    on_exit: Literal["land", "hold"] = setting(
        "land", "what the autopilot does when the flight ends"
    )
    realtime: bool = setting(
        False,
        "raise the bridge's scheduling priority (SCHED_FIFO, else nice -10) where the OS "
        "permits it; a warning otherwise",
    )
    wait_landed: bool = setting(False, "after --on-exit land, wait until the autopilot disarms")
    hover_thrust: float | None = setting(
        None,
        "normalised hover thrust (default: MPC_THR_HOVER / MOT_THST_HOVER, else 0.5)",
        gt=0.05,
        lt=0.95,
    )
    no_hover_estimate: bool = setting(False, "do not adapt the hover thrust in flight")
    drag_per_mass: float | None = setting(
        None,
        "linear drag per unit mass, fed forward along the reference through g(t) (deviation "
        "from the paper; PX4 SIH: SIH_KDV / SIH_MASS = 1.0); with --drag-max, where its "
        "in-flight estimate starts; unless given, the law preset's (flight 0.5, paper 0)",
        "1/s",
        metavar="K_D",
        ge=0,
        le=100,
    )
    drag_max: float | None = setting(
        None,
        "estimate the drag per unit mass in flight, from the IMU across the thrust axis, within "
        "[0, K_MAX], starting from --drag-per-mass (deviation from the paper; 0 = off: the drag "
        "is --drag-per-mass, fixed); unless given, the law preset's (flight 2, paper 0)",
        "1/s",
        metavar="K_MAX",
        ge=0,
        le=100,
    )
    disturbance_bw: float | None = setting(
        None,
        "bandwidth of the disturbance observer whose estimate enters g(t) (deviation from the "
        "paper; 0 = off); unless given, the law preset's (flight 4.5, paper 0)",
        "rad/s",
        metavar="RAD_S",
        ge=0,
        le=100,
    )
    rate_source: Literal["omega-cl", "tau-cl"] = setting(
        "omega-cl", "body rates from ω^cl (25) directly, or from τ^cl (31) integrated"
    )
    yaw: Literal["hold", "follow"] = setting(
        "hold", "hold the start heading, or face along the reference velocity"
    )
    frame: Literal["start", "local"] = setting(
        "start",
        "route relative to the vehicle at the start (x along its heading), or in the "
        "autopilot's local frame (ENU of its NED origin)",
    )
    takeoff_s: float = setting(
        5.0,
        "transfer from the start to the route's first point, rest to rest, C⁴",
        "s",
        gt=0,
        le=600,
    )
    ramp_s: float = setting(
        4.0,
        "gentle start along the route: its clock speeds up from 0 to 1 over this",
        "s",
        ge=0,
        le=600,
    )
    fix_guid_options: bool = setting(
        False, "ArduPilot: set GUID_OPTIONS bit 3 so thrust is read as thrust"
    )
    take_over: bool = setting(
        False,
        "start even though the vehicle is already armed in OFFBOARD/GUIDED, i.e. another "
        "controller is flying it: this bridge takes the vehicle from it (without: refused, "
        "exit 5)",
    )
    lockstep: bool = setting(
        False,
        "the autopilot's simulated clock waits for our answers (sitl-mock --lockstep): take its "
        "time from its attitude samples alone, never from the wall clock; every setpoint is "
        "stamped with the time_boot_ms of the sample it answers",
    )
    # -- health gates (vt_offboard.mavlink.health) -----------------------------------------
    min_battery_pct: float = setting(
        30.0,
        "refuse to start below this battery level (SYS_STATUS / BATTERY_STATUS; a level the "
        "autopilot does not report is not checked)",
        "percent",  # not "%": argparse formats the help
        ge=0,
        le=100,
    )
    land_battery_pct: float = setting(
        20.0,
        "in flight, below this battery level: hand over and land (must be below --min-battery-pct)",
        "percent",  # not "%": argparse formats the help
        ge=0,
        le=100,
    )
    wait_ready_s: float = setting(
        60.0,
        "how long fly waits for the vehicle to become ready (sensors, battery, GPS fix, "
        "estimator), saying what it waits for, before it refuses (exit 5)",
        "s",
        ge=0,
        le=3600,
    )
    skip_sensors_check: bool = setting(
        False, "do not refuse for a sensor SYS_STATUS reports unhealthy (gyro, accelerometer, …)"
    )
    skip_battery_check: bool = setting(
        False, "ignore the battery: neither --min-battery-pct nor --land-battery-pct"
    )
    skip_gps_check: bool = setting(
        False, "fly without a 3D GPS fix (indoors, on vision): GPS_RAW_INT not checked"
    )
    skip_estimator_check: bool = setting(
        False,
        "do not wait for the estimator's attitude, velocity and position flags, nor hand over "
        "when they are lost in flight (the supervisor's staleness checks remain)",
    )

    def health_options(self) -> HealthOptions:
        """The health gates' options (:class:`~vt_offboard.mavlink.health.HealthOptions`);
        ConfigError when ``--land-battery-pct`` is not below ``--min-battery-pct`` (checked
        here, not per field: each alone is valid, and a group built one field at a time must
        be)."""
        from vt_offboard.mavlink.health import HealthOptions  # noqa: PLC0415 (pymavlink)

        if not self.skip_battery_check and self.land_battery_pct >= self.min_battery_pct:
            raise ConfigError(
                f"--land-battery-pct ({self.land_battery_pct:g}) must be below "
                f"--min-battery-pct ({self.min_battery_pct:g})"
            )
        skipped = {
            "sensors": self.skip_sensors_check,
            "battery": self.skip_battery_check,
            "gps": self.skip_gps_check,
            "estimator": self.skip_estimator_check,
        }
        return HealthOptions(
            min_battery_pct=self.min_battery_pct,
            land_battery_pct=self.land_battery_pct,
            skip=frozenset(name for name, skip in skipped.items() if skip),
        )

    def flight_config(self, preset: str) -> FlightConfig:
        """The :class:`~vt_offboard.flight.FlightConfig` (extensions: the option, else the
        law preset's)."""
        from vt_offboard.flight import FlightConfig  # noqa: PLC0415

        ext = EXTENSIONS[preset]
        return FlightConfig(
            estimate_hover=not self.no_hover_estimate,
            drag_per_mass=ext["drag_per_mass"]
            if self.drag_per_mass is None
            else self.drag_per_mass,
            drag_max=ext["drag_max"] if self.drag_max is None else self.drag_max,
            disturbance_bw=(
                ext["disturbance_bw"] if self.disturbance_bw is None else self.disturbance_bw
            ),
            rate_source=self.rate_source,
            yaw=self.yaw,
            frame=self.frame,
            takeoff_s=self.takeoff_s,
            ramp_s=self.ramp_s,
        )
