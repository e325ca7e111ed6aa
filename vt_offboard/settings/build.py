"""The library's objects the settings describe: the controller (:func:`build_controller`,
(13)–(32)), the reference (:func:`build_trajectory`), a flight's default log directory, the check
of a file the user named. Keyword arguments in, objects out; no settings group is read here, so
code that only builds (a campaign, a replay) needs nothing else."""

from __future__ import annotations

import datetime
import math
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
)
from vt_offboard.control.barrier import VTheta
from vt_offboard.errors import ConfigError
from vt_offboard.trajectory import (
    Setpoint,
    Trajectory,
    WaypointRoute,
    circle,
    lissajous,
    load_waypoints,
    paper_trajectory,
)

if typing.TYPE_CHECKING:
    pass


TRAJECTORIES = ("paper", "hover", "circle", "lissajous", "waypoints")


def default_log_dir(now: datetime.datetime | None = None) -> Path:
    """Where a flight logs when not told: ``logs/YYYY-MM-DD/HH-MM-SS`` (local time), a new
    directory per flight (a second flight in the same second gets ``-2``: prepare_log_dir)."""
    t = now or datetime.datetime.now()
    return Path("logs") / t.strftime("%Y-%m-%d") / t.strftime("%H-%M-%S")


def check_text_file(path: str, what: str) -> None:
    """A file the user named must exist and be text: ConfigError (exit 2) with the reason."""
    try:
        Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not a text file (byte {exc.start}: not UTF-8)") from exc
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from exc


def controller_from_kwargs(kwargs: Mapping[str, Any]) -> VectorThrustController:
    """:func:`build_controller` from the stored form (lists for ``g_box``, as in the logs)."""
    return build_controller(**{**kwargs, "g_box": tuple(kwargs["g_box"])})


def build_controller(
    *,
    gains_xy: Sequence[float] = (0.5, 0.5, 0.5, 0.5),
    gains_z: Sequence[float] = (0.5, 0.5, 0.5, 0.5),
    lyapunov: Literal["A", "B"] = "A",
    v_theta: Literal["linear", "barrier"] = "linear",
    v_theta_k: float = 5.0,
    eps: float | None = None,
    alpha: float = 1.0,
    k_theta: float = 2.0,
    v_omega: float = 10.0,
    k_omega: float = 2.0,
    g: float = 9.81,
    g_box: tuple[float, float] = (2.5, 0.0),
) -> VectorThrustController:
    """A :class:`VectorThrustController`; gains are ``(k_p, k_v, σ_p, σ_v)`` per axis group."""
    if len(gains_xy) != 4 or len(gains_z) != 4:
        raise ConfigError("gains are four numbers k_p, k_v, σ_p, σ_v")
    law = SaturatedPD(xy=AxisGains(*gains_xy), z=AxisGains(*gains_z), lyapunov=lyapunov)
    vth: VTheta
    if v_theta == "linear":
        vth = LinearVTheta(k=v_theta_k, eps=math.inf if eps is None else eps)
    elif v_theta == "barrier":
        vth = BarrierVTheta(k=v_theta_k, eps=1.0 if eps is None else eps, alpha=alpha)
    else:
        raise ConfigError(f"V_θ family must be 'linear' or 'barrier', got {v_theta!r}")
    return VectorThrustController(
        law=law, v_theta=vth, k_theta=k_theta, v_omega=v_omega, k_omega=k_omega, g=g, g_box=g_box
    )


def build_trajectory(
    name: str,
    *,
    waypoints_file: str | None = None,
    altitude_m: float = 1.0,
    radius_m: float = 1.0,
    period_s: float = 10.0,
    speed_m_s: float = 0.5,
) -> Trajectory:
    """A reference by name: ``paper``, ``hover``, ``circle``, ``lissajous`` or ``waypoints``."""
    if name == "paper":
        return paper_trajectory()
    if name == "hover":
        return Setpoint((0.0, 0.0, altitude_m))
    if name == "circle":
        return circle(radius_m=radius_m, period_s=period_s, altitude_m=altitude_m)
    if name == "lissajous":
        return lissajous(size_m=(radius_m, radius_m / 2), period_s=period_s, altitude_m=altitude_m)
    if name == "waypoints":
        if not waypoints_file:
            raise ConfigError("trajectory 'waypoints' needs a waypoint file (x y z per line)")
        return WaypointRoute(load_waypoints(waypoints_file), speed_m_s=speed_m_s)
    raise ConfigError(f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}")
