"""The disturbance observer's bound under a disturbance beyond it (issue 23 item 4): the mock's
wind, in lockstep, with the ``flight`` preset (its observer bound ``b = (3, 2)`` m/s²).

The mock's vehicle (PX4 SIH-like: 1 kg, linear drag 1 N per m/s, estimator errors, the rate
loop) in a mean wind from the west pushes east by ``k_d × wind`` (4.3 m/s² at 4 m/s, 8.5 at
8 m/s),
beyond ``b_xy``. What must hold, read from the flight log (``w_hat``, the law's columns):

- ``|ŵ_i| ≤ b_i`` on every cycle, and the finite differences of ``ŵ`` between cycles within
  ``2b/τ`` (a mean of ``ŵ̇`` over the interval), so ``g(t)`` stays in the box the pre-flight
  check accepted (assumption (2)); ŵ pinned at ``+b_xy`` east once the push exceeds it;
- the rest of the push falls on the law: at 2 m/s the push is 2.13 m/s² (what an observer
  bounded at 10 m/s² found, in the same mock, measured), so at 4 m/s ~4.3, and ~1.3 m/s² is
  left beyond ``b_xy`` for the saturated PD (and (25)'s velocity → tilt term, ``V_θ' = 40``) to
  hold at a steady offset (0.63 m measured): the flight completes with an offset of 0.3–0.9 m
  downwind, never non-finite;
- at 8 m/s the PD cannot hold it (its position term gives at most ``k_p σ_p`` = 2 m/s²): the
  offset grows until the supervisor's tracking-error guard (3 m) aborts to land, with every
  flown cycle finite and ŵ still within its bound.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl_mock.environment import WindConfig
from sitl_mock.mock import SitlMock
from tests.e2e.conftest import flight_bridge, flight_preset_controller, mock_config
from vt_offboard.bridge import Bridge
from vt_offboard.errors import FlightAborted
from vt_offboard.flightlog import FlightLog, read_flight_log
from vt_offboard.replay.report import analyse
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.trajectory import Setpoint

pytestmark = pytest.mark.e2e

B_XY, B_Z, TAU = 3.0, 2.0, 0.2  # the flight preset's observer (written out: the test's own)
LAW_COLUMNS = ("p", "v", "n", "omega", "g", "g_dot", "g_ddot", "omega_cl", "tau", "w_hat")


def _fly(tmp: Path, wind_east_m_s: float) -> tuple[Bridge, FlightLog, BaseException | None]:
    fc = FlightSettings().flight_config("flight")
    assert fc.disturbance_max == (B_XY, B_Z) and fc.disturbance_tau_s == TAU
    wind = WindConfig(mean_ned=(0.0, wind_east_m_s, 0.0))
    raised: BaseException | None = None
    with SitlMock(mock_config(4.0, ideal=False, wind=wind)) as mock:
        bridge = flight_bridge(
            mock,
            tmp,
            Setpoint((0.0, 0.0, 1.0)),
            flight_preset_controller(),
            duration_s=20.0,
            flight=fc,
            lockstep=True,
        )
        try:
            bridge.run()
        except FlightAborted as exc:
            raised = exc
    return bridge, read_flight_log(Path(bridge.report.log_path)), raised


def _check_bound(log: FlightLog) -> np.ndarray:
    """ŵ on the law's cycles, checked against b and 2b/τ; every law column finite there."""
    flown = log.columns["action"] == 0.0
    # at least 1 s of the 100 Hz loop to judge the bound over: the 4 m/s flight flies 2500
    # law cycles, the 8 m/s one ~200 before its abort (198 measured)
    assert flown.sum() > 100
    for name in LAW_COLUMNS:
        assert np.all(np.isfinite(log.vec(name)[flown])), name
    w, t = log.vec("w_hat")[flown], log.columns["t_s"][flown]
    b = np.array([B_XY, B_XY, B_Z])
    # the bounds of observer_bounds (|ŵ| ≤ b, |ŵ̇| ≤ 2b/τ); the slack is float64 rounding: of
    # ŵ near b (ulp(3) = 4e-16), and of a difference of ŵ against one of times since boot
    # (< 100 s: ulp 1.4e-14, times 2b/τ = 30 1/s); a breach of the bound by the wind's excess
    # (1.3 m/s² at 4 m/s) is 10⁹ times larger
    assert np.all(np.abs(w) <= b + 1e-12)
    dt = np.diff(t)
    assert np.all(np.abs(np.diff(w, axis=0)) <= (2 * b / TAU) * dt[:, None] + 1e-9)
    return w


def test_a_wind_beyond_the_bound_saturates_the_estimate_and_leaves_an_offset(
    tmp_path: Path,
) -> None:
    bridge, log, raised = _fly(tmp_path, 4.0)
    assert raised is None and bridge.report.outcome == "completed", bridge.report.reason
    w = _check_bound(log)
    t = log.columns["t_traj_s"][log.columns["action"] == 0.0]
    late = t >= 10.0
    # east (ENU x): at its bound (ŵ = z3 is z1 twice filtered, so it dips where z1 leaves the
    # clamp for a moment: 3 % on the mean, 10 % at worst)
    assert np.mean(w[late, 0]) >= 0.97 * B_XY and np.min(w[late, 0]) >= 0.9 * B_XY
    p_x = log.vec("p")[log.columns["action"] == 0.0][late, 0]
    offset = float(np.mean(p_x))
    print(f"wind 4 m/s: ŵ_x {w[late, 0].mean():.3f} m/s², offset {offset:.3f} m downwind")
    # the excess e = push − b_xy held by the saturated PD alone at rest (v = 0): its position
    # term k_p σ_p x / √(σ_p² + x²) = e gives x = σ_p r / √(1 − r²), r = e / (k_p σ_p), with
    # the flight preset's k_p = 2, σ_p = 1. The push: the drag k_d × wind = 4.0 m/s², give or
    # take g tan 1.5° = 0.26 m/s² of the estimate's tilt offset (sitl_mock.estimator), so
    # r ∈ [0.37, 0.63] and x ∈ [0.40, 0.81] m (0.63 measured); the band adds 0.1 m each way.
    # An observer not saturating (x ~ 0) or an excess not held (x growing, as at 8 m/s) fails
    assert 0.3 <= offset <= 0.9
    # (the same bound as in _check_bound, in the report's own figure: rounding only)
    assert np.all(np.array(bridge.report.w_hat_max_m_s2) <= np.array([B_XY, B_XY, B_Z]) + 1e-12)
    # the pre-flight check's summary in the log: the hover needs ŵ's 3 horizontally (nothing
    # of its own), inside r_xy = 7: the preset's cone, 76.0° (worked by hand in presets.py),
    # which the replay reports as the flight's α⋆
    route = log.meta["route"]
    assert route["w_bound_m_s2"] == [B_XY, B_Z]
    # (the hover's own need is exactly 0: 3 + 0, to rounding)
    assert route["r_xy_needed"] == pytest.approx(B_XY, abs=1e-9)
    # presets.py's hand-worked value is given to 0.1°: half its last digit (75.994 computed)
    assert route["alpha_star_deg"] == pytest.approx(76.0, abs=0.05)
    _, _, m = analyse(Path(bridge.report.log_path), None)
    assert m["alpha_star_deg"] == route["alpha_star_deg"]


def test_a_wind_the_law_cannot_hold_aborts_to_land_with_the_bound_kept(tmp_path: Path) -> None:
    bridge, log, raised = _fly(tmp_path, 8.0)
    assert isinstance(raised, FlightAborted)
    assert "tracking error" in bridge.report.reason, bridge.report.reason
    w = _check_bound(log)
    # (ŵ lags z1 by ~2τ: the abort comes within 2 s, ŵ_x at 2.97 then, measured)
    # TODO(tolerance): 0.95 is not derived: how close ŵ_x comes to b_xy before the abort
    # depends on when the tracking-error guard fires against ŵ's 2τ lag, not worked out here
    assert w[:, 0].max() >= 0.95 * B_XY
