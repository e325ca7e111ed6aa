"""Each command's settings: the groups only one command has (``simulate``'s run, ``demo``'s mock,
``replay``'s log, the live view, ``shadow``'s), and each command's composite of groups with its
own defaults (:class:`SimulateCommand`, :class:`FlyCommand`, :class:`DemoCommand`,
:class:`ReplayCommand`, :class:`ShadowCommand`); :data:`COMMANDS` by name; :func:`fly_config`,
the bridge's configuration from the groups."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Literal, TypeVar

from sitl_mock.declare import Setting, setting, settings_of
from vt_offboard.settings.base import MAX_REPLAY_RATE_HZ, MAX_SIMULATE_S, Checked
from vt_offboard.settings.build import TRAJECTORIES, default_log_dir
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.settings.law import LawSettings
from vt_offboard.settings.limits import LimitsSettings
from vt_offboard.settings.link import LinkSettings
from vt_offboard.settings.shadow import ShadowSettings
from vt_offboard.settings.trajectory import TrajectorySettings

if typing.TYPE_CHECKING:
    from vt_offboard.fly_config import FlyConfig
    from vt_offboard.mavlink.signing import LinkSecurity
    from vt_offboard.shadow import ShadowConfig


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
        "given, PORT 0: any free port); its layout: docs/foxglove/vt-offboard.json (Foxglove), "
        "vt-offboard.lichtblick.json (Lichtblick)",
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
        self.limits.check_relations()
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
            limits=self.limits,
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

    limits.check_relations()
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
        limits=limits,
        security=security if security is not None else LinkSecurity(),
    )
