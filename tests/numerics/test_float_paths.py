"""The single-state float paths of the control loop (issue 11 item 6) against the vectorised
numpy implementations they must agree with, and the law's input checks on float tuples.

The vectorised paths (``RampedHarmonic.sample`` on an array of times, ``paper_attitude_batch``,
``body_rates_command_frd_batch``) are separate code (numpy broadcasting, ``einsum``): the float
paths are the per-cycle ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.control import paper_controller
from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw
from vt_offboard.frames import (
    body_rates_command_frd_batch,
    body_rates_command_frd_floats,
    paper_attitude_batch,
    paper_attitude_floats,
)
from vt_offboard.trajectory import Setpoint, circle, lissajous, paper_trajectory

TRAJECTORIES = [paper_trajectory(), circle(radius_m=1.5, period_s=7.0), lissajous()]


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=["paper", "circle", "lissajous"])
def test_sample_floats_is_the_vectorised_sample(traj) -> None:  # type: ignore[no-untyped-def]
    """The same sums in the same order; only ``math.cos`` and numpy's ``cos`` may differ in
    the last bit."""
    t = np.random.default_rng(3).uniform(0.0, 40.0, size=200)
    vec = traj.sample(t)
    for i, ti in enumerate(t):
        got = traj.sample_floats(float(ti))
        for k in range(5):
            np.testing.assert_allclose(got[k], vec[k][i], rtol=1e-14, atol=1e-15)


def test_attitude_floats_match_the_batch_conversion() -> None:
    rng = np.random.default_rng(4)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    rates = rng.normal(size=(300, 3))
    n_b, omega_b, R_b = paper_attitude_batch(q, rates)
    w_cmd = rng.normal(size=(300, 3))
    cmd_b = body_rates_command_frd_batch(R_b, w_cmd)
    for i in range(len(q)):
        n, omega, _, R, _yaw = paper_attitude_floats(q[i], rates[i])
        np.testing.assert_allclose(n, n_b[i], atol=1e-14)
        np.testing.assert_allclose(omega, omega_b[i], atol=1e-13)
        np.testing.assert_allclose(R, R_b[i], atol=1e-14)
        cmd = body_rates_command_frd_floats(R, tuple(w_cmd[i].tolist()), 0.7)  # type: ignore[arg-type]
        np.testing.assert_allclose(cmd[:2], cmd_b[i][:2], atol=1e-13)  # batch: no yaw term
        assert cmd[2] == -0.7  # the yaw rate about the thrust axis, FLU up → FRD down


def _state() -> list[tuple[float, float, float]]:
    n = (0.1, -0.05, 1.0)
    k = 1.0 / math.sqrt(sum(c * c for c in n))
    return [
        (0.1, -0.2, 0.3),
        (0.05, 0.0, -0.1),
        (n[0] * k, n[1] * k, n[2] * k),
        (0.2, 0.1, 0.0),
        (0.3, -0.2, 9.81),
        (0.0, 0.1, 0.0),
        (0.0, 0.0, 0.2),
    ]


def test_evaluate_gives_the_same_numbers_for_tuples_lists_and_arrays() -> None:
    ctrl = paper_controller()
    x = _state()
    a = ctrl.evaluate(*(np.array(v) for v in x))
    for form in (tuple, list):
        b = ctrl.evaluate(*(form(v) for v in x))
        assert b == a
    batch = ctrl.evaluate_batch(*(np.array([v]) for v in x))
    assert batch.thrust[0] == a.thrust and tuple(batch.tau[0].tolist()) == a.tau


@pytest.mark.parametrize(
    ("index", "value", "words"),
    [
        (0, (math.nan, 0.0, 0.0), "non-finite input to the law: p"),
        (3, (0.0, math.inf, 0.0), "non-finite input to the law: omega"),
        (1, (0.0, 0.0), "v must have shape (3,)"),
        (5, (0.0, 0.0, 0.0, 0.0), "g_dot must have shape (3,)"),
        (2, (0.0, 0.0, 2.0), "n must be a unit vector"),
        (4, (0.0, 0.0, 0.0), "g(t) is zero"),
        (6, ("a", 0.0, 0.0), "g_ddot must be a 3-vector of numbers"),
        (0, ((0.0,), (0.0,), (0.0,)), "p must have shape (3,)"),
    ],
)
def test_a_bad_tuple_input_is_refused_with_its_name(index: int, value: object, words: str) -> None:
    x: list[object] = list(_state())
    x[index] = value
    with pytest.raises(InvalidStateError) as err:
        paper_controller().evaluate(*x)  # type: ignore[arg-type]
    assert words in str(err.value)


def test_integer_and_numpy_scalar_components_are_read_as_floats() -> None:
    ctrl = paper_controller()
    x = _state()
    ref = ctrl.evaluate(*x)
    x_np = [tuple(np.float64(c) for c in v) for v in x]
    got = ctrl.evaluate(*x_np)  # type: ignore[arg-type]
    assert got == ref and type(got.thrust) is float
    x_int = list(x)
    x_int[1] = (0, 0, 0)  # type: ignore[list-item]
    ref_zero = ctrl.evaluate(*[*x[:1], (0.0, 0.0, 0.0), *x[2:]])
    assert ctrl.evaluate(*x_int) == ref_zero


def test_an_anchor_set_directly_rotates_the_route_as_start_does() -> None:
    """Replay rebuilds the anchor by assignment, not start(): the route must turn with it.
    By hand: the route's point (1, 0, 1) turned by 90° is (0, 1, 1); from the origin
    (1, 2, 0.5) that is (1, 3, 1.5) once the transfer is over."""

    law = FlightLaw(paper_controller(), Setpoint((1.0, 0.0, 1.0)), FlightConfig())
    law.anchor = Anchor((1.0, 2.0, 0.5), math.pi / 2, 10.0)
    p = law.reference(10.0 + 30.0).position
    np.testing.assert_allclose(p, [1.0 + 0.0, 2.0 + 1.0, 0.5 + 1.0], atol=1e-12)
    law.start(10.0, np.array([2.0, 1.0, -0.5]), np.array([math.cos(0.0), 0.0, 0.0, 0.0]))
    # NED (2, 1, −0.5) is ENU (1, 2, 0.5); a heading of north is ENU yaw 90°
    np.testing.assert_allclose(law.reference(40.0).position, p, atol=1e-12)
