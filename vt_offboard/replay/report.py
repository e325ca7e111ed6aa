"""The replay report: metrics (JSON and a table), PNG plots and one self-contained HTML page."""

from __future__ import annotations

import base64
import html
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.config import (
    MAX_REPLAY_RATE_HZ,
    ReplayCommand,
    build_controller,
    controller_from_kwargs,
)
from vt_offboard.control import VectorThrustController
from vt_offboard.replay.analysis import Replay, foreign_replay, metrics, own_replay
from vt_offboard.replay.readers import FlightData, read_log
from vt_offboard.replay.readers.rows import Reading
from vt_offboard.trajectory import Trajectory

log = logging.getLogger("vt_offboard.replay")
#: resampling faster than any autopilot's telemetry only multiplies the samples
MAX_RATE_HZ = MAX_REPLAY_RATE_HZ


#: what a long replay reports as it goes (a line; the command line prints it on stderr)
Progress = Callable[[str], None]


def analyse(
    path: Path,
    ctrl: VectorThrustController | None,
    rate_hz: float = 50.0,
    trajectory: Trajectory | None = None,
    progress: Progress | None = None,
    reading: Reading | None = None,
) -> tuple[FlightData, Replay, dict[str, Any]]:
    """Read, replay and measure a log (``ctrl`` None: the log's own law, else the paper's);
    ``progress`` hears each stage as it ends, ``reading`` the fraction of the log read."""
    data = read_log(path, reading)
    if progress is not None:
        progress(f"read {data.fmt} log {path.name}")
    if ctrl is None:
        meta = data.own.meta.get("controller") if data.own is not None else None
        ctrl = controller_from_kwargs(meta) if meta else build_controller()
    if data.own is not None and trajectory is None and "p_x" in data.own.columns:
        rep = own_replay(data, ctrl)
    else:
        rep = foreign_replay(data, ctrl, rate_hz, trajectory)
    if progress is not None:
        progress(f"evaluated the law at {len(rep.t_s)} samples")
    return data, rep, metrics(data, rep, ctrl)


def table_lines(m: dict[str, Any]) -> list[str]:
    """The metrics a person reads first, as lines to print."""
    rows = [("format", m["format"]), ("samples", m["samples"]), ("reference", m["reference"])]
    if "tracking_rms_m" in m:
        r, mx = m["tracking_rms_m"], m["tracking_max_m"]
        rows.append(("tracking RMS x/y/z (m)", " / ".join(f"{r[a]:.4f}" for a in "xyz")))
        rows.append(("tracking max x/y/z (m)", " / ".join(f"{mx[a]:.4f}" for a in "xyz")))
    rows.append(("max tilt / α⋆ (deg)", f"{m['max_tilt_deg']:.1f} / {m['alpha_star_deg']:.1f}"))
    if m.get("thrust_cl_range_m_s2"):
        lo, hi = m["thrust_cl_range_m_s2"]
        rows.append(("T^cl range (m/s²)", f"{lo:.2f} .. {hi:.2f}"))
    rows.append(
        (
            "V_x increases",
            f"{m['V_increases']['count']} ({m['V_increases']['fraction'] * 100:.1f} %)",
        )
    )
    rows.append(("max ξ / ε", f"{m['xi_max']:.4f} / {m['eps']:g}"))
    for k, v in m["telemetry"].items():
        if v:
            rows.append(
                (f"{k} rate (Hz) / max gap (s)", f"{v['rate_hz']:.1f} / {v['max_gap_s']:.3f}")
            )
    if m.get("setpoint_rate"):
        rows.append(("setpoint rate (Hz)", f"{m['setpoint_rate']['rate_hz']:.1f}"))
    if "latency_ms" in m:
        rows.append(
            (
                "latency p50 / p99 (ms)",
                f"{m['latency_ms']['p50']:.2f} / {m['latency_ms']['p99']:.2f}",
            )
        )
    if "hover_thrust" in m:
        rows.append(
            ("hover thrust", ", ".join(f"{k} {v:.4f}" for k, v in m["hover_thrust"].items()))
        )
    if "command_vs_law_rms_rad_s" in m:
        c = m["command_vs_law_rms_rad_s"]
        rows.append(
            ("recorded − law rates RMS (rad/s)", f"roll {c['roll']:.3f}, pitch {c['pitch']:.3f}")
        )
    width = max(len(k) for k, _ in rows)
    lines = [f"  {k:<{width}}  {v}" for k, v in rows]
    for p in m.get("phases", []):
        r = p["rms_m"]
        lines.append(
            f"  phase {p['mode']:<14} {p['t0_s']:9.1f}–{p['t1_s']:9.1f} s  RMS "
            + " / ".join(f"{r[a]:.3f}" for a in "xyz")
            + " m"
        )
    if "shadow" in m:  # a shadow log: the law's would-be commands against the autopilot's
        from vt_offboard.replay.shadow import comparison_lines  # noqa: PLC0415

        lines.extend(comparison_lines(m["shadow"]))
    lines.extend(f"  note: {n}" for n in m["notes"])
    return lines


def plots(data: FlightData, rep: Replay, out: Path) -> list[Path]:
    """PNG figures of the replay."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from vt_offboard.plots import plot_fig2, plot_lyapunov  # noqa: PLC0415
    from vt_offboard.simulate import SimResult  # noqa: PLC0415

    ok = rep.law.valid
    paths: list[Path] = []
    if ok.sum() > 1:
        L = rep.law
        run = SimResult(
            t=rep.t_s[ok],
            p=rep.p[ok],
            v=rep.v[ok],
            n=rep.n[ok],
            omega=rep.omega[ok],
            T=L.thrust[ok],
            tau=L.tau[ok],
            V=L.V[ok],
            W=L.W[ok],
            xi=L.xi[ok],
            p_ref=rep.reference_enu[ok],
            n_star=L.n_star[ok],
            omega_star=L.omega_star[ok],
            omega_cl=L.omega_cl[ok],
            g=rep.g[ok],
            g_dot=rep.g_dot[ok],
            g_ddot=rep.g_ddot[ok],
        )
        paths.append(
            plot_fig2(run, out / "fig2.png", title=f"replay of {data.path.name} (paper frame, ENU)")
        )
        paths.append(plot_lyapunov(run, out / "lyapunov_xi.png"))
    fig, axes = plt.subplots(3, 1, figsize=(12, 8), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(rep.t_s, rep.reference_enu[:, i], "k--", lw=1, label="setpoint / reference")
        ax.plot(rep.t_s, rep.position_enu[:, i], label="estimate")
        ax.set_ylabel(f"{'ENU'[i]} (m)")
        ax.grid(True, alpha=0.3)
        _shade_modes(ax, data.modes, rep.t_s)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("estimate vs setpoint, per axis (shading: flight modes)")
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=100)
    plt.close(fig)
    paths.append(out / "tracking.png")
    if rep.command:
        fig, axes = plt.subplots(3, 1, figsize=(12, 7), sharex=True)
        names = ("roll rate (rad/s)", "pitch rate (rad/s)", "thrust")
        for i, ax in enumerate(axes):
            if i < 2:
                ax.plot(rep.t_s, rep.command["rates_frd"][:, i], lw=0.8, label="recorded command")
                if rep.law_command_frd is not None:
                    ax.plot(rep.t_s, rep.law_command_frd[:, i], lw=0.8, label="law (recomputed)")
            else:
                ax.plot(
                    rep.t_s, rep.command["thrust"], lw=0.8, label="recorded thrust (normalised)"
                )
            ax.set_ylabel(names[i])
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        axes[-1].set_xlabel("t (s)")
        fig.suptitle("recorded command against the recomputed law")
        fig.tight_layout()
        fig.savefig(out / "command.png", dpi=100)
        plt.close(fig)
        paths.append(out / "command.png")
    return paths


def _shade_modes(ax: Any, modes: list[tuple[float, str]], t: np.ndarray) -> None:
    if not modes or not len(t):
        return
    colors = ["#e8f0fe", "#fde8e8", "#e8fde9", "#fdf6e3", "#efe8fd"]
    names = sorted({n for _, n in modes})
    for i, (t0, name) in enumerate(modes):
        t1 = modes[i + 1][0] if i + 1 < len(modes) else t[-1]
        if t1 < t[0] or t0 > t[-1]:
            continue
        ax.axvspan(
            max(t0, t[0]),
            min(t1, t[-1]),
            color=colors[names.index(name) % len(colors)],
            alpha=0.8,
            lw=0,
        )
        ax.text(max(t0, t[0]), ax.get_ylim()[1], name, fontsize=6, va="top")


def _cell(v: Any) -> str:
    """One value of the metrics as HTML: numbers to 4 significant digits, a dict as a nested
    table, a list of numbers comma-separated, a list of records as a table."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, dict):
        return "<table class='inner'>" + _rows(v) + "</table>"
    if isinstance(v, list | tuple):
        if v and all(isinstance(x, dict) for x in v):
            return _records(list(v))
        return ", ".join(_cell(x) for x in v) if v else "—"
    return html.escape(str(v))


def _rows(m: dict[str, Any]) -> str:
    return "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{_cell(v)}</td></tr>" for k, v in m.items()
    )


def _records(rows: list[dict[str, Any]]) -> str:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(str(k))}</th>" for k in keys)
    body = "".join(
        "<tr>" + "".join(f"<td>{_cell(r.get(k))}</td>" for k in keys) + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def html_report(m: dict[str, Any], images: list[Path], out: Path) -> Path:
    """One self-contained HTML file: the metrics as tables and every figure inlined."""
    parts = [
        "<!doctype html><meta charset='utf-8'><title>vt-offboard replay</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse}td,th{padding:2px 8px;text-align:left;"
        "vertical-align:top;border-bottom:1px solid #ddd}th{font-weight:600}"
        "table.inner td,table.inner th{border:none;padding:0 6px 0 0;font-weight:normal}"
        "img{max-width:100%}</style>",
        f"<h1>Replay of {html.escape(Path(m['file']).name)}</h1>",
        "<h2>Metrics</h2><table>",
        _rows({k: v for k, v in m.items() if k not in ("phases", "notes", "telemetry")}),
        "</table>",
    ]
    telemetry = [{"topic": k, **v} for k, v in m["telemetry"].items() if v]
    if telemetry:
        parts.append("<h2>Telemetry</h2>" + _records(telemetry))
    if m["phases"]:
        parts.append("<h2>Flight phases</h2>" + _records(m["phases"]))
    if m["notes"]:
        parts.append(
            "<h2>Notes</h2><ul>"
            + "".join(f"<li>{html.escape(n)}</li>" for n in m["notes"])
            + "</ul>"
        )
    for img in images:
        data = base64.b64encode(img.read_bytes()).decode()
        parts.append(f"<h2>{html.escape(img.stem)}</h2><img src='data:image/png;base64,{data}'>")
    path = out / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def run_replay(
    cmd: ReplayCommand, progress: Progress | None = None, reading: Reading | None = None
) -> list[str]:
    """``vt-offboard replay`` from its typed settings: metrics.json, and unless ``--no-plots``
    the plots and report.html, in ``--out``; returns the lines for the user."""
    opts = cmd.replay
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    ctrl = cmd.law.build() if cmd.law_given() else None
    traj = cmd.trajectory.build() if cmd.trajectory.trajectory else None
    data, rep, m = analyse(Path(opts.log), ctrl, opts.rate_hz, traj, progress, reading)
    (out / "metrics.json").write_text(
        json.dumps(m, indent=2, default=float) + "\n", encoding="utf-8"
    )
    lines = [f"replay of {opts.log}:", *table_lines(m)]
    if not opts.no_plots:
        imgs = plots(data, rep, out)
        page = html_report(m, imgs, out)
        if progress is not None:
            progress(f"plots and report written: {page}")
    lines.append(f"  metrics: {out / 'metrics.json'}")
    return lines
