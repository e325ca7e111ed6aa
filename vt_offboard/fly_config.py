"""What ``vt-offboard fly`` is told, checked: :class:`FlyConfig` (units in the names, ``--help``
has the rest) and the link budget it implies (:func:`link_plan`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from sitl_mock.declare import setting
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
from vt_offboard.settings.base import Checked, declared
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.settings.link import LinkSettings
from vt_offboard.supervisor import SafetyLimits


@dataclass(frozen=True)
class FlyConfig(Checked):
    """Everything ``vt-offboard fly`` is told (units in the names; see ``--help``).

    A field that an option sets is that option's declaration
    (:func:`~vt_offboard.settings.base.declared`): its default, unit and bounds are written once,
    in :mod:`vt_offboard.settings`, and checked here on construction as there (:class:`Checked`),
    with the error naming the option."""

    connect: str = declared(LinkSettings, "connect")
    autopilot: Literal["auto", "px4", "ardupilot"] = declared(FlightSettings, "autopilot")
    duration_s: float = declared(FlightSettings, "duration")
    rate_hz: float = declared(FlightSettings, "rate_hz")
    arm: bool = declared(FlightSettings, "arm")
    on_exit: Literal["land", "hold"] = declared(FlightSettings, "on_exit")
    wait_landed: bool = declared(FlightSettings, "wait_landed")
    log_dir: Path | None = None
    hover_thrust: float | None = declared(FlightSettings, "hover_thrust")
    fix_guid_options: bool = declared(FlightSettings, "fix_guid_options")
    #: start on a vehicle that is already armed in OFFBOARD/GUIDED (another controller flies it)
    take_over: bool = declared(FlightSettings, "take_over")
    #: the health gates' options (battery levels, what to skip) and how long to wait for a
    #: vehicle that is not ready yet (its position estimate, its gates; s of its time)
    health: HealthOptions = field(default_factory=HealthOptions)
    wait_ready_s: float = declared(FlightSettings, "wait_ready_s")
    #: stop after the checks, having sent nothing that changes the vehicle (``--dry-run``)
    dry_run: bool = declared(FlightSettings, "dry_run")
    #: a live status line once a second (stderr), unless ``-q``
    status: bool = False
    #: the link's capacity where the connection does not say it (UDP through a radio bridge);
    #: None: a serial port's baud / 10, or unlimited
    link_bytes_per_s: float | None = declared(LinkSettings, "link_bytes_per_s")
    system_id: int = setting(245, "our own MAVLink system id", option="system_id", ge=1, le=255)
    discover_timeout_s: float = declared(LinkSettings, "heartbeat_wait_s")
    #: how long to wait for the first position estimate: what ``--wait-ready-s`` sets (0: the
    #: estimate must be there at once)
    position_timeout_s: float = declared(FlightSettings, "wait_ready_s", default=5.0)
    #: no message of any kind from the autopilot for this long (its time): the link is lost
    heartbeat_timeout_s: float = setting(
        3.0,
        "no message at all for this long: the link is lost",
        "s",
        option="heartbeat_timeout_s",
        gt=0,
        le=3600,
    )
    prestream_s: float = setting(
        1.0,
        "setpoints streamed before the mode switch (PX4 wants them first)",
        "s",
        option="prestream_s",
        ge=0,
        le=10,
    )
    #: The autopilot's clock advances only when we answer its samples (``sitl-mock --lockstep``):
    #: take its time from its telemetry alone, never extrapolated from the wall clock.
    lockstep: bool = declared(FlightSettings, "lockstep")
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    #: signing key, --setup-signing, --target-system (issue 10; the key is not in the repr)
    security: LinkSecurity = field(default_factory=LinkSecurity)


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
