"""Figures of a run: the paper's Fig. 2 panels and the Lyapunov pair (PNG, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: CI and SSH sessions have no display
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from numpy.typing import NDArray

from vt_offboard.flightlog import FlightLog
from vt_offboard.simulate import SimResult

Array = NDArray[np.float64]
_AXES = ("x", "y", "z")
_COLORS = ("tab:blue", "tab:orange", "tab:green")


def _components(
    ax: Axes, t: Array, x: Array, label: str, ref: Array | None = None, ref_label: str = ""
) -> None:
    for i in range(3):
        ax.plot(t, x[:, i], color=_COLORS[i], label=f"{label}$_{_AXES[i]}$")
        if ref is not None:
            ax.plot(
                t, ref[:, i], color=_COLORS[i], ls="--", lw=1, label=f"{ref_label}$_{_AXES[i]}$"
            )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_xlabel("t (s)")


def plot_fig2(run: SimResult, path: Path, title: str = "") -> Path:
    """The six panels of the paper's Fig. 2: trajectory, p, v, n vs n⋆, ω vs ω⋆, T and τ."""
    fig = plt.figure(figsize=(14, 8.5))
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    pos, ref = run.position, run.p_ref
    ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], label="vehicle $p_Q$")
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "--", label="reference $p_d$")
    ax3.scatter(*pos[0], color="k", s=12, label="start")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m, up)")
    ax3.set_title("(a) trajectory")
    ax3.legend(fontsize=7)
    panels = [
        ("(b) position error p (m)", run.p, "p", None, ""),
        ("(c) velocity error v (m/s)", run.v, "v", None, ""),
        ("(d) thrust axis n and n⋆", run.n, "n", run.n_star, "n⋆"),
        ("(e) angular velocity ω and ω⋆ (rad/s)", run.omega, "ω", run.omega_star, "ω⋆"),
    ]
    for k, (ttl, x, lbl, r, rl) in enumerate(panels, start=2):
        ax = fig.add_subplot(2, 3, k)
        _components(ax, run.t, x, lbl, r, rl)
        ax.set_title(ttl)
    ax = fig.add_subplot(2, 3, 6)
    ax.plot(run.t, run.T, color="k", label="$T^{cl}$ (m/s²)")
    _components(ax, run.t, run.tau, "τ")
    ax.set_title("(f) thrust $T^{cl}$ and $τ^{cl}$ (rad/s²)")
    ax.legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: decades a log-scale panel spans at most, down from its largest value
LOG_DECADES = 8.0


def log_range(x: Array, decades: float = LOG_DECADES) -> tuple[float, float]:
    """A readable log-scale range for ``x``: from its largest finite positive value (×1.5) down
    at most ``decades`` decades, and not below the smallest positive value (÷1.5); the largest
    value itself is taken above the 99.9th percentile only within 2 decades of it, so that a few
    outliers (a fallback cycle's 1e13) do not squeeze the flight into one pixel."""
    pos = x[np.isfinite(x) & (x > 0)]
    if not len(pos):
        return 1e-3, 1.0
    top = float(pos.max())
    p999 = float(np.percentile(pos, 99.9, method="lower"))  # a sample, not an interpolation
    top = min(top, p999 * 100.0)
    lo = max(float(pos.min()), top * 10.0 ** (-decades))
    return lo / 1.5, top * 1.5


def _semilogy_clipped(ax: Axes, t: Array, x: Array, **kw: object) -> None:
    """``x`` on a log scale within :func:`log_range`; values outside are drawn at the edge and
    the title says how many."""
    lo, hi = log_range(x)
    ax.semilogy(t, np.clip(np.nan_to_num(x, nan=lo, neginf=lo, posinf=hi), lo, hi), **kw)
    ax.set_ylim(lo, hi)
    out = int(np.sum(np.isfinite(x) & ((x < lo) | (x > hi))))
    if out:
        ax.text(
            0.99,
            0.97,
            f"{out} samples outside [{lo:.1e}, {hi:.1e}] drawn at the edge",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
        )


def plot_lyapunov(run: SimResult, path: Path) -> Path:
    """``V_x`` (log scale), ``W_x`` and ``ξ`` against time; the log scales span at most
    :data:`LOG_DECADES` decades (:func:`log_range`)."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    _semilogy_clipped(axes[0], run.t, run.V)
    axes[0].set_title("$V_x$ (32), log scale")
    _semilogy_clipped(axes[1], run.t, run.W, color="tab:red")
    axes[1].set_title("$W_x = -dV_x/dt$ (32), log scale")
    axes[2].plot(run.t, run.xi, color="tab:purple")
    axes[2].set_title("ξ = 1 − nᵀn_cl (22)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sim_result_from_log(log: FlightLog, law_rows_only: bool = True) -> SimResult:
    """A flight log's law rows in the form the Fig. 2 panels take."""
    c = log.columns
    keep = np.isfinite(c["T"]) if law_rows_only and "T" in c else np.ones(len(log), bool)
    g = log.vec("g")[keep]
    gn = np.linalg.norm(g, axis=1)[:, None]
    n_star = g / gn
    omega_star = np.cross(n_star, log.vec("g_dot")[keep]) / gn
    return SimResult(
        t=c["t_traj_s"][keep],
        p=log.vec("p")[keep],
        v=log.vec("v")[keep],
        n=log.vec("n")[keep],
        omega=log.vec("omega")[keep],
        T=c["T"][keep],
        tau=log.vec("tau")[keep],
        V=c["V"][keep],
        W=c["W"][keep],
        xi=c["xi"][keep],
        p_ref=log.vec("p_ref")[keep],
        n_star=n_star,
        omega_star=omega_star,
        omega_cl=log.vec("omega_cl")[keep],
        g=g,
        g_dot=log.vec("g_dot")[keep],
        g_ddot=log.vec("g_ddot")[keep],
    )


def plot_tracking(log: FlightLog, path: Path) -> Path:
    """Vehicle vs reference per axis (ENU), error, thrust and hover estimate; fallback shaded."""
    c = log.columns
    t = c["t_traj_s"]
    pos, ref = log.vec("pos"), log.vec("p_ref")
    fig, axes = plt.subplots(2, 2, figsize=(14, 7), sharex=True)
    for i, ax in enumerate(axes.flat[:3]):
        ax.plot(t, ref[:, i], "--", color="k", lw=1, label="reference")
        ax.plot(t, pos[:, i], color=_COLORS[i], label="vehicle")
        ax.set_ylabel(f"{'ENU'[i]} (m)")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    ax = axes.flat[3]
    err = np.linalg.norm(log.vec("p"), axis=1) * 100
    ax.plot(t, err, color="tab:red", label="|p| (cm)")
    ax.set_ylabel("tracking error (cm)")
    ax2 = ax.twinx()
    if "thrust_norm" in c:
        ax2.plot(t, c["thrust_norm"], color="tab:gray", lw=0.8, label="thrust sent")
        ax2.plot(t, c["hover_thrust"], color="tab:purple", lw=1, label="hover estimate")
        ax2.set_ylabel("normalised thrust")
        ax2.legend(fontsize=7, loc="upper center")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3, which="both")
    if "action" in c:
        fb = c["action"] > 0
        for a in axes.flat:
            a.fill_between(
                t, 0, 1, where=fb, color="tab:red", alpha=0.15, transform=a.get_xaxis_transform()
            )
            if t[0] < 0:
                a.axvspan(t[0], 0.0, color="tab:blue", alpha=0.05)
    for a in axes[1]:
        a.set_xlabel("route time (s; < 0: transfer to the route's first point)")
    fig.suptitle("flight: vehicle vs reference (red: fallback, blue: transfer)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_flight(log: FlightLog, out: Path) -> list[Path]:
    """Fig. 2 panels, V/W/ξ and the tracking plot of a flown log into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    run = sim_result_from_log(log)
    return [
        plot_fig2(run, out / "fig2.png", title="vt-offboard flight (paper frame, ENU)"),
        plot_lyapunov(run, out / "lyapunov.png"),
        plot_tracking(log, out / "tracking.png"),
    ]
