"""Typed settings, the one source of every user-facing option: the command line, the TOML keys and
``--help`` are all generated from the dataclasses below, and validated by one function.

Each setting is a dataclass field whose metadata (:class:`Meta`, made by :func:`setting`) holds
its help text, unit, option name and bounds; its type annotation says how text and TOML values
are read (``float``, ``int``, ``bool`` (a flag), ``str``, a ``Literal`` (choices), ``tuple[float,
…]`` (``"a,b,c"`` or a TOML list), ``tuple[str, ...]`` (the ``--trajectory NAME [FILE]`` words),
each optionally ``| None``). A command (:class:`SimulateCommand`, :class:`FlyCommand`,
:class:`DemoCommand`, :class:`ReplayCommand`) is a dataclass of setting groups whose default
factories hold the command's own defaults (``fly`` defaults to the ``flight`` preset and
standard gravity).

Precedence: the command line, then the TOML file (``--config``), then the default. Both sources
go through :func:`check_value`, so a bad value is refused with the same message from either
(exit 2, :class:`~vt_offboard.errors.ConfigError`). TOML keys are the field names (or the long
option without its dashes, ``-`` or ``_``), at the top level or in a table named after their
group (``[law]``, ``[flight]``, ``[limits]``, ``[link]``, ``[trajectory]``, ``[demo]``).

The declaration machinery (:func:`setting`, :class:`Meta`, :class:`Setting`, the reading and
checking of values) is :mod:`sitl_mock.declare`, shared with ``sitl-mock``'s command line (the
mock never imports this package); its errors are re-raised here as ConfigError.

This module never imports the command line (:mod:`vt_offboard.cli` imports it).
"""

# ruff: noqa: RUF009  (setting() returns a dataclasses.field with its metadata)
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import math
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

from sitl_mock import declare as _declare
from sitl_mock.declare import (
    Meta,  # noqa: F401 (re-exported: tests read config.Meta)
    Setting,
    SettingError,
    setting,
    settings_of,
)
from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
)
from vt_offboard.control.barrier import VTheta
from vt_offboard.control.presets import EXTENSIONS, PRESETS
from vt_offboard.errors import ConfigError
from vt_offboard.trajectory import (
    Setpoint,
    Trajectory,
    WaypointRoute,
    circle,
    lissajous,
    load_waypoints,
    paper_trajectory,
)

if typing.TYPE_CHECKING:
    from vt_offboard.flight import FlightConfig
    from vt_offboard.fly_config import FlyConfig
    from vt_offboard.mavlink.health import HealthOptions
    from vt_offboard.mavlink.signing import LinkSecurity
    from vt_offboard.shadow import ShadowConfig
    from vt_offboard.supervisor import SafetyLimits

TRAJECTORIES = ("paper", "hover", "circle", "lissajous", "waypoints")

#: the longest simulation (s of simulated time): 720 000 RK4 steps at the default 5 ms
MAX_SIMULATE_S = 3600.0
#: the longest flight (s): far beyond any battery; the log's space check bounds it further
MAX_FLY_S = 86400.0
#: the highest replay resampling rate (Hz)
MAX_REPLAY_RATE_HZ = 1000.0


# -- the declarations (sitl_mock.declare: shared with the mock's command line) -------------------
@contextlib.contextmanager
def _as_config_error() -> Iterator[None]:
    """The shared machinery's SettingError as this package's ConfigError (exit 2)."""
    try:
        yield
    except SettingError as exc:
        raise ConfigError(str(exc)) from None


def check_value(s: Setting, value: Any) -> Any:
    """A typed value checked against its setting (:func:`sitl_mock.declare.check_value`)."""
    with _as_config_error():
        return _declare.check_value(s, value)


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """``"a,b,c"`` → floats, exactly ``count`` of them, all finite."""
    with _as_config_error():
        return _declare.parse_floats(text, count, what)


def from_text(s: Setting, raw: Any) -> Any:
    """The command line's value → its type (:func:`sitl_mock.declare.from_text`)."""
    with _as_config_error():
        return _declare.from_text(s, raw)


def from_toml(s: Setting, value: Any, where: str) -> Any:
    """A TOML value → its setting's type (:func:`sitl_mock.declare.from_toml`)."""
    with _as_config_error():
        return _declare.from_toml(s, value, where)


# -- the setting groups ---------------------------------------------------------------------------
class Checked:
    """A settings group checks every field on construction (:func:`check_value`), so a group
    built in code is held to the same rules as one read from the command line or TOML."""

    def __post_init__(self) -> None:
        for s in settings_of(type(self)):
            check_value(s, getattr(self, s.name))


_GAINS = "KP,KV,SP,SV"
Gains = tuple[float, float, float, float]


@dataclass(frozen=True)
class LawSettings(Checked):
    """The control law (13)–(32): a preset, and single values that override it (None: the
    preset's). Gains are ``(k_p, k_v, σ_p, σ_v)`` per axis group."""

    TITLE: ClassVar[str] = (
        "control law (defaults: the '{preset}' preset; see vt_offboard/control/presets.py)"
    )

    preset: Literal["paper", "flight"] = setting(
        "paper",
        "gain set: 'paper' (Section V, for its simulation) or 'flight' (a real quadrotor: "
        "stiffer PD, V_θ(s) = 40 s, k_θ = 5); the options below override single values",
    )
    gains: Gains | None = setting(
        None,
        "saturated PD gains on every axis (shorthand for the same --gains-xy and --gains-z)",
        metavar=_GAINS,
        default_text="the preset's --gains-xy and --gains-z",
    )
    gains_xy: Gains | None = setting(
        None,
        "saturated PD gains on x and y: k_p (1/s²), k_v (1/s), σ_p (m), σ_v (m/s)",
        metavar=_GAINS,
    )
    gains_z: Gains | None = setting(
        None,
        "saturated PD gains on z; u∞_z = k_p σ_p + k_v σ_v must stay below g − r_z (9)",
        metavar=_GAINS,
    )
    lyapunov: Literal["A", "B"] | None = setting(
        None, "Lyapunov pair of the double-integrator law (equations.md versions A/B)"
    )
    vtheta: Literal["linear", "barrier"] | None = setting(
        None, "V_θ family (21): linear k·s (ε > 2) or barrier k s (ε^α − s^α)^(−1/α) (ε ≤ 2)"
    )
    vtheta_k: float | None = setting(None, "V_θ gain k", gt=0, le=1e3)
    eps: float | None = setting(
        None,
        "ε of (21): admissible set ξ < ε",
        gt=0,
        allow_inf=True,
        default_text="∞ for linear, 1 for barrier",
    )
    alpha: float | None = setting(None, "barrier exponent α ≥ 1", ge=1, le=100)
    k_theta: float | None = setting(None, "k_θ of (25)", gt=0, le=1e3)
    v_omega: float | None = setting(None, "v_ω of (31)-(32)", gt=0, le=1e3)
    k_omega: float | None = setting(None, "k_ω of (31)", gt=0, le=1e3)
    gravity: float = setting(
        9.81,
        "g of the law: the paper's 9.81 in simulate; standard gravity 9.80665 (PX4's) in "
        "flight, so hover needs no feedback offset",
        "m/s²",
        gt=0,
        le=30,  # Jupiter's 24.8 included; beyond, the thrust model overflows later
    )
    g_box: tuple[float, float] | None = setting(
        None,
        "radii of the box B(g e3, r) that g(t) stays in, assumption (2)",
        "m/s²",
        metavar="R_XY,R_Z",
        ge=0,
        le=100,
    )

    #: the setting → its key in a preset (:data:`~vt_offboard.control.presets.PRESETS`)
    PRESET_KEYS: ClassVar[Mapping[str, str]] = {
        "gains_xy": "gains_xy",
        "gains_z": "gains_z",
        "lyapunov": "lyapunov",
        "vtheta": "v_theta",
        "vtheta_k": "v_theta_k",
        "eps": "eps",
        "alpha": "alpha",
        "k_theta": "k_theta",
        "v_omega": "v_omega",
        "k_omega": "k_omega",
        "g_box": "g_box",
    }

    def preset_value(self, name: str) -> Any:
        """The value the law uses for setting ``name`` when it is not given: its preset's
        (None where the preset leaves it to the family, or the setting has no single value)."""
        key = self.PRESET_KEYS.get(name)
        return None if key is None else PRESETS[self.preset][key]

    def controller_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`build_controller` (also stored in every log's
        metadata): the preset's values, overridden by every value set."""
        base = PRESETS[self.preset]

        def pick(value: Any, key: str) -> Any:
            return base[key] if value is None else value

        xy = self.gains or self.gains_xy
        z = self.gains or self.gains_z
        g_box = self.g_box or tuple(base["g_box"])
        return {
            "gains_xy": list(xy) if xy else list(base["gains_xy"]),
            "gains_z": list(z) if z else list(base["gains_z"]),
            "lyapunov": pick(self.lyapunov, "lyapunov"),
            "v_theta": pick(self.vtheta, "v_theta"),
            "v_theta_k": pick(self.vtheta_k, "v_theta_k"),
            "eps": pick(self.eps, "eps"),
            "alpha": pick(self.alpha, "alpha"),
            "k_theta": pick(self.k_theta, "k_theta"),
            "v_omega": pick(self.v_omega, "v_omega"),
            "k_omega": pick(self.k_omega, "k_omega"),
            "g_box": [g_box[0], g_box[1]],
            "g": self.gravity,
        }

    def build(self) -> VectorThrustController:
        """The controller these settings describe."""
        return controller_from_kwargs(self.controller_kwargs())


@dataclass(frozen=True)
class TrajectorySettings(Checked):
    """The reference trajectory (z-up, metres); ``trajectory`` None: the command's default."""

    TITLE: ClassVar[str] = "reference trajectory (z-up, metres)"

    trajectory: tuple[str, ...] | None = setting(
        None,
        f"reference ({', '.join(TRAJECTORIES)}): the paper's p_d, hover, circle, lissajous "
        "(figure-eight) or 'waypoints FILE' (or waypoints with --waypoints FILE)",
        metavar=("NAME", "FILE"),
    )
    waypoints: str | None = setting(
        None, "waypoint file: one 'x y z' per line (m, z-up)", metavar="FILE"
    )
    altitude: float = setting(1.0, "altitude of hover/circle/lissajous", "m", ge=-100, le=1000)
    radius: float = setting(1.0, "circle radius / figure-eight size", "m", gt=0, le=1000)
    period: float = setting(10.0, "circle / figure-eight period", "s", gt=0, le=3600)
    speed: float = setting(0.5, "waypoint route cruise speed", "m/s", gt=0, le=100)

    #: the options each route reads; the others do not apply to it
    USES: ClassVar[Mapping[str, frozenset[str]]] = {
        "paper": frozenset(),
        "hover": frozenset({"altitude"}),
        "circle": frozenset({"altitude", "radius", "period"}),
        "lissajous": frozenset({"altitude", "radius", "period"}),
        "waypoints": frozenset({"waypoints", "speed"}),
    }

    def ignored(self, default: str | None = "paper") -> list[str]:
        """The options set away from their defaults that the route does not read (``default``
        None: no route at all), e.g. ``--altitude`` for the paper's, ``--waypoints`` without
        ``--trajectory waypoints``: the command warns of them."""
        name = (self.trajectory or (default,))[0] if self.trajectory or default else None
        uses = self.USES.get(name or "", frozenset())
        base = TrajectorySettings()
        return [
            s.option
            for s in settings_of(TrajectorySettings)
            if s.name != "trajectory"
            and s.name not in uses
            and getattr(self, s.name) != getattr(base, s.name)
        ]

    def trajectory_kwargs(self, default: str = "paper") -> dict[str, Any]:
        """The keyword arguments of :func:`build_trajectory` (stored in the logs too); a named
        waypoint file must exist and be text."""
        words = self.trajectory or (default,)
        waypoints = self.waypoints
        if len(words) > 2 or (len(words) == 2 and words[0] != "waypoints"):
            raise ConfigError("--trajectory takes a name, or 'waypoints FILE'")
        if len(words) == 2:
            waypoints = words[1]
        name = words[0]
        if name not in TRAJECTORIES:
            raise ConfigError(
                f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}"
            )
        if name == "waypoints" and waypoints:
            check_text_file(waypoints, "waypoint file")
        return {
            "name": name,
            "waypoints_file": waypoints,
            "altitude_m": self.altitude,
            "radius_m": self.radius,
            "period_s": self.period,
            "speed_m_s": self.speed,
        }

    def build(self, default: str = "paper") -> Trajectory:
        """The trajectory these settings describe."""
        return build_trajectory(**self.trajectory_kwargs(default))


@dataclass(frozen=True)
class LinkSettings(Checked):
    """The MAVLink connection of ``fly``."""

    TITLE: ClassVar[str] = "flight"

    connect: str = setting(
        "udpin:0.0.0.0:14540",
        "connection: pymavlink's udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "/dev/ttyACM0,921600 or /dev/ttyUSB0:57600 (any character device, symlinks such as "
        "/dev/serial/by-id/... included), or MAVSDK's udp://:14540, udpin://0.0.0.0:14540, "
        "serial:///dev/ttyUSB0:57600",
    )
    heartbeat_wait_s: float = setting(
        10.0, "how long to wait for the autopilot's first HEARTBEAT", "s", gt=0, le=3600
    )
    link_bytes_per_s: float | None = setting(
        None,
        "the link's capacity where the connection does not say it (UDP through a telemetry "
        "radio bridge): the setpoint and stream rates are planned to use at most 60 %% of it "
        "each way (default: a serial port's baud / 10; UDP unlimited)",
        "B/s",
        ge=100,
        le=1e9,
    )
    signing_key: str | None = setting(
        None,
        "MAVLink 2 signing key file (32 raw bytes or 64 hex characters; chmod 600): sign "
        "everything sent, drop (and count) what arrives unsigned, badly signed or replayed "
        "(RADIO_STATUS excepted)",
        metavar="FILE",
    )
    setup_signing: bool = setting(
        False,
        "first send the key to the autopilot (SETUP_SIGNING; ArduPilot, not PX4 v1.16), over a "
        "link you trust, then fly signed",
    )
    target_system: int | None = setting(
        None,
        "the autopilot's MAVLink system id (none: the first autopilot HEARTBEAT's)",
        ge=1,
        le=255,
        metavar="ID",
    )

    def link_security(self) -> LinkSecurity:
        """The bridge's :class:`~vt_offboard.mavlink.signing.LinkSecurity`: the key read from
        its file (ConfigError, exit 2, when it cannot be read or is not a key)."""
        from vt_offboard.mavlink.signing import LinkSecurity, load_key  # noqa: PLC0415

        return LinkSecurity(
            signing_key=load_key(self.signing_key) if self.signing_key else None,
            setup_signing=self.setup_signing,
            target_system=self.target_system,
        )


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


@dataclass(frozen=True)
class LimitsSettings(Checked):
    """The safety supervisor's limits (:class:`vt_offboard.supervisor.SafetyLimits`)."""

    TITLE: ClassVar[str] = "safety supervisor"

    stale_s: float = setting(0.2, "telemetry older than this is stale", "s", gt=0, le=2)
    tilt_max_deg: float = setting(45.0, "tilt cone: abort to land beyond", "deg", ge=5, le=90)
    fence_xy: float = setting(15.0, "geofence half-width around the start", "m", gt=0, le=10000)
    fence_up: float = setting(10.0, "geofence height above the start", "m", gt=0, le=10000)
    fence_down: float = setting(2.0, "geofence depth below the start", "m", gt=0, le=10000)
    max_error_m: float = setting(
        3.0, "tracking error beyond which the flight aborts to land", "m", gt=0, le=1000
    )
    ground_margin_m: float = setting(
        0.3,
        "the route must stay this far above the start (pre-flight check); below it, a vehicle "
        "that should be up is taken to be on the ground",
        "m",
        gt=0,
        le=100,
    )
    fallback_s: float = setting(
        1.0, "how long a fallback (level, hover thrust) may last before landing", "s", ge=0, le=30
    )

    def safety_limits(self) -> SafetyLimits:
        """The :class:`~vt_offboard.supervisor.SafetyLimits` (which checks the relations)."""
        from vt_offboard.supervisor import SafetyLimits  # noqa: PLC0415

        return SafetyLimits(
            stale_s=self.stale_s,
            tilt_max_deg=self.tilt_max_deg,
            fence_xy_m=self.fence_xy,
            fence_up_m=self.fence_up,
            fence_down_m=self.fence_down,
            max_error_m=self.max_error_m,
            ground_margin_m=self.ground_margin_m,
            fallback_s=self.fallback_s,
        )


@dataclass(frozen=True)
class SimulateSettings(Checked):
    """``vt-offboard simulate``: system (1) in-process, RK4."""

    TITLE: ClassVar[str] = ""

    scenario: Literal["paper"] = setting(
        "paper",
        "preset: 'paper' is Section V (paper p_d, gains, start at rest at the origin)",
    )
    duration: float = setting(20.0, "simulated time", "s", gt=0, le=MAX_SIMULATE_S)
    dt: float = setting(0.005, "RK4 step", "s", gt=0, le=1)
    output_dt: float = setting(0.01, "time between rows of run.csv", "s", gt=0, le=60)
    out: str = setting("out/simulate", "output directory")
    initial_position: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), "p_Q(0) (z-up)", "m", metavar="X,Y,Z", ge=-1e4, le=1e4
    )
    initial_velocity: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), "v_Q(0) (z-up)", "m/s", metavar="X,Y,Z", ge=-1e3, le=1e3
    )
    initial_tilt: tuple[float, float] = setting(
        (0.0, 0.0),
        "initial thrust axis n(0): tilt from e3 and its azimuth from x",
        "deg",
        metavar="DEG,AZIMUTH_DEG",
        ge=-360,
        le=360,
    )
    initial_omega: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        "ω(0) (z-up); projected onto nᵀω = 0",
        "rad/s",
        metavar="X,Y,Z",
        ge=-1e3,
        le=1e3,
    )
    no_plots: bool = setting(False, "write run.csv only")


@dataclass(frozen=True)
class DemoSettings(Checked):
    """``vt-offboard demo``: the mock autopilot it starts."""

    TITLE: ClassVar[str] = ""

    speedup: float = setting(
        2.0, "mock simulated seconds per wall second (free-running, --no-lockstep)", gt=0, le=100
    )
    yaw_deg: float = setting(30.0, "mock's initial heading (from north)", "deg", ge=-360, le=360)
    mock_vehicle: Literal["sih", "ideal"] = setting(
        "sih",
        "the mock's vehicle: PX4 SIH's quadrotor with its drag, estimator errors and rate loop, "
        "or the ideal one (no drag, the truth as the estimate)",
    )


@dataclass(frozen=True)
class ReplaySettings(Checked):
    """``vt-offboard replay``: the log and its resampling."""

    TITLE: ClassVar[str] = ""

    log: str = setting("", "the log file (format detected from its content)", positional=True)
    out: str = setting("out/replay", "output directory")
    rate_hz: float = setting(50.0, "common clock for resampling", "Hz", gt=0, le=MAX_REPLAY_RATE_HZ)
    no_plots: bool = setting(False, "metrics only")


@dataclass(frozen=True)
class LiveSettings(Checked):
    """``--live``: the Foxglove live view (issue 21; the ``live`` extra)."""

    TITLE: ClassVar[str] = "live view (Foxglove)"

    live: str | None = setting(
        None,
        "serve the flight live to Foxglove on [HOST:]PORT (WebSocket; HOST 127.0.0.1 unless "
        "given, PORT 0: any free port); open docs/foxglove/vt-offboard.json there",
        metavar="[HOST:]PORT",
    )


@dataclass(frozen=True)
class LiveReplaySettings(LiveSettings):
    """``replay --live``: the view, and the pace the log is played at."""

    live_speed: float = setting(
        1.0, "with --live: play the log this many times faster than it was flown", gt=0, le=1000
    )


# -- the commands ---------------------------------------------------------------------------------
def _flight_law() -> LawSettings:
    return LawSettings(preset="flight", gravity=9.80665)


@dataclass(frozen=True)
class SimulateCommand:
    """``simulate``'s settings."""

    NAME: ClassVar[str] = "simulate"
    HIDDEN: ClassVar[frozenset[str]] = frozenset()
    HELP: ClassVar[Mapping[str, str]] = {}
    DEFAULT_TEXT: ClassVar[Mapping[str, str]] = {"trajectory": "the scenario's (paper)"}

    run: SimulateSettings = field(default_factory=SimulateSettings)
    law: LawSettings = field(default_factory=LawSettings)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)


@dataclass(frozen=True)
class FlyCommand:
    """``fly``'s settings."""

    NAME: ClassVar[str] = "fly"
    HIDDEN: ClassVar[frozenset[str]] = frozenset()
    HELP: ClassVar[Mapping[str, str]] = {}
    DEFAULT_TEXT: ClassVar[Mapping[str, str]] = {"trajectory": "paper"}

    link: LinkSettings = field(default_factory=LinkSettings)
    flight: FlightSettings = field(default_factory=FlightSettings)
    limits: LimitsSettings = field(default_factory=LimitsSettings)
    law: LawSettings = field(default_factory=_flight_law)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)
    live: LiveSettings = field(default_factory=LiveSettings)

    def fly_config(self, connect: str | None = None) -> FlyConfig:
        """The bridge's :class:`~vt_offboard.bridge.FlyConfig`."""
        return fly_config(
            self.flight,
            self.limits,
            self.law,
            connect or self.link.connect,
            self.link.heartbeat_wait_s,
            self.link.link_security(),
            self.link.link_bytes_per_s,
        )


@dataclass(frozen=True)
class DemoCommand:
    """``demo``'s settings: ``fly``'s (always arming, the mock's address) and the mock's."""

    NAME: ClassVar[str] = "demo"
    #: not options of the demo: it always arms the mock it started
    HIDDEN: ClassVar[frozenset[str]] = frozenset({"arm", "take_over", "no_log", "dry_run"})
    HELP: ClassVar[Mapping[str, str]] = {
        "autopilot": "mock's flavour",
        "realtime": FlightSettings.__dataclass_fields__["realtime"].metadata["setting"].help
        + " (the demo's mock process inherits it)",
        "lockstep": "fly in lockstep with the mock (it waits for every answer, so the flight is "
        "the same on a quiet or a loaded machine); --no-lockstep: free-running against the "
        "mock's clock, as against a real autopilot",
    }

    DEFAULT_TEXT: ClassVar[Mapping[str, str]] = {"trajectory": "paper"}

    demo: DemoSettings = field(default_factory=DemoSettings)
    flight: FlightSettings = field(
        default_factory=lambda: FlightSettings(
            arm=True, autopilot="px4", log_dir="out/demo", wait_landed=True, lockstep=True
        )
    )
    limits: LimitsSettings = field(default_factory=LimitsSettings)
    law: LawSettings = field(default_factory=_flight_law)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)
    live: LiveSettings = field(default_factory=LiveSettings)

    def fly_config(self, connect: str) -> FlyConfig:
        """The bridge's :class:`~vt_offboard.bridge.FlyConfig` for the mock at ``connect``."""
        return fly_config(self.flight, self.limits, self.law, connect, 10.0)


@dataclass(frozen=True)
class ReplayCommand:
    """``replay``'s settings."""

    NAME: ClassVar[str] = "replay"
    HIDDEN: ClassVar[frozenset[str]] = frozenset()
    HELP: ClassVar[Mapping[str, str]] = {}
    DEFAULT_TEXT: ClassVar[Mapping[str, str]] = {"trajectory": "the reference the log recorded"}

    replay: ReplaySettings = field(default_factory=ReplaySettings)
    law: LawSettings = field(default_factory=LawSettings)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)
    live: LiveReplaySettings = field(default_factory=LiveReplaySettings)

    def law_given(self) -> bool:
        """Whether any law setting differs from its default (replay then overrides the log's
        law)."""
        return self.law.controller_kwargs() != ReplayCommand().law.controller_kwargs()


# -- shadow (issue 21): the law beside an autopilot that flies itself ---------------------------
@dataclass(frozen=True)
class ShadowSettings(Checked):
    """What only ``shadow`` has (:class:`vt_offboard.shadow.ShadowConfig`)."""

    TITLE: ClassVar[str] = "shadow"

    target_hz: float = setting(
        50.0,
        "rate asked for the autopilot's ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED (PX4 "
        "sends ATTITUDE_TARGET at ~10 Hz on its onboard link unless asked)",
        "Hz",
        ge=1,
        le=500,
    )
    setpoint_derivatives: Literal["auto", "message", "fit"] = setting(
        "auto",
        "the reference's velocity and acceleration: 'message' the setpoint's fields where its "
        "type_mask gives them, 'fit' a least-squares quadratic through the last "
        "--fit-window-s of setpoints; 'auto': fit for PX4 (its fields are its loops' outputs, "
        "not the reference's derivatives), message otherwise",
    )
    fit_window_s: float = setting(
        0.3, "window of the setpoint fit (at least 3 setpoints wide)", "s", gt=0.01, le=5
    )


def _shadow_link() -> LinkSettings:
    return LinkSettings(connect="udpin:0.0.0.0:14550")  # PX4's GCS link, beside a ground station


@dataclass(frozen=True)
class ShadowCommand:
    """``shadow``'s settings: ``fly``'s law, limits and trajectory; of ``fly``'s flight and link
    settings those that do not command the vehicle."""

    NAME: ClassVar[str] = "shadow"
    #: what would command or change the vehicle, or makes no sense without flying it
    HIDDEN: ClassVar[frozenset[str]] = frozenset(
        {
            "arm",
            "on_exit",
            "wait_landed",
            "fix_guid_options",
            "take_over",
            "lockstep",
            "realtime",
            "setup_signing",
            "link_bytes_per_s",
        }
    )
    HELP: ClassVar[Mapping[str, str]] = {
        "duration": "how long to shadow (the autopilot's clock)",
        "rate_hz": "minimum decision rate (20..500); decisions also follow each attitude sample",
        "log_dir": "directory for flight.npz (the law's would-be commands beside the "
        "autopilot's, SHADOW_COLUMNS of vt_offboard/shadow.py) and flight.tlog; never "
        "overwritten (DIR-2, … instead)",
        "trajectory": "reference instead of the autopilot's position setpoint, anchored at the "
        f"vehicle as fly anchors it ({', '.join(TRAJECTORIES)}, or 'waypoints FILE'); "
        "default: the autopilot's POSITION_TARGET_LOCAL_NED",
    }

    link: LinkSettings = field(default_factory=_shadow_link)
    flight: FlightSettings = field(default_factory=FlightSettings)
    shadow: ShadowSettings = field(default_factory=ShadowSettings)
    limits: LimitsSettings = field(default_factory=LimitsSettings)
    law: LawSettings = field(default_factory=_flight_law)
    trajectory: TrajectorySettings = field(default_factory=TrajectorySettings)

    def shadow_config(self) -> ShadowConfig:
        """The :class:`~vt_offboard.shadow.ShadowConfig` of these settings."""
        from vt_offboard.shadow import ShadowConfig  # noqa: PLC0415 (pymavlink: only here)

        f = self.flight
        return ShadowConfig(
            connect=self.link.connect,
            duration_s=f.duration,
            rate_hz=f.rate_hz,
            log_dir=Path(f.log_dir) if f.log_dir else None,
            autopilot=f.autopilot,
            hover_thrust=f.hover_thrust,
            target_hz=self.shadow.target_hz,
            setpoint_derivatives=self.shadow.setpoint_derivatives,
            fit_window_s=self.shadow.fit_window_s,
            discover_timeout_s=self.link.heartbeat_wait_s,
            flight=f.flight_config(self.law.preset),
            limits=self.limits.safety_limits(),
            security=self.link.link_security(),
        )


Command = SimulateCommand | FlyCommand | DemoCommand | ReplayCommand | ShadowCommand
COMMANDS: dict[str, type[Command]] = {
    c.NAME: c for c in (SimulateCommand, FlyCommand, DemoCommand, ReplayCommand, ShadowCommand)
}
C = TypeVar("C", SimulateCommand, FlyCommand, DemoCommand, ReplayCommand, ShadowCommand)


def groups_of(cmd_cls: type) -> dict[str, type]:
    """A command's setting groups by section name (``law``, ``flight``, …), in order."""
    hints = typing.get_type_hints(cmd_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cmd_cls)}


def command_settings(cmd_cls: type) -> dict[str, tuple[Setting, ...]]:
    """The settings a command offers, by section, with the command's defaults."""
    defaults = cmd_cls()
    out: dict[str, tuple[Setting, ...]] = {}
    for section, group in groups_of(cmd_cls).items():
        instance = getattr(defaults, section)
        out[section] = tuple(
            dataclasses.replace(s, default=getattr(instance, s.name))
            for s in settings_of(group)
            if s.name not in cmd_cls.HIDDEN  # type: ignore[attr-defined]
        )
    return out


# -- argparse and TOML, generated -----------------------------------------------------------------
def _shown_default(command: Any, section: str, s: Setting) -> Any:
    """The default a command applies: the setting's, or, for a value left to the law preset
    (None), the preset's, so that ``fly --help`` shows the ``flight`` preset's numbers."""
    value = getattr(getattr(command, section), s.name)
    if value is not None or not hasattr(command, "law"):
        return value
    if section == "law":
        return command.law.preset_value(s.name)
    if s.name in EXTENSIONS[command.law.preset]:
        return EXTENSIONS[command.law.preset][s.name]
    return None


def add_options(ap: argparse.ArgumentParser, cmd_cls: type) -> None:
    """The command's options, one per setting, grouped by section, with the command's help text
    (``HELP``), the default it applies and, for a None default, what it says (``DEFAULT_TEXT``).
    Values stay raw text (:func:`sitl_mock.declare.add_option`) and are read and checked by
    :func:`from_namespace`, so that the command line and TOML share one check."""
    groups: dict[str, Any] = {}
    command = cmd_cls()
    texts: Mapping[str, str] = getattr(cmd_cls, "DEFAULT_TEXT", {})
    for section, settings in command_settings(cmd_cls).items():
        title = groups_of(cmd_cls)[section].TITLE.format(  # type: ignore[attr-defined]
            preset=command.law.preset if section == "law" else ""
        )
        if title not in groups:
            groups[title] = ap.add_argument_group(title) if title else ap
        for s in settings:
            text: str = cmd_cls.HELP.get(s.name, s.meta.help)  # type: ignore[attr-defined]
            shown = _shown_default(command, section, s)
            help_ = _declare.help_text(s, text, shown, texts.get(s.name))
            _declare.add_option(groups[title], s, help_, getattr(getattr(command, section), s.name))


def _toml_keys(cmd_cls: type) -> dict[str, dict[str, Setting]]:
    out: dict[str, dict[str, Setting]] = {}
    for section, settings in command_settings(cmd_cls).items():
        out[section] = {k: s for s in settings for k in s.toml_keys()}
    return out


def read_toml(path: str) -> dict[str, Any]:
    """A TOML file's table (ConfigError when it cannot be read or parsed)."""
    import tomllib  # noqa: PLC0415

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc


def from_sources(
    cmd_cls: type[C],
    given: Mapping[str, Any],
    toml: Mapping[str, Any] | None = None,
    toml_path: str = "settings",
) -> C:
    """The command's settings: each value from the command line (``given``: setting name →
    raw argparse value), else from the TOML table, else the default; each read and checked
    (:func:`check_value`), then the groups built (their own relations checked there)."""
    command = cmd_cls.NAME
    per_section = command_settings(cmd_cls)
    by_name = {s.name: (sec, s) for sec, ss in per_section.items() for s in ss}
    values: dict[str, dict[str, Any]] = {sec: {} for sec in per_section}
    keys = _toml_keys(cmd_cls)

    def take(section: str, key: str, value: Any, where: str) -> None:
        s = keys[section][key]
        try:
            values[section][s.name] = check_value(s, from_toml(s, value, where))
        except ConfigError as exc:
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(where) else f"{where}: {msg}") from None

    for key, value in (toml or {}).items():
        k = key.replace("-", "_")
        if k in per_section and isinstance(value, dict):
            for sub, v in value.items():
                if sub.replace("-", "_") not in keys[k]:
                    raise ConfigError(
                        f"{toml_path}: unknown setting {sub!r} in [{k}] for '{command}'"
                    )
                take(k, sub.replace("-", "_"), v, f"{toml_path}: [{k}] {sub}")
            continue
        section = next((sec for sec in keys if k in keys[sec]), None)
        if section is None:
            raise ConfigError(f"{toml_path}: unknown setting {key!r} for '{command}'")
        take(section, k, value, f"{toml_path}: {key}")
    for name, raw in given.items():
        if name not in by_name:
            continue  # not a setting (the command, --config, a CLI-only option)
        section, s = by_name[name]
        values[section][name] = check_value(s, from_text(s, raw))
    defaults = cmd_cls()
    return cmd_cls(
        **{sec: dataclasses.replace(getattr(defaults, sec), **vals) for sec, vals in values.items()}
    )


def from_namespace(
    args: argparse.Namespace, toml: Mapping[str, Any] | None = None, toml_path: str = "settings"
) -> Command:
    """The settings of ``args.command`` from a namespace of :func:`add_options`' parser."""
    command: Any = COMMANDS[args.command]  # one of the four: from_sources is generic over them
    result: Command = from_sources(command, vars(args), toml, toml_path)
    return result


# -- building the library's objects ---------------------------------------------------------------
def fly_config(
    flight: FlightSettings,
    limits: LimitsSettings,
    law: LawSettings,
    connect: str,
    discover_timeout_s: float,
    security: LinkSecurity | None = None,
    link_bytes_per_s: float | None = None,
) -> FlyConfig:
    """The bridge's :class:`~vt_offboard.bridge.FlyConfig` from the typed settings."""
    from vt_offboard.fly_config import FlyConfig  # noqa: PLC0415 (pymavlink: only when flying)
    from vt_offboard.mavlink.signing import LinkSecurity  # noqa: PLC0415

    return FlyConfig(
        connect=connect,
        autopilot=flight.autopilot,
        duration_s=flight.duration,
        rate_hz=flight.rate_hz,
        arm=flight.arm,
        on_exit=flight.on_exit,
        wait_landed=flight.wait_landed,
        log_dir=None if flight.no_log else Path(flight.log_dir or default_log_dir()),
        hover_thrust=flight.hover_thrust,
        fix_guid_options=flight.fix_guid_options,
        take_over=flight.take_over,
        health=flight.health_options(),
        wait_ready_s=flight.wait_ready_s,
        position_timeout_s=flight.wait_ready_s,
        dry_run=flight.dry_run,
        status=not flight.quiet,
        link_bytes_per_s=link_bytes_per_s,
        lockstep=flight.lockstep,
        discover_timeout_s=discover_timeout_s,
        flight=flight.flight_config(law.preset),
        limits=limits.safety_limits(),
        security=security if security is not None else LinkSecurity(),
    )


def default_log_dir(now: datetime.datetime | None = None) -> Path:
    """Where a flight logs when not told: ``logs/YYYY-MM-DD/HH-MM-SS`` (local time), a new
    directory per flight (a second flight in the same second gets ``-2``: prepare_log_dir)."""
    t = now or datetime.datetime.now()
    return Path("logs") / t.strftime("%Y-%m-%d") / t.strftime("%H-%M-%S")


def check_text_file(path: str, what: str) -> None:
    """A file the user named must exist and be text: ConfigError (exit 2) with the reason."""
    try:
        Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not a text file (byte {exc.start}: not UTF-8)") from exc
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from exc


def controller_from_kwargs(kwargs: Mapping[str, Any]) -> VectorThrustController:
    """:func:`build_controller` from the stored form (lists for ``g_box``, as in the logs)."""
    return build_controller(**{**kwargs, "g_box": tuple(kwargs["g_box"])})


def build_controller(
    *,
    gains_xy: Sequence[float] = (0.5, 0.5, 0.5, 0.5),
    gains_z: Sequence[float] = (0.5, 0.5, 0.5, 0.5),
    lyapunov: Literal["A", "B"] = "A",
    v_theta: Literal["linear", "barrier"] = "linear",
    v_theta_k: float = 5.0,
    eps: float | None = None,
    alpha: float = 1.0,
    k_theta: float = 2.0,
    v_omega: float = 10.0,
    k_omega: float = 2.0,
    g: float = 9.81,
    g_box: tuple[float, float] = (2.5, 0.0),
) -> VectorThrustController:
    """A :class:`VectorThrustController`; gains are ``(k_p, k_v, σ_p, σ_v)`` per axis group."""
    if len(gains_xy) != 4 or len(gains_z) != 4:
        raise ConfigError("gains are four numbers k_p, k_v, σ_p, σ_v")
    law = SaturatedPD(xy=AxisGains(*gains_xy), z=AxisGains(*gains_z), lyapunov=lyapunov)
    vth: VTheta
    if v_theta == "linear":
        vth = LinearVTheta(k=v_theta_k, eps=math.inf if eps is None else eps)
    elif v_theta == "barrier":
        vth = BarrierVTheta(k=v_theta_k, eps=1.0 if eps is None else eps, alpha=alpha)
    else:
        raise ConfigError(f"V_θ family must be 'linear' or 'barrier', got {v_theta!r}")
    return VectorThrustController(
        law=law, v_theta=vth, k_theta=k_theta, v_omega=v_omega, k_omega=k_omega, g=g, g_box=g_box
    )


def build_trajectory(
    name: str,
    *,
    waypoints_file: str | None = None,
    altitude_m: float = 1.0,
    radius_m: float = 1.0,
    period_s: float = 10.0,
    speed_m_s: float = 0.5,
) -> Trajectory:
    """A reference by name: ``paper``, ``hover``, ``circle``, ``lissajous`` or ``waypoints``."""
    if name == "paper":
        return paper_trajectory()
    if name == "hover":
        return Setpoint((0.0, 0.0, altitude_m))
    if name == "circle":
        return circle(radius_m=radius_m, period_s=period_s, altitude_m=altitude_m)
    if name == "lissajous":
        return lissajous(size_m=(radius_m, radius_m / 2), period_s=period_s, altitude_m=altitude_m)
    if name == "waypoints":
        if not waypoints_file:
            raise ConfigError("trajectory 'waypoints' needs a waypoint file (x y z per line)")
        return WaypointRoute(load_waypoints(waypoints_file), speed_m_s=speed_m_s)
    raise ConfigError(f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}")
