"""What a ``shadow`` log says: the law's would-be commands against the autopilot's own.

One function, :func:`compare`, on the log's columns (:data:`vt_offboard.shadow.SHADOW_COLUMNS`
after the flight log's), used by ``vt-offboard shadow``'s summary and by ``vt-offboard replay``
alike. Pure numpy; no I/O.

How the two are put side by side: each ATTITUDE_TARGET the autopilot sent (each distinct
``ap_t_s``) is compared with the law's command *at that instant of the autopilot's clock*,
linearly interpolated between the two law cycles around it (both cycles of the law, armed, at
most :data:`MAX_GAP_S` apart): no hold error on either side, every target counted once.
Differences are ours minus the autopilot's: normalised thrust (0..1) and FRD body rates (rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: two law cycles further apart than this (s, autopilot time) do not bracket a target: a gap
#: in the law's cycles (a fallback, a stall) is not interpolated across
MAX_GAP_S = 0.1
#: the flight log's ``action`` codes (:data:`vt_offboard.recorder.ACTION_CODES`)
_FLY, _FALLBACK, _LAND = 0.0, 1.0, 2.0


def _stats(d: Array) -> dict[str, float]:
    if not len(d):
        return {"rms": math.nan, "max_abs": math.nan, "mean": math.nan}
    return {
        "rms": float(np.sqrt(np.mean(d**2))),
        "max_abs": float(np.max(np.abs(d))),
        "mean": float(np.mean(d)),
    }


def compare(columns: Mapping[str, Array], shadow_meta: Mapping[str, Any]) -> dict[str, Any]:
    """The comparison of a shadow log (JSON-friendly): targets compared, thrust and per-axis
    body-rate differences (RMS, max, mean), the rate-vector difference's norm, and the
    supervisor's verdicts (cycles of each, the first fallback and land with their reasons)."""
    c = columns
    t = np.asarray(c.get("t_s", np.empty(0)), float)
    n = len(t)
    out: dict[str, Any] = {"rows": n}
    if n == 0 or "ap_t_s" not in c:
        out["compared"] = 0
        out["note"] = "no cycles logged" if n == 0 else "not a shadow log (no ap_t_s column)"
        return out
    action = np.asarray(c["action"], float)
    armed = np.asarray(c["armed"], float) == 1.0
    law = action == _FLY
    out["law_cycles"] = int(law.sum())
    out["fallback_cycles"] = int((action == _FALLBACK).sum())
    out["land_cycles"] = int((action == _LAND).sum())
    out["t_span_s"] = [float(t[0]), float(t[-1])]
    # the autopilot's targets: each distinct time once (a row repeats the latest target)
    ap_t = np.asarray(c["ap_t_s"], float)
    fin = np.isfinite(ap_t)
    _, first = np.unique(ap_t[fin], return_index=True)
    idx = np.flatnonzero(fin)[first]
    tk = ap_t[idx]
    out["targets"] = len(tk)
    ours_thrust = np.asarray(c["thrust_norm"], float)
    ours_rates = np.column_stack([np.asarray(c[f"rate_cmd_{a}"], float) for a in "xyz"])
    ap_thrust = np.asarray(c["ap_thrust_norm"], float)[idx]
    ap_rates = np.column_stack([np.asarray(c[f"ap_rate_{a}"], float)[idx] for a in "xyz"])
    # the two cycles around each target
    i = np.searchsorted(t, tk, side="right") - 1
    inside = (i >= 0) & (i < n - 1)
    i0 = np.where(inside, i, 0)
    i1 = i0 + 1
    gap = t[i1] - t[i0]
    ok = (
        inside
        & law[i0]
        & law[i1]
        & armed[i0]
        & armed[i1]
        & (gap > 0)
        & (gap <= MAX_GAP_S)
        & np.isfinite(ap_thrust)
        & np.isfinite(ap_rates).all(axis=1)
    )
    w = np.where(ok, (tk - t[i0]) / np.where(gap > 0, gap, 1.0), 0.0)
    thrust_at = ours_thrust[i0] + w * (ours_thrust[i1] - ours_thrust[i0])
    rates_at = ours_rates[i0] + w[:, None] * (ours_rates[i1] - ours_rates[i0])
    ok &= np.isfinite(thrust_at) & np.isfinite(rates_at).all(axis=1)
    out["compared"] = int(ok.sum())
    dT = (thrust_at - ap_thrust)[ok]
    dW = (rates_at - ap_rates)[ok]
    out["thrust_diff"] = _stats(dT)
    out["thrust_ours_mean"] = float(np.mean(thrust_at[ok])) if ok.any() else math.nan
    out["thrust_autopilot_mean"] = float(np.mean(ap_thrust[ok])) if ok.any() else math.nan
    out["rate_diff_rad_s"] = {
        name: _stats(dW[:, k]) for k, name in enumerate(("roll", "pitch", "yaw"))
    }
    norm = np.linalg.norm(dW, axis=1)
    out["rate_diff_norm_rad_s"] = {
        "rms": float(np.sqrt(np.mean(norm**2))) if len(norm) else math.nan,
        "max": float(norm.max()) if len(norm) else math.nan,
    }
    out["first_verdicts"] = dict(shadow_meta.get("first_verdicts", {}))
    out["verdict_changes"] = len(shadow_meta.get("verdicts", []))
    return out


def comparison_lines(cmp: Mapping[str, Any]) -> list[str]:
    """The comparison as a person reads it (the shadow summary and the replay table)."""
    if not cmp.get("compared"):
        why = cmp.get("note", "no ATTITUDE_TARGET of the autopilot fell between two law cycles")
        lines = [f"  compared: nothing ({why})"]
    else:
        T, W = cmp["thrust_diff"], cmp["rate_diff_rad_s"]
        nrm = cmp["rate_diff_norm_rad_s"]
        lines = [
            f"  compared {cmp['compared']} of the autopilot's {cmp['targets']} ATTITUDE_TARGETs "
            "with the law's command at the same instant (ours − autopilot's)",
            f"  thrust (normalised): RMS {T['rms']:.4f}, max {T['max_abs']:.4f}, mean "
            f"{T['mean']:+.4f} (ours {cmp['thrust_ours_mean']:.4f}, autopilot's "
            f"{cmp['thrust_autopilot_mean']:.4f})",
            "  body rates (rad/s) RMS / max: "
            + ", ".join(f"{k} {v['rms']:.3f} / {v['max_abs']:.3f}" for k, v in W.items())
            + f"; |Δω| {nrm['rms']:.3f} / {nrm['max']:.3f}",
        ]
    if "law_cycles" in cmp:
        lines.append(
            f"  verdicts (computed, not acted on): law {cmp['law_cycles']}, fallback "
            f"{cmp['fallback_cycles']}, land {cmp['land_cycles']} cycles"
        )
    for kind, v in cmp.get("first_verdicts", {}).items():
        what = "fallen back" if kind == "fallback" else "landed (aborted)"
        lines.append(f"  would first have {what} at t = {v['t_s']:.3f} s: {v['reason']}")
    return lines
