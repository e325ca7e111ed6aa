"""What ``vt-offboard fly`` is told, checked: :class:`FlyConfig` (units in the names, ``--help``
has the rest) and the link budget it implies (:func:`link_plan`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.mavlink.budget import (
    LinkPlan,
    autopilot_downlink_share,
    capacity_bytes_s,
    plan_link,
    worst_case_autopilot,
)
from vt_offboard.mavlink.health import HealthOptions
from vt_offboard.mavlink.link import parse_connection
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.supervisor import SafetyLimits


@dataclass(frozen=True)
class FlyConfig:
    """Everything ``vt-offboard fly`` is told (units in the names; see ``--help``)."""

    connect: str = "udpin:0.0.0.0:14540"
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"
    duration_s: float = 20.0
    rate_hz: float = 100.0
    arm: bool = False
    on_exit: Literal["land", "hold"] = "land"
    wait_landed: bool = False
    log_dir: Path | None = None
    hover_thrust: float | None = None
    fix_guid_options: bool = False
    #: start on a vehicle that is already armed in OFFBOARD/GUIDED (another controller flies it)
    take_over: bool = False
    #: the health gates' options (battery levels, what to skip) and how long to wait for a
    #: vehicle that is not ready yet (its position estimate, its gates; s of its time)
    health: HealthOptions = field(default_factory=HealthOptions)
    wait_ready_s: float = 60.0
    #: stop after the checks, having sent nothing that changes the vehicle (``--dry-run``)
    dry_run: bool = False
    #: a live status line once a second (stderr), unless ``-q``
    status: bool = False
    #: the link's capacity where the connection does not say it (UDP through a radio bridge);
    #: None: a serial port's baud / 10, or unlimited
    link_bytes_per_s: float | None = None
    system_id: int = 245
    discover_timeout_s: float = 10.0
    position_timeout_s: float = 5.0
    #: no message of any kind from the autopilot for this long (its time): the link is lost
    heartbeat_timeout_s: float = 3.0
    prestream_s: float = 1.0
    #: The autopilot's clock advances only when we answer its samples (``sitl-mock --lockstep``):
    #: take its time from its telemetry alone, never extrapolated from the wall clock.
    lockstep: bool = False
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    #: signing key, --setup-signing, --target-system (issue 10; the key is not in the repr)
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        if not 20.0 <= self.rate_hz <= 500.0:
            raise ConfigError(
                f"--rate-hz must be in [20, 500] (MAVSDK resends at ≥ 20 Hz), got {self.rate_hz}"
            )
        if not 0 < self.duration_s < math.inf:
            raise ConfigError(f"--duration must be > 0 s and finite, got {self.duration_s}")
        if self.autopilot not in ("auto", "px4", "ardupilot"):
            raise ConfigError(f"--autopilot must be auto, px4 or ardupilot, got {self.autopilot!r}")
        if self.on_exit not in ("land", "hold"):
            raise ConfigError(f"--on-exit must be land or hold, got {self.on_exit!r}")
        if self.hover_thrust is not None and not 0.05 < self.hover_thrust < 0.95:
            raise ConfigError(f"--hover-thrust must be in (0.05, 0.95), got {self.hover_thrust}")
        for name in ("discover_timeout_s", "position_timeout_s", "heartbeat_timeout_s"):
            v = getattr(self, name)
            if not 0 < v <= 3600:
                raise ConfigError(f"{name} must be in (0, 3600] s, got {v}")


def link_plan(cfg: FlyConfig, autopilot: str | None = None) -> LinkPlan | None:
    """The link budget for ``cfg``'s connection: None over a link of unknown (unlimited)
    capacity, else the plan for ``autopilot``'s streams (None: ``--autopilot``, or for
    ``auto`` the autopilot whose streams cost more, :func:`worst_case_autopilot`);
    ConfigError when the link cannot carry the law at the lowest rate it is stable at
    (:data:`~vt_offboard.mavlink.delay.DEFAULT_MIN_RATE_HZ`)."""
    ep = parse_connection(cfg.connect)
    cap = capacity_bytes_s(ep.baud if ep.kind == "serial" else None, cfg.link_bytes_per_s)
    if not math.isfinite(cap):
        return None
    signed = cfg.security.signing_key is not None
    if autopilot is None:
        autopilot = cfg.autopilot if cfg.autopilot != "auto" else worst_case_autopilot(signed)
    return plan_link(
        cap,
        cfg.rate_hz,
        signed=signed,
        autopilot=autopilot,
        downlink_share=autopilot_downlink_share(autopilot),
    )
