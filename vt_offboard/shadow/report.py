"""What a shadow run reports (:class:`ShadowReport`: a flight's report and what shadow compared)
and its summary as lines (:func:`summary_lines`; the command line prints them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from vt_offboard.recorder import FlightReport
from vt_offboard.replay.shadow import comparison_lines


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
