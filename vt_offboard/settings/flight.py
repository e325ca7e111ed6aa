"""``[flight]``: how the law flies, declared once (:class:`FlightConfig`), and how ``fly`` and
``demo`` fly (:class:`FlightSettings`): arming, rates, logs, the health gates, the start segment
and the flight extensions (named deviations from the paper, :mod:`vt_offboard.flight`).

:class:`FlightConfig` is the object :class:`vt_offboard.flight.FlightLaw` reads; every field is
declared here once, with its default, unit and bounds. The options of :class:`FlightSettings`
that set one of its fields are that field's declaration (:func:`_option_of`): the same default
and bounds, or, where the option's "unless given" is None (the autopilot's hover parameter, the
law preset's extensions), the same bounds; :meth:`FlightSettings.flight_config` fills those in."""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

from sitl_mock.declare import setting
from vt_offboard.control.presets import EXTENSIONS
from vt_offboard.errors import ConfigError
from vt_offboard.settings.base import MAX_FLY_S, Checked, declared

if typing.TYPE_CHECKING:
    from vt_offboard.mavlink.health import HealthOptions


@dataclass(frozen=True)
class FlightConfig(Checked):
    """How the law's outputs become a MAVLink command (:class:`vt_offboard.flight.FlightLaw`).

    ``hover_thrust`` (0..1) is the normalised thrust that balances gravity; ``thrust_norm =
    T / g × hover_thrust`` (clipped to ``thrust_limits``). With ``estimate_hover`` it is refined
    in flight by :class:`~vt_offboard.flight.HoverThrustKF` (``hover_drift_per_s``: how fast the
    true value may drift, relative, per √s; ``imu_noise_m_s2``: the accelerometer's noise per
    sample). ``rate_source``: ``omega-cl`` sends ``ω^cl`` (25); ``tau-cl`` integrates ``τ^cl``
    (31) into a rate reference. ``yaw``: ``hold`` the start heading or ``follow`` the reference
    velocity, with a P law (``yaw_gain``, 1/s) and a rate limit (rad/s). ``frame``: ``start``
    anchors the trajectory at the vehicle; ``local`` reads it in the autopilot's local frame (ENU
    of its NED origin). ``takeoff_s`` and ``ramp_s``: the
    :class:`~vt_offboard.flight.StartSegment` (a transfer to the route's first point, then a
    gentle start along it).

    Flight extensions (deviation from the paper, :mod:`vt_offboard.flight`): ``drag_per_mass``
    (1/s) is the linear drag per unit mass fed forward along the reference; with ``drag_max`` > 0
    (1/s) it is only where :class:`~vt_offboard.flight.DragEstimator` starts, and the drag is
    estimated in flight within ``[0, drag_max]`` (``drag_tau_s`` its smoothing stages,
    ``drag_drift_per_s`` how fast it may drift, per √s, ``drag_min_speed_m_s`` the horizontal
    speed of the reference from which it learns); ``disturbance_bw`` (rad/s, 0 = off) the
    bandwidth of :class:`~vt_offboard.flight.DisturbanceObserver`, ``disturbance_tau_s`` its
    smoothing stages and ``disturbance_max`` (xy, z; m/s²) the bound of its estimate
    (:func:`~vt_offboard.flight.observer_bounds`: with ``τ``, those of its derivatives). All of
    them 0 (the ``paper`` preset's): the paper's law.

    Each field is checked on its own (its bounds, :class:`Checked`), then the relations: the
    hover thrust within its bounds, the bounds and the thrust limits in order, the drag
    estimate's start within its bound.
    """

    hover_thrust: float = setting(
        0.5, "normalised hover thrust, where its estimate starts", gt=0.05, lt=0.95
    )
    estimate_hover: bool = setting(True, "refine the hover thrust in flight (HoverThrustKF)")
    hover_bounds: tuple[float, float] = setting(
        (0.1, 0.9), "the hover thrust's estimate stays within these", gt=0, lt=1
    )
    hover_drift_per_s: float = setting(
        0.001, "how fast the true hover thrust may drift, relative, per √s", "1/√s", gt=0, le=1
    )
    imu_noise_m_s2: float = setting(
        1.0, "the accelerometer's noise per sample", "m/s²", gt=0, le=100
    )
    thrust_limits: tuple[float, float] = setting(
        (0.0, 1.0), "the normalised thrust command's range", ge=0, le=1
    )
    rate_source: Literal["omega-cl", "tau-cl"] = setting(
        "omega-cl", "body rates from ω^cl (25) directly, or from τ^cl (31) integrated"
    )
    yaw: Literal["hold", "follow"] = setting(
        "hold", "hold the start heading, or face along the reference velocity"
    )
    yaw_gain: float = setting(1.0, "the yaw law's gain", "1/s", ge=0, le=100)
    max_yaw_rate: float = setting(1.0, "the yaw law's rate limit", "rad/s", gt=0, le=100)
    max_rate: float = setting(3.0, "the body-rate command's limit", "rad/s", gt=0, le=100)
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
    drag_per_mass: float = setting(
        0.0,
        "linear drag per unit mass, fed forward along the reference through g(t) (deviation "
        "from the paper); with drag_max, where its in-flight estimate starts",
        "1/s",
        metavar="K_D",
        ge=0,
        le=100,
    )
    drag_max: float = setting(
        0.0,
        "estimate the drag per unit mass in flight within [0, K_MAX] (deviation from the "
        "paper; 0 = off)",
        "1/s",
        metavar="K_MAX",
        ge=0,
        le=100,
    )
    drag_tau_s: float = setting(0.3, "the drag estimate's smoothing stages", "s", ge=0.05, le=10)
    drag_drift_per_s: float = setting(
        0.01, "how fast the drag may drift, per √s", "1/s per √s", gt=0, le=10
    )
    drag_min_speed_m_s: float = setting(
        0.3, "the reference's horizontal speed from which the drag is learnt", "m/s", ge=0, le=100
    )
    disturbance_bw: float = setting(
        0.0,
        "bandwidth of the disturbance observer whose estimate enters g(t) (deviation from the "
        "paper; 0 = off)",
        "rad/s",
        metavar="RAD_S",
        ge=0,
        le=100,
    )
    disturbance_tau_s: float = setting(
        0.2, "the disturbance estimate's smoothing stages", "s", ge=0.01, le=10
    )
    disturbance_max: tuple[float, float] = setting(
        (3.0, 2.0),
        "the disturbance estimate's bound b (xy, z): |ŵ_i| ≤ b_i, |ŵ̇_i| ≤ 2 b_i/τ, |ŵ̈_i| ≤ "
        "4 b_i/τ² at every time, added to the route's need of g(t)'s box (assumption (2))",
        "m/s²",
        ge=0,
        le=100,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        lo, hi = self.hover_bounds
        if not lo < hi:
            raise ConfigError(
                f"hover thrust bounds must satisfy 0 < lo < hi < 1, got {self.hover_bounds}"
            )
        if not lo <= self.hover_thrust <= hi:
            raise ConfigError(
                f"hover thrust {self.hover_thrust} outside its bounds {self.hover_bounds}"
            )
        if not self.thrust_limits[0] < self.thrust_limits[1]:
            raise ConfigError(f"thrust limits must lie in [0, 1], got {self.thrust_limits}")
        if self.drag_max > 0 and self.drag_per_mass > self.drag_max:
            raise ConfigError(
                f"the drag estimate starts at the drag per unit mass ({self.drag_per_mass:g}/s), "
                f"which must lie within its bound [0, {self.drag_max:g}]/s"
            )


def _option_of(name: str, **changes: Any) -> Any:
    """:class:`FlightConfig`'s declaration of ``name`` as an option of :class:`FlightSettings`
    (:func:`~vt_offboard.settings.base.declared`)."""
    return declared(FlightConfig, name, **changes)


@dataclass(frozen=True)
class FlightSettings(Checked):
    """How ``fly`` and ``demo`` fly: :class:`vt_offboard.fly_config.FlyConfig` and, through
    :meth:`flight_config`, :class:`FlightConfig` (whose declarations its law options are)."""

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
    hover_thrust: float | None = _option_of(
        "hover_thrust",
        default=None,
        help="normalised hover thrust (default: MPC_THR_HOVER / MOT_THST_HOVER, else 0.5)",
    )
    no_hover_estimate: bool = setting(False, "do not adapt the hover thrust in flight")
    drag_per_mass: float | None = _option_of(
        "drag_per_mass",
        default=None,
        help="linear drag per unit mass, fed forward along the reference through g(t) (deviation "
        "from the paper; PX4 SIH: SIH_KDV / SIH_MASS = 1.0); with --drag-max, where its "
        "in-flight estimate starts; unless given, the law preset's (flight 0.5, paper 0)",
    )
    drag_max: float | None = _option_of(
        "drag_max",
        default=None,
        help="estimate the drag per unit mass in flight, from the IMU across the thrust axis, "
        "within [0, K_MAX], starting from --drag-per-mass (deviation from the paper; 0 = off: "
        "the drag is --drag-per-mass, fixed); unless given, the law preset's (flight 2, paper 0)",
    )
    disturbance_bw: float | None = _option_of(
        "disturbance_bw",
        default=None,
        help="bandwidth of the disturbance observer whose estimate enters g(t) (deviation from "
        "the paper; 0 = off); unless given, the law preset's (flight 4.5, paper 0)",
    )
    rate_source: Literal["omega-cl", "tau-cl"] = _option_of("rate_source")
    yaw: Literal["hold", "follow"] = _option_of("yaw")
    frame: Literal["start", "local"] = _option_of("frame")
    takeoff_s: float = _option_of("takeoff_s")
    ramp_s: float = _option_of("ramp_s")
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
        """The :class:`FlightConfig` these options set (extensions: the option, else the law
        preset's; the hover thrust: :class:`~vt_offboard.fly_config.FlyConfig`'s, read from the
        autopilot when not given, so left at its default here)."""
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
