"""The autopilot's own position setpoint as the law's reference (Section V's ``p_d`` and its
derivatives; why a least-squares quadratic and not a filter: :mod:`vt_offboard.shadow`)."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError
from vt_offboard.flight import Anchor
from vt_offboard.frames import ned_to_enu_floats
from vt_offboard.trajectory import Reference, ReferenceFloats

Vec3 = tuple[float, float, float]
_NAN3: Vec3 = (math.nan, math.nan, math.nan)
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_PT = mavlink
_POS_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_X_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_ACC_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
#: AFX/AFY/AFZ are forces, not accelerations
_FORCE = _PT.POSITION_TARGET_TYPEMASK_FORCE_SET


@dataclass(frozen=True, slots=True)
class SetpointSample:
    """One POSITION_TARGET_LOCAL_NED taken as reference: time (s), type mask, and ENU position,
    velocity and acceleration (m, m/s, m/s²; velocity/acceleration None when not given)."""

    t_s: float
    type_mask: int
    position_enu: Vec3
    velocity_enu: Vec3 | None
    acceleration_enu: Vec3 | None


class SetpointReference:
    """The autopilot's position setpoint as the law's trajectory (module docstring).

    Fed with :meth:`add`; :meth:`at` gives ``p_d`` and its derivatives (ENU) at an autopilot
    time: ``fit`` (a least-squares quadratic through the setpoints of the last ``window_s``,
    by their timestamps) or ``message`` (the fields the type mask gives; missing ones fitted).
    As a :class:`~vt_offboard.trajectory.Trajectory` for :class:`FlightLaw`, its time is the
    route's clock from ``t0_s`` and its positions are in the anchor's frame (ENU turned by
    ``-yaw_enu``, origin at the ENU origin): :meth:`anchor` sets both."""

    def __init__(self, derivatives: Literal["fit", "message"], window_s: float) -> None:
        if derivatives not in ("fit", "message"):
            raise ConfigError(f"setpoint derivatives must be fit or message, got {derivatives!r}")
        if not (math.isfinite(window_s) and window_s > 0):
            raise ConfigError(f"the setpoint fit window must be > 0 s, got {window_s}")
        self.derivatives = derivatives
        self.window_s = window_s
        self._samples: collections.deque[SetpointSample] = collections.deque(maxlen=256)
        self.t0_s = 0.0
        self._cos_sin = (1.0, 0.0)
        #: setpoints refused: not a whole position (an axis ignored or NaN), out of order
        self.refused: collections.Counter[str] = collections.Counter()

    def anchor(self, t0_s: float, yaw_enu: float) -> Anchor:
        """Route time 0 at autopilot time ``t0_s``; the anchor frame turned by ``yaw_enu``. The
        :class:`Anchor` to give :class:`FlightLaw` with ``takeoff_s`` (its transfer is over
        before the route begins) and no ramp."""
        self.t0_s = t0_s
        self._cos_sin = (math.cos(yaw_enu), math.sin(yaw_enu))
        return Anchor((0.0, 0.0, 0.0), yaw_enu, t0_s)

    @property
    def latest(self) -> SetpointSample | None:
        """The newest setpoint taken (None before the first)."""
        return self._samples[-1] if self._samples else None

    def add(self, t_s: float, type_mask: int, pos_ned: Vec3, vel_ned: Vec3, acc_ned: Vec3) -> bool:
        """One POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED); False when refused."""
        if type_mask & _POS_IGNORE or not all(map(math.isfinite, pos_ned)):
            self.refused["no position"] += 1
            return False
        if self._samples and t_s <= self._samples[-1].t_s:
            self.refused["out of order"] += 1
            return False
        vel = ned_to_enu_floats(vel_ned)
        acc = ned_to_enu_floats(acc_ned)
        has_vel = not type_mask & _VEL_IGNORE and all(map(math.isfinite, vel))
        has_acc = not type_mask & (_ACC_IGNORE | _FORCE) and all(map(math.isfinite, acc))
        self._samples.append(
            SetpointSample(
                t_s,
                type_mask,
                ned_to_enu_floats(pos_ned),
                vel if has_vel else None,
                acc if has_acc else None,
            )
        )
        return True

    def _fit(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """Position, velocity and acceleration at ``t_s`` of the least-squares quadratic (fewer
        than three setpoints in the window: a line, or the point held)."""
        newest = self._samples[-1]
        since = newest.t_s - self.window_s
        pts = [s for s in self._samples if s.t_s >= since]
        n = len(pts)
        if n == 1:
            return newest.position_enu, _ZERO3, _ZERO3
        tau = np.array([s.t_s - t_s for s in pts])
        P = np.array([s.position_enu for s in pts])
        order = 2 if n >= 3 else 1
        A = np.vander(tau, order + 1, increasing=True)  # columns 1, τ, τ²
        coef, *_ = np.linalg.lstsq(A, P, rcond=None)
        p = coef[0]
        v = coef[1]
        a = 2.0 * coef[2] if order == 2 else np.zeros(3)
        return _f3(p), _f3(v), _f3(a)

    def at(self, t_s: float) -> ReferenceFloats:
        """``p_d, ṗ_d, p̈_d, p_d⁽³⁾, p_d⁽⁴⁾`` (ENU) at autopilot time ``t_s``; zeros before the
        first setpoint (the shadow loop runs the law only once one came)."""
        newest = self.latest
        if newest is None:
            return _ZERO3, _ZERO3, _ZERO3, _ZERO3, _ZERO3
        p, v, a = self._fit(t_s)
        if self.derivatives == "message":
            v_msg, a_msg = newest.velocity_enu, newest.acceleration_enu
            if v_msg is not None:
                a = a_msg if a_msg is not None else a
                dt = t_s - newest.t_s
                p = tuple(
                    newest.position_enu[i] + v_msg[i] * dt + 0.5 * a[i] * dt * dt for i in range(3)
                )  # type: ignore[assignment]
                v = v_msg
            elif a_msg is not None:
                a = a_msg
        return p, v, a, _ZERO3, _ZERO3

    # -- the Trajectory protocol, in the anchor's frame and the route's clock ------------------
    def sample_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`at` the route time ``t_s``, turned into the anchor's frame."""
        c, s = self._cos_sin
        out = []
        for x, y, z in self.at(self.t0_s + t_s):
            out.append((c * x + s * y, -s * x + c * y, z))
        return out[0], out[1], out[2], out[3], out[4]

    def sample(self, t_s: ArrayLike) -> Reference:
        """:meth:`sample_floats` at one or N route times ((3,) or (N, 3) arrays)."""
        t = np.asarray(t_s, dtype=float)
        rows = [self.sample_floats(float(x)) for x in np.atleast_1d(t)]
        arr = np.array(rows, dtype=float).transpose(1, 0, 2)  # (5, N, 3)
        if t.ndim == 0:
            return Reference(*(arr[k, 0] for k in range(5)))
        return Reference(*(arr[k] for k in range(5)))


def _f3(a: Any) -> Vec3:
    return float(a[0]), float(a[1]), float(a[2])
