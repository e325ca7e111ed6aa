"""``DIR/report.html``: region of attraction, worst cases, theorems checked, presets compared.

Reads the campaign's Parquet chunks (:func:`~vt_offboard.campaign.engine.read_results`); the
PNG images are embedded (base64) and also written beside the report (``roa-<law>.png``).

Theorems checked on the groups that fly the paper's model (1) exactly (``nominal``: the
continuous law, no vehicle option): Theorem 7 (every admissible start converges — within the
campaign's horizon here, so a slow run is listed with its status), Corollary 8 / Remark 9 (with
``ε ≤ 2`` the cone ``ξ < ε`` is never left) and the Lyapunov decrease ``V̇_x = −W_x ≤ 0`` (32).
Every violation is a finding with its run and a command that re-flies it.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard.campaign.engine import read_results
from vt_offboard.campaign.flown import FLIGHT_OPTIONS
from vt_offboard.campaign.spec import CampaignSpec, Group

Array = NDArray[np.float64]
#: Bins of the region-of-attraction maps.
TILT_BINS = 12
POS_BINS = 8
#: Findings and worst cases listed per group.
LIST_MAX = 8


def _columns(out_dir: Path) -> dict[str, Any]:
    table = read_results(out_dir)
    cols: dict[str, Any] = {}
    for name in table.column_names:
        col = table.column(name)
        cols[name] = (
            np.asarray(col.to_pylist(), dtype=object)
            if str(col.type) == "string"
            else col.to_numpy()
        )
    return cols


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


def _roa_figure(spec: CampaignSpec, cols: dict[str, Any], law: str) -> bytes:
    """Success fraction over (initial tilt × initial position error), one panel per vehicle."""
    import matplotlib  # noqa: PLC0415 (slow import)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    groups = [g for g in spec.groups if g.law_name == law and (cols["group"] == g.index).any()]
    fig, axes = plt.subplots(
        1,
        len(groups),
        figsize=(2.6 * len(groups) + 1.0, 3.2),
        squeeze=False,
        sharey=True,
        layout="constrained",
    )
    pmax = max(float(np.max(cols["position_error_m"])), 1e-6)
    im: Any = None
    for ax, g in zip(axes[0], groups, strict=True):
        m = cols["group"] == g.index
        tilt, pos, ok = cols["tilt_deg"][m], cols["position_error_m"][m], cols["converged"][m]
        tb = np.linspace(0.0, 180.0, TILT_BINS + 1)
        pb = np.linspace(0.0, pmax, POS_BINS + 1)
        total, _, _ = np.histogram2d(tilt, pos, bins=(tb, pb))
        good, _, _ = np.histogram2d(tilt[ok], pos[ok], bins=(tb, pb))
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(total > 0, good / total, np.nan)
        im = ax.imshow(
            frac.T,
            origin="lower",
            aspect="auto",
            extent=(0.0, 180.0, 0.0, pmax),
            vmin=0.0,
            vmax=1.0,
            cmap="viridis",
        )
        ax.set_title(f"{g.vehicle_name}\n{100 * float(np.mean(ok)):.1f} % converged", fontsize=9)
        ax.set_xlabel("initial tilt (deg)")
    axes[0][0].set_ylabel("initial ‖p‖ (m)")
    fig.suptitle(f"success fraction within {spec.horizon_s:g} s, law '{law}'", fontsize=10)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.9)
    data = _png(fig)
    plt.close(fig)
    return data


def rerun_command(spec: CampaignSpec, group: Group, cols: dict[str, Any], i: int) -> str:
    """``vt-offboard simulate …`` re-flying run row ``i`` (its start and law; hover at 0)."""
    law = group.law
    parts = ["vt-offboard simulate", f"--preset {law.get('preset', 'paper')}"]
    opt = {
        "v_theta": "--vtheta",
        "v_theta_k": "--vtheta-k",
        "eps": "--eps",
        "alpha": "--alpha",
        "k_theta": "--k-theta",
        "v_omega": "--v-omega",
        "k_omega": "--k-omega",
        "lyapunov": "--lyapunov",
        "g": "--gravity",
    }
    for key, flag in opt.items():
        if key in law:
            parts.append(f"{flag} {law[key]}")
    for key, flag in (("gains_xy", "--gains-xy"), ("gains_z", "--gains-z"), ("g_box", "--g-box")):
        if key in law:
            parts.append(f"{flag} {','.join(repr(float(x)) for x in law[key])}")
    if "g" not in law:
        parts.append("--gravity 9.81")

    def vec(prefix: str) -> str:
        return ",".join(repr(float(cols[f"{prefix}_{a}"][i])) for a in "xyz")

    parts += [
        "--trajectory hover --altitude 0",
        # "=": a value starting with "-" would read as an option
        f"--initial-position={vec('p0')}",
        f"--initial-velocity={vec('v0')}",
        f"--initial-tilt={float(cols['tilt_deg'][i])!r},{float(cols['azimuth_deg'][i])!r}",
        f"--initial-omega={vec('omega0')}",
        f"--duration {spec.horizon_s:g} --dt {spec.dt_s:g} --output-dt {spec.dt_s:g}",
        f"--out out/rerun-{int(cols['run_id'][i])}",
    ]
    return " ".join(parts)


def _flown_by(g: Group) -> str:
    """What evaluates a group's law: FlightLaw as ``fly`` builds it, or the law's kernel."""
    preset = g.law.get("preset", "paper")
    if g.flown:
        opts = {k: g.law[k] for k in FLIGHT_OPTIONS if k in g.law}
        extra = "".join(
            f" --{k.replace('_', '-')}" + ("" if isinstance(v, bool) else f" {v}")
            for k, v in opts.items()
            if v is not False
        )
        return f"FlightLaw (fly --preset {preset}{extra})"
    return f"the law's kernel ({preset} gains)"


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _fmt(x: float, nd: int = 2) -> str:
    return "–" if not math.isfinite(x) else f"{x:.{nd}f}"


def write_report(
    spec: CampaignSpec, out_dir: Path, *, wall_s: float = math.nan, runs_per_s: float = math.nan
) -> Path:
    """Write ``out_dir/report.html`` (and the PNGs) from the finished chunks."""
    cols = _columns(out_dir)
    n_rows = int(cols["run_id"].shape[0])
    body: list[str] = [
        f"<h1>Campaign '{_esc(spec.name)}'</h1>",
        f"<p>{n_rows} runs of {spec.runs} (digest {spec.digest}); RK4 step {spec.dt_s:g} s, "
        f"horizon {spec.horizon_s:g} s; this invocation: {_fmt(wall_s, 1)} s, "
        f"{_fmt(runs_per_s, 0)} runs/s. A run <b>converges</b> when ‖p‖ ≤ 5 cm, ‖v‖ ≤ 5 cm/s, "
        "‖ω‖ ≤ 0.05 rad/s and 1 − nᵀn⋆ ≤ 10⁻³ within the horizon. A vehicle with "
        "<code>settle_s</code> stops a run as <b>settled</b> (not converged; its error is "
        "the final ‖p‖) when over a window V_x fell by < 1 % while it stayed put (moved ≤ 1 cm, "
        "‖v‖ and ‖ω‖ within the thresholds, ξ ≤ 0.01). The law runs at every RK4 stage on "
        "a <code>continuous</code> vehicle and once per step, held (zero-order hold, as the "
        "bridge flies it), on a <code>sampled</code> one.</p>",
    ]

    # comparison across presets and vehicles
    body.append("<h2>Presets and vehicles compared</h2><table><tr>")
    heads = (
        "law",
        "flown by",
        "vehicle",
        "runs",
        "converged %",
        "median time to 5 cm (s)",
        "p99 max tilt (deg)",
        "p99 max thrust (m/s²)",
        "p99 max rate (rad/s)",
        "V_x rose %",
        "inadmissible %",
        "diverged %",
        "timeout %",
        "settled %",
        "median settled error (m)",
    )
    body.append("".join(f"<th>{h}</th>" for h in heads) + "</tr>")
    for g in spec.groups:
        m = cols["group"] == g.index
        if not m.any():
            continue
        st = cols["status"][m]
        t5 = cols["time_to_5cm_s"][m]
        row = (
            g.law_name,
            _flown_by(g),
            g.vehicle_name + (" (model (1))" if g.nominal else ""),
            int(m.sum()),
            _fmt(100 * float(np.mean(cols["converged"][m])), 1),
            _fmt(float(np.nanmedian(t5)) if np.isfinite(t5).any() else math.nan),
            _fmt(float(np.percentile(cols["max_tilt_deg"][m], 99)), 1),
            _fmt(float(np.percentile(cols["max_thrust_m_s2"][m], 99)), 1),
            _fmt(float(np.percentile(cols["max_rate_rad_s"][m], 99)), 1),
            _fmt(100 * float(np.mean(cols["V_rose"][m])), 1),
            *(
                _fmt(100 * float(np.mean(st == s)), 1)
                for s in ("inadmissible", "diverged", "timeout", "settled")
            ),
            _fmt(
                float(np.median(cols["final_position_error_m"][m][st == "settled"]))
                if (st == "settled").any()
                else math.nan
            ),
        )
        body.append("<tr>" + "".join(f"<td>{_esc(x)}</td>" for x in row) + "</tr>")
    body.append("</table>")

    # theorems
    body.append("<h2>Theorems checked (model (1), continuous law)</h2>")
    findings: list[str] = []
    nominal = [g for g in spec.groups if g.nominal]
    if not nominal:
        body.append("<p>No group flies the nominal model: nothing to check.</p>")
    for g in nominal:
        m = np.flatnonzero(cols["group"] == g.index)
        if m.size == 0:
            continue
        adm = m[cols["admissible_start"][m]]
        conv = cols["converged"][adm]
        eps = float(cols["eps"][m[0]])
        st = cols["status"][adm]
        slow = adm[(st == "timeout") & ~cols["V_rose"][adm]]
        broken = adm[(st == "diverged") | (st == "inadmissible")]
        body.append(
            f"<h3>{_esc(g.law_name)} / {_esc(g.vehicle_name)}</h3><ul>"
            f"<li>Theorem 7: {int(conv.sum())} of {adm.size} admissible starts converged within "
            f"{spec.horizon_s:g} s ({_fmt(100 * float(np.mean(conv)) if adm.size else math.nan, 3)}"
            f" %); {slow.size} were still on their way at the horizon with V_x never rising "
            f"(consistent with the theorem, which is asymptotic); {broken.size} diverged or "
            f"left the admissible set (violations); {m.size - adm.size} starts were outside "
            "ξ &lt; ε (not covered).</li>"
        )
        findings.extend(
            _finding(spec, g, cols, int(i), f"Theorem 7: {cols['status'][i]}")
            for i in broken[:LIST_MAX]
        )
        if broken.size > LIST_MAX:
            findings.append(
                f"<li>… and {broken.size - LIST_MAX} more of "
                f"{_esc(g.law_name)}/{_esc(g.vehicle_name)}</li>"
            )
        if eps <= 2.0:
            cone = adm[~cols["xi_below_eps"][adm] | (cols["status"][adm] == "inadmissible")]
            body.append(
                f"<li>Corollary 8 (ε = {eps:g} ≤ 2): the cone ξ &lt; ε was left by "
                f"{cone.size} of {adm.size} admissible starts.</li>"
            )
            findings.extend(
                _finding(spec, g, cols, int(i), f"Corollary 8: max ξ = {cols['max_xi'][i]:.4g}")
                for i in cone[:LIST_MAX]
            )
        else:
            body.append(f"<li>Corollary 8: not applicable (ε = {eps:g} &gt; 2, no barrier).</li>")
        rose = adm[cols["V_rose"][adm]]
        body.append(
            f"<li>(32) V̇_x ≤ 0: V_x rose (by more than 10⁻⁹·max(1, V_x(0)) between steps) "
            f"in {rose.size} of {adm.size} runs.</li></ul>"
        )
        findings.extend(_finding(spec, g, cols, int(i), "(32): V_x rose") for i in rose[:LIST_MAX])
    body.append(
        f"<h3>Findings</h3><p>At the campaign's RK4 step of {spec.dt_s:g} s; re-run a finding "
        "with a smaller --dt to tell the integrator from the law.</p>"
    )
    body.append("<ul>" + "".join(findings) + "</ul>" if findings else "<p>None.</p>")

    # region of attraction
    body.append("<h2>Region of attraction</h2>")
    present = [g for g in spec.groups if (cols["group"] == g.index).any()]
    for law in dict.fromkeys(g.law_name for g in present):
        png = _roa_figure(spec, cols, law)
        (out_dir / f"roa-{law}.png").write_bytes(png)
        b64 = base64.b64encode(png).decode()
        alt = f"region of attraction, {_esc(law)}"
        body.append(f'<p><img alt="{alt}" src="data:image/png;base64,{b64}"></p>')

    # worst cases: failures from the mildest starts
    body.append(
        "<h2>Worst cases</h2><p>Per group, the failed runs with the mildest starts (smallest "
        "initial tilt/180° + ‖p‖/max‖p‖). The command re-flies the start under the same law "
        "with <code>vt-offboard simulate</code> (plots in its --out); it models (1) only, "
        "so a vehicle variant's options (listed) are not in the re-run, and it flies the "
        "paper's law of the group's gains: a FlightLaw group's extensions are not in it.</p>"
    )
    pmax = max(float(np.max(cols["position_error_m"])), 1e-9)
    for g in spec.groups:
        # starts outside ξ < ε are not flown (the law is undefined there): not worst cases
        m = np.flatnonzero(
            (cols["group"] == g.index) & ~cols["converged"] & cols["admissible_start"]
        )
        if m.size == 0:
            continue
        score = cols["tilt_deg"][m] / 180.0 + cols["position_error_m"][m] / pmax
        worst = m[np.argsort(score, kind="stable")[:5]]
        opts = {k: v for k, v in g.vehicle.items() if k != "name"}
        body.append(f"<h3>{_esc(g.law_name)} / {_esc(g.vehicle_name)} {_esc(opts)}</h3><ul>")
        body.extend(_finding(spec, g, cols, int(i), str(cols["status"][i])) for i in worst)
        body.append("</ul>")

    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>vt-offboard campaign</title>"
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #aaa;padding:2px 6px;font-size:90%}"
        "code{font-size:80%;word-break:break-all}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )
    path = out_dir / "report.html"
    tmp = out_dir / ".report.html.tmp"
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


def _finding(spec: CampaignSpec, g: Group, cols: dict[str, Any], i: int, what: str) -> str:
    desc = (
        f"run {int(cols['run_id'][i])} ({_esc(g.law_name)}/{_esc(g.vehicle_name)}): {_esc(what)}; "
        f"tilt {cols['tilt_deg'][i]:.1f}°, ‖p‖ {cols['position_error_m'][i]:.2f} m, "
        f"‖v‖ {cols['velocity_m_s'][i]:.2f} m/s, ‖ω‖ {cols['rate_rad_s'][i]:.2f} rad/s; "
        f"ended at {cols['t_end_s'][i]:.2f} s with ‖p‖ {cols['final_position_error_m'][i]:.3g} m"
    )
    return f"<li>{desc}<br><code>{_esc(rerun_command(spec, g, cols, i))}</code></li>"
