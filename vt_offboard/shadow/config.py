"""What ``vt-offboard shadow`` is told (:class:`ShadowConfig`, checked), what it reports
(:class:`ShadowReport`, :func:`summary_lines`: the printed summary) and the columns it adds to
the flight log (:data:`SHADOW_COLUMNS`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.recorder import FlightReport
from vt_offboard.replay.shadow import comparison_lines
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


@dataclass
class ShadowReport(FlightReport):
    """A flight report (cycles, latency, the law's tracking error, the hover thrust, link
    counters, log paths) plus what shadow compared."""

    reference: str = ""
    #: :func:`vt_offboard.replay.shadow.compare` of the log's rows
    comparison: dict[str, Any] = field(default_factory=dict)
    #: what we sent, by message (COMMAND_LONG by command id)
    sent: dict[str, int] = field(default_factory=dict)
    #: cycles with no reference yet (no whole position setpoint received)
    no_reference_cycles: int = 0
    #: ATTITUDE_TARGET / POSITION_TARGET_LOCAL_NED received; setpoints refused, by reason
    targets: dict[str, int] = field(default_factory=dict)
    setpoints_refused: dict[str, int] = field(default_factory=dict)


def summary_lines(r: ShadowReport) -> list[str]:
    """The printed summary: how it ended, the reference, the comparison, what was sent."""
    lines = [f"shadow {(r.outcome or 'ended').replace('_', ' ')}: {r.reason}"]
    lines.append(f"  autopilot {r.autopilot or '?'}; reference: {r.reference or '-'}")
    if r.cycles:
        lines.append(
            f"  decisions {r.cycles} ({r.output_rate_hz:.0f} Hz), the law's tracking error RMS "
            f"{r.rms_error_m * 100:.2f} cm, hover thrust {r.hover_thrust:.4f}"
        )
    if r.no_reference_cycles:
        lines.append(f"  {r.no_reference_cycles} cycles without a reference (no setpoint yet)")
    if r.comparison:
        lines.extend(comparison_lines(r.comparison))
    sent = ", ".join(f"{k} {v}" for k, v in sorted(r.sent.items())) or "nothing"
    lines.append(f"  sent: {sent} (nothing that commands)")
    refused = r.link_counters.get("tx_refused_shadow", 0)
    if refused:
        lines.append(f"  warning: {refused} messages refused by the listen-only link (a bug)")
    if r.log_path:
        lines.append(f"  log: {r.log_path}  tlog: {r.tlog_path}")
    lines.extend(f"  warning: {problem}" for problem in r.log_problems)
    return lines
