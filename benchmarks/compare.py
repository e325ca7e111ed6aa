"""The repeated comparison's bookkeeping, shared by ``bench_px4.py`` and ``bench_ardupilot.py``.

One :class:`Result` per flight (its figures, or why it failed); :func:`summary` gives, per route
and controller, the median and the spread (min–max) of each figure over the flights that flew,
as plain text and as a markdown table for ``docs/benchmarks.md``, and the ratio of the medians
(the autopilot's own over ours). Figures only: nothing here judges a number.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: the figures of a flight (key, the table's heading, the scale from SI to the heading's unit)
METRICS: tuple[tuple[str, str, float], ...] = (
    ("rms_estimate_m", "RMS vs estimate (cm)", 100.0),
    ("rms_truth_m", "RMS vs truth, the vehicle's (cm)", 100.0),
    ("max_tilt_deg", "max tilt (°)", 1.0),
    ("estimate_vs_truth_m", "estimator's error, estimate vs truth RMS (cm)", 100.0),
)


@dataclass(frozen=True)
class Result:
    """One flight: its figures (SI, keyed as :data:`METRICS`), or why it failed; where it ran."""

    route: str
    who: str
    repeat: int
    figures: dict[str, float] | None
    failure: str
    wall_s: float
    workdir: Path
    note: str = field(default="")


def failure_text(exc: BaseException) -> str:
    """An exception as one line: its first and last non-empty lines (a flight's output may
    follow the first)."""
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()] or [type(exc).__name__]
    return lines[0] if len(lines) == 1 else f"{lines[0]} ... {lines[-1]}"


HEADER = f"{'route':<10} {'#':>2} {'law':<10} {'est (cm)':>9} {'truth(cm)':>9} {'tilt(°)':>8} "
HEADER += f"{'est-truth':>10} {'wall s':>6}"


def flight_row(r: Result) -> str:
    """One flight as a line under :data:`HEADER` (or FAILED and why)."""
    head = f"{r.route:<10} {r.repeat:>2} {r.who:<10}"
    if r.figures is None:
        return f"{head} FAILED: {r.failure} ({r.wall_s:.0f} s wall; {r.workdir})"
    f = r.figures
    return (
        f"{head} {f['rms_estimate_m'] * 100:9.1f} {f['rms_truth_m'] * 100:9.1f} "
        f"{f['max_tilt_deg']:8.1f} {f['estimate_vs_truth_m'] * 100:10.1f} {r.wall_s:6.0f}"
        + (f" {r.note}" if r.note else "")
    )


def spread(values: Sequence[float], scale: float = 100.0) -> str:
    """``median (min–max)`` of ``values`` times ``scale``, one decimal; a dash when none."""
    if not values:
        return "–"
    v = [x * scale for x in values]
    return f"{statistics.median(v):.1f} ({min(v):.1f}–{max(v):.1f})"


def summary(
    results: list[Result], routes: list[str], labels: dict[str, str]
) -> tuple[list[str], list[str]]:
    """Per route and controller (``labels``: who → its name in the table, ours first, the
    autopilot's own second): the medians (min–max) as text lines and as a markdown table."""
    text: list[str] = []
    md = [
        "| route | controller | flights | " + " | ".join(h for _, h, _ in METRICS) + " |",
        "|---|---|---|" + "---|" * len(METRICS),
    ]
    for name in routes:
        med: dict[str, tuple[float, float]] = {}
        for who, label in labels.items():
            mine = [r for r in results if r.route == name and r.who == who]
            ok = [r.figures for r in mine if r.figures is not None]
            cells = [spread([f[k] for f in ok], scale) for k, _, scale in METRICS]
            md.append(f"| {name} | {label} | {len(ok)}/{len(mine)} | " + " | ".join(cells) + " |")
            text.append(
                f"{name:<10} {who:<10} {len(ok)}/{len(mine)} ok  "
                + "  ".join(
                    f"{h.split(' (')[0]}: {c}" for (_, h, _), c in zip(METRICS, cells, strict=True)
                )
            )
            if ok:
                med[who] = (
                    statistics.median(f["rms_estimate_m"] for f in ok),
                    statistics.median(f["rms_truth_m"] for f in ok),
                )
        if len(med) == 2:
            (oe, ot), (pe, pt) = (med[w] for w in labels)
            text.append(
                f"{'':<10} medians, the autopilot's own / ours: estimate {pe / oe:.2f}x, "
                f"truth {pt / ot:.2f}x"
            )
    return text, md


def print_summary(
    results: list[Result], routes: list[str], labels: dict[str, str], wall_s: float
) -> None:
    """The summary (text, then markdown), then the failed flights and why."""
    text, md = summary(results, routes, labels)
    print(f"\n{wall_s:.0f} s of wall time; medians (min–max) per route and controller")
    print("\n".join(text))
    print("\nmarkdown:\n")
    print("\n".join(md))
    failed = [r for r in results if r.figures is None]
    if failed:
        print("\nfailed flights:")
        for r in failed:
            print(f"- {r.route} #{r.repeat} {r.who}: {r.failure} ({r.workdir})")
