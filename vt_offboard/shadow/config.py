"""What ``vt-offboard shadow`` is told (:class:`ShadowConfig`, checked) and the columns it adds
to the flight log (:data:`SHADOW_COLUMNS`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.supervisor import SafetyLimits

#: the columns shadow adds to the flight log (after :data:`~vt_offboard.flightlog.COLUMNS`):
#:
#: - ``ap_t_s``: the autopilot's time (s since boot) of its latest ATTITUDE_TARGET;
#:   ``ap_thrust_norm`` its thrust (0..1), ``ap_rate_x/y/z`` its body rates (FRD, rad/s),
#:   ``ap_type_mask`` its type mask — what the autopilot's controller commanded;
#: - ``sp_t_s``, ``sp_type_mask``: the time and type mask of the latest POSITION_TARGET_LOCAL_NED
#:   taken as the reference (NaN with ``--trajectory``);
#: - ``ref_vel_x/y/z``, ``ref_acc_x/y/z``: the reference's velocity (m/s) and acceleration (m/s²)
#:   the law ran on, ENU (its position is ``p_ref_x/y/z``).
SHADOW_COLUMNS: tuple[str, ...] = (
    "ap_t_s",
    "ap_thrust_norm",
    "ap_rate_x",
    "ap_rate_y",
    "ap_rate_z",
    "ap_type_mask",
    "sp_t_s",
    "sp_type_mask",
    "ref_vel_x",
    "ref_vel_y",
    "ref_vel_z",
    "ref_acc_x",
    "ref_acc_y",
    "ref_acc_z",
)
#: the verdict changes kept in the log's metadata (a flight of flapping verdicts stays bounded)
MAX_VERDICTS = 200


@dataclass(frozen=True)
class ShadowConfig:
    """Everything ``vt-offboard shadow`` is told (units in the names; see ``--help``)."""

    connect: str = "udpin:0.0.0.0:14550"
    duration_s: float = 20.0
    rate_hz: float = 100.0
    log_dir: Path | None = None
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"
    hover_thrust: float | None = None
    #: the rate asked for ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED (Hz)
    target_hz: float = 50.0
    setpoint_derivatives: Literal["auto", "message", "fit"] = "auto"
    fit_window_s: float = 0.3
    system_id: int = 245
    discover_timeout_s: float = 10.0
    position_timeout_s: float = 5.0
    heartbeat_timeout_s: float = 3.0
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        if not 0 < self.duration_s < math.inf:
            raise ConfigError(f"--duration must be > 0 s and finite, got {self.duration_s}")
        if not 20.0 <= self.rate_hz <= 500.0:
            raise ConfigError(f"--rate-hz must be in [20, 500], got {self.rate_hz}")
        if not 1.0 <= self.target_hz <= 500.0:
            raise ConfigError(f"--target-hz must be in [1, 500], got {self.target_hz}")
        if self.setpoint_derivatives not in ("auto", "message", "fit"):
            raise ConfigError(
                "--setpoint-derivatives must be auto, message or fit, got "
                f"{self.setpoint_derivatives!r}"
            )
        if self.security.setup_signing:
            raise ConfigError("shadow sends no SETUP_SIGNING: it changes nothing on the vehicle")
