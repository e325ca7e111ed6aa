"""What ``vt-offboard shadow`` is told (:class:`ShadowConfig`, checked) and the columns it adds
to the flight log (:data:`SHADOW_COLUMNS`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.fly_config import FlyConfig
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.settings.base import Checked, declared
from vt_offboard.settings.link import LinkSettings
from vt_offboard.settings.shadow import ShadowSettings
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
class ShadowConfig(Checked):
    """Everything ``vt-offboard shadow`` is told (units in the names; see ``--help``).

    As :class:`~vt_offboard.fly_config.FlyConfig`: a field an option sets is that option's
    declaration, checked on construction, the error naming the option."""

    connect: str = declared(LinkSettings, "connect", default="udpin:0.0.0.0:14550")
    duration_s: float = declared(FlyConfig, "duration_s")
    rate_hz: float = declared(FlyConfig, "rate_hz")
    log_dir: Path | None = None
    autopilot: Literal["auto", "px4", "ardupilot"] = declared(FlyConfig, "autopilot")
    hover_thrust: float | None = declared(FlyConfig, "hover_thrust")
    #: the rate asked for ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED (Hz)
    target_hz: float = declared(ShadowSettings, "target_hz")
    setpoint_derivatives: Literal["auto", "message", "fit"] = declared(
        ShadowSettings, "setpoint_derivatives"
    )
    fit_window_s: float = declared(ShadowSettings, "fit_window_s")
    system_id: int = declared(FlyConfig, "system_id")
    discover_timeout_s: float = declared(FlyConfig, "discover_timeout_s")
    position_timeout_s: float = declared(FlyConfig, "position_timeout_s")
    heartbeat_timeout_s: float = declared(FlyConfig, "heartbeat_timeout_s")
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.security.setup_signing:
            raise ConfigError("shadow sends no SETUP_SIGNING: it changes nothing on the vehicle")
