"""The disturbance observer's guarantee (issue 23 item 4; :mod:`vt_offboard.flight.observer`):
``|ŵ_i| ≤ b_i``, ``|ŵ̇_i| ≤ 2 b_i/τ``, ``|ŵ̈_i| ≤ 4 b_i/τ²`` at every time, whatever the
measurements, and ``ŵ̇``, ``ŵ̈`` the derivatives of ``ŵ`` also while the clamp is engaged.

Each check is against something the observer does not compute: the inequality written out from
``b`` and ``τ`` here, finite differences of ``ŵ`` itself, and hand-picked inputs that drive the
estimate far past its bound (a push of 10× the bound, random jumps of metres).

Deviation from the paper under test: part of ``g(t)`` is estimated (``g e3 + p̈_d + k_d ṗ_d − ŵ``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import DisturbanceObserver, observer_bounds

G0 = 9.81
HOVER = np.array([0.0, 0.0, G0])  # thrust balancing gravity: the model predicts no motion
B = (1.5, 3.0)  # the bound (xy, z), m/s²
TAU = 0.2  # s


def _limits(b: tuple[float, float], tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stated inequality, per axis x, y, z, written out here (not read from the observer)."""
    bb = np.array([b[0], b[0], b[1]])
    return bb, 2.0 * bb / tau, 4.0 * bb / tau**2


def _run(
    obs: DisturbanceObserver, positions: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ŵ, ŵ̇, ŵ̈ after each update with the measured positions (thrust: hover)."""
    out = []
    for p in positions:
        obs.update(h, p, HOVER, G0)
        out.append(np.array(obs.value()))
    a = np.array(out)  # (N, 3 {w, wd, wdd}, 3 axes)
    return a[:, 0], a[:, 1], a[:, 2]


def _pushed(push: np.ndarray, n: int, h: float) -> np.ndarray:
    """The positions of a vehicle pushed by a constant ``push`` (m/s²) from rest."""
    t = np.arange(1, n + 1)[:, None] * h
    return 0.5 * push[None, :] * t * t


def test_a_push_far_past_the_bound_saturates_within_it_and_its_derivatives_stay_exact() -> None:
    """A push of (15, −15, 30) m/s² (10× the bound): ŵ reaches its bound on every axis and never
    passes it, nor do ŵ̇, ŵ̈ theirs; over each single sub-step (h = 5 ms < τ) the forward
    difference of ŵ is h ŵ̇ and that of ŵ̇ is h ŵ̈, to rounding (the Euler flow of the filter
    stages), and over 40 steps the central differences match as smooth derivatives do."""
    h, n = 0.005, 1200
    obs = DisturbanceObserver(4.5, TAU, B, drag_per_mass=0.0)
    obs.reset(np.zeros(3), np.zeros(3))
    push = np.array([15.0, -15.0, 30.0])
    w, wd, wdd = _run(obs, _pushed(push, n, h), h)
    bw, bwd, bwdd = _limits(B, TAU)
    assert np.all(np.abs(w) <= bw + 1e-12)
    assert np.all(np.abs(wd) <= bwd + 1e-9)
    assert np.all(np.abs(wdd) <= bwdd + 1e-9)
    # the clamp engaged: ŵ ends at its bound, in the push's direction
    np.testing.assert_allclose(w[-1], np.sign(push) * bw, rtol=1e-6)
    # one sub-step: ŵ(k+1) − ŵ(k) = h ŵ̇(k), ŵ̇(k+1) − ŵ̇(k) = h ŵ̈(k)
    np.testing.assert_allclose(np.diff(w, axis=0), h * wd[:-1], atol=1e-12)
    np.testing.assert_allclose(np.diff(wd, axis=0), h * wdd[:-1], atol=1e-10)
    # central differences over 2m h = 20 ms (≪ τ): the error is (mh)²/6 · |ŵ⁽³⁾| for ŵ̇ and
    # (mh)²/6 · |ŵ⁽⁴⁾| for ŵ̈; with ŵ⁽³⁾ = (ż1 − 2 ż2 + ż3)/τ² jumping when the clamp engages
    # (ż1 drops to 0), 1 % of each bound is ~(mh)/τ = 5 % of one jump: smooth, not kinked
    m = 2
    dw = (w[2 * m :] - w[: -2 * m]) / (2 * m * h)
    dwd = (wd[2 * m :] - wd[: -2 * m]) / (2 * m * h)
    np.testing.assert_allclose(dw, wd[m:-m], atol=0.01 * bwd.max())
    np.testing.assert_allclose(dwd, wdd[m:-m], atol=0.01 * bwdd.max())


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_jumps_of_metres_never_break_the_stated_inequality(seed: int) -> None:
    """Measurements that jump by up to ±3 m between samples (a GPS glitch, a reset of the
    autopilot's origin), at irregular intervals of 1–60 ms: the inequality holds after every
    update, checked on the values and on finite differences of ŵ between updates (a mean of
    ŵ̇ over the interval, so bounded by the same 2b/τ)."""
    rng = np.random.default_rng(seed)
    obs = DisturbanceObserver(4.5, TAU, B, drag_per_mass=0.5)
    obs.reset(np.zeros(3), np.zeros(3))
    bw, bwd, bwdd = _limits(B, TAU)
    p = np.zeros(3)
    w_prev = np.zeros(3)
    for _ in range(3000):
        dt = float(rng.uniform(0.001, 0.06))
        if rng.random() < 0.05:
            p = p + rng.uniform(-3.0, 3.0, 3)
        obs.update(dt, p, HOVER + rng.normal(0.0, 2.0, 3), G0)
        w, wd, wdd = obs.value()
        assert np.all(np.abs(w) <= bw + 1e-12)
        assert np.all(np.abs(wd) <= bwd + 1e-9)
        assert np.all(np.abs(wdd) <= bwdd + 1e-9)
        assert np.all(np.abs(w - w_prev) <= bwd * dt + 1e-9)
        w_prev = w


def test_a_smoothing_faster_than_the_sub_step_keeps_the_bound() -> None:
    """τ = 4 ms, updates of 10 ms: with sub-steps of 10 ms the filter stages would be
    ``z ← (1 − 2.5) z + 2.5 z1``, no longer a convex combination, and overshoot; the observer
    sub-steps at ≤ τ so the bound holds (the hand-computed overshoot of one such stage from 0
    towards b would already be 2.5 b)."""
    tau = 0.004
    obs = DisturbanceObserver(4.5, tau, B, drag_per_mass=0.0)
    obs.reset(np.zeros(3), np.zeros(3))
    h, n = 0.01, 400
    w, wd, wdd = _run(obs, _pushed(np.array([20.0, 20.0, 40.0]), n, h), h)
    bw, bwd, bwdd = _limits(B, tau)
    assert np.all(np.isfinite(w))
    assert np.all(np.abs(w) <= bw + 1e-12)
    assert np.all(np.abs(wd) <= bwd + 1e-9)
    assert np.all(np.abs(wdd) <= bwdd + 1e-9)
    np.testing.assert_allclose(w[-1], bw, rtol=1e-6)


def test_the_stated_bounds_are_the_ones_written_in_the_docstring() -> None:
    """``observer_bounds`` against the formulas worked by hand for b = (1.5, 3), τ = 0.2 s."""
    got = observer_bounds(B, TAU)
    assert got.w == (1.5, 3.0)
    assert got.w_dot == pytest.approx((15.0, 30.0))
    assert got.w_ddot == pytest.approx((150.0, 300.0))


@pytest.mark.parametrize(
    ("dt", "p", "thrust"),
    [
        (math.nan, (0.0, 0.0, 1.0), (0.0, 0.0, G0)),
        (0.01, (0.0, math.inf, 1.0), (0.0, 0.0, G0)),
        (0.01, (0.0, 0.0, 1.0), (math.nan, 0.0, G0)),
        (-0.01, (0.0, 0.0, 1.0), (0.0, 0.0, G0)),
    ],
)
def test_a_non_finite_input_is_refused_and_the_state_kept(
    dt: float, p: tuple[float, float, float], thrust: tuple[float, float, float]
) -> None:
    """A NaN would pass the clamp (``min(max(NaN, −b), b)`` is NaN) and stay for ever: refused
    with a clear error, the estimate unchanged."""
    obs = DisturbanceObserver(4.5, TAU, B, drag_per_mass=0.0)
    obs.reset(np.zeros(3), np.zeros(3))
    for pk in _pushed(np.array([1.0, 0.0, 0.0]), 50, 0.01):
        obs.update(0.01, pk, HOVER, G0)
    before = np.array(obs.value())
    with pytest.raises(InvalidStateError, match="non-finite"):
        obs.update(dt, p, thrust, G0)
    np.testing.assert_array_equal(np.array(obs.value()), before)
    assert np.abs(before[0, 0]) > 0.01  # (there was an estimate to keep)


@pytest.mark.parametrize(
    ("bandwidth", "tau", "bound"),
    [(0.0, 0.2, (1.0, 1.0)), (4.5, 0.0, (1.0, 1.0)), (4.5, 0.2, (-1.0, 1.0)),
     (4.5, 0.2, (1.0, math.inf))],
)  # fmt: skip
def test_an_observer_that_could_not_keep_its_bound_is_not_built(
    bandwidth: float, tau: float, bound: tuple[float, float]
) -> None:
    with pytest.raises(ValueError, match="observer"):
        DisturbanceObserver(bandwidth, tau, bound, drag_per_mass=0.0)
