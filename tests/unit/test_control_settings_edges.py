"""The law's settings on both sides of every edge (21), (8): refused with the parameter named, or
accepted (issue 23 item 6: the mutants ``value > 0`` → ``value >= 0``, ``ε > 2`` → ``ε >= 2``
and the parameter's name in the message survived every other test).

Edges from the paper: every gain of the saturated PD is > 0 (version A divides by ``k_p``,
``β = 1/(2 k_p)``); the linear ``V_θ`` needs ``ε > 2`` so that every ``ξ ∈ [0, 2]`` is admissible
(21); the barrier is for ``ε ≤ 2``, with ``α ≥ 1``.
"""

from __future__ import annotations

import math

import pytest

from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
)
from vt_offboard.errors import ConfigError

#: The float just above 2 (binary-exact edges, no tolerance involved).
ABOVE_2 = math.nextafter(2.0, 3.0)


@pytest.mark.parametrize("name", ["k_p", "k_v", "sigma_p", "sigma_v"])
def test_a_zero_gain_of_the_saturated_pd_is_refused_by_name(name: str) -> None:
    with pytest.raises(ConfigError, match=f"^saturated PD gain {name} must be a finite number > 0"):
        AxisGains(**{name: 0.0})
    # the least positive float is > 0: accepted; u∞ = k_p σ_p + k_v σ_v = 0 + 0.5 · 0.5 (one
    # product is below the least float, and 0.25 + it rounds to 0.25)
    assert AxisGains(**{name: 5e-324}).u_inf == 0.25


def test_the_linear_v_theta_slope_is_named_when_refused() -> None:
    with pytest.raises(ConfigError, match=r"^V_θ slope k must be a finite number > 0, got 0\.0$"):
        LinearVTheta(k=0.0)


def test_the_linear_v_theta_needs_eps_above_2() -> None:
    """(21): ``ε = 2`` would leave ``ξ = 2`` (n = −n_cl) outside; just above 2 is enough."""
    with pytest.raises(ConfigError, match=r"linear V_θ needs ε > 2 \(21\), got ε = 2.0"):
        LinearVTheta(eps=2.0)
    assert LinearVTheta(eps=ABOVE_2).eps == ABOVE_2


def test_the_barrier_takes_eps_up_to_2_and_alpha_from_1() -> None:
    assert BarrierVTheta(eps=2.0, alpha=1.0).eps == 2.0
    with pytest.raises(ConfigError, match="the barrier V_θ is for ε ≤ 2"):
        BarrierVTheta(eps=ABOVE_2)
    with pytest.raises(ConfigError, match="barrier exponent α must be ≥ 1"):
        BarrierVTheta(alpha=math.nextafter(1.0, 0.0))
    with pytest.raises(ConfigError, match="barrier exponent α must be ≥ 1"):
        BarrierVTheta(alpha=math.inf)


def test_beta_b_is_for_version_b_and_inside_the_bound() -> None:
    """Version B's ``β`` per axis group lies in ``(0, k_v / (1 + k_v²/(4 k_p)))``: with the
    default gains (all 0.5) the bound is 0.5 / (1 + 0.25/2) = 4/9."""
    with pytest.raises(ConfigError, match=r"^beta_B is only used by Lyapunov version B$"):
        SaturatedPD(lyapunov="A", beta_B=(0.1, 0.1))
    bound = 4.0 / 9.0
    assert AxisGains().beta_B_max == pytest.approx(bound, rel=1e-15)
    below = math.nextafter(bound, 0.0)
    assert SaturatedPD(lyapunov="B", beta_B=(below, below)).betas == (below, below)
    with pytest.raises(ConfigError, match="version-B β_z must lie in"):
        SaturatedPD(lyapunov="B", beta_B=(0.1, AxisGains().beta_B_max))
    with pytest.raises(ConfigError, match="version-B β_xy must lie in"):
        SaturatedPD(lyapunov="B", beta_B=(0.0, 0.1))


def test_an_unknown_lyapunov_version_is_named() -> None:
    """Only the two pairs of equations.md exist; the error names the version given."""
    with pytest.raises(ConfigError, match=r"^Lyapunov version must be 'A' or 'B', got 'C'$"):
        SaturatedPD(lyapunov="C")  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [(0.1,), (0.1, 0.1, 0.1)])
def test_beta_b_of_the_wrong_length_is_named(bad: tuple[float, ...]) -> None:
    with pytest.raises(ConfigError, match=r"^beta_B is \(β_xy, β_z\)"):
        SaturatedPD(lyapunov="B", beta_B=bad)


@pytest.mark.parametrize("name", ["k_theta", "v_omega", "k_omega", "g"])
def test_the_controller_gains_must_be_finite_numbers_above_zero(name: str) -> None:
    """k_θ, v_ω, k_ω of (25), (31), (32) and g: 0, −1, inf and a string are refused by name;
    0.75 is accepted (for g: the paper's law has u∞_z = 0.5 < g − r_z = 0.75, assumption (9))."""
    for bad in (0.0, -1.0, math.inf, "1"):
        with pytest.raises(ConfigError, match=rf"^{name} must be a finite number > 0, got"):
            VectorThrustController(**{name: bad})
    assert getattr(VectorThrustController(**{name: 0.75}), name) == 0.75


def test_the_gravity_box_radii_are_finite_and_not_negative() -> None:
    """(2): r = (r_xy, r_z) with r ≥ 0; 0 and 0.5 are radii, −1 and inf are not."""
    for box in [(0.0, 0.0), (0.5, 0.5)]:
        assert VectorThrustController(g_box=box).g_box == box
    for box in [(-1.0, 0.0), (0.0, -1.0), (math.inf, 0.0), (0.0, math.inf)]:
        with pytest.raises(ConfigError, match=r"^gravity box radii \(r_xy, r_z\) must be finite"):
            VectorThrustController(g_box=box)


def test_assumptions_2_and_9_on_their_edges() -> None:
    """(2): r_z < g, so r_z = g = 8 is refused. (9): u∞_z < g − r_z; the paper's law has
    u∞_z = 0.5 · 0.5 + 0.5 · 0.5 = 0.5, so with g = 8 (binary-exact) r_z = 7.5 leaves exactly
    0.5 (refused) and r_z = 7.4375 leaves 0.5625 (accepted)."""
    with pytest.raises(ConfigError, match=r"^assumption \(2\) needs r_z < g, got r_z = 8.0 ≥ g"):
        VectorThrustController(g=8.0, g_box=(0.0, 8.0))
    with pytest.raises(ConfigError, match=r"^assumption \(9\) needs u∞_z < g − r_z .* = 0.5;"):
        VectorThrustController(g=8.0, g_box=(0.0, 7.5))
    assert VectorThrustController(g=8.0, g_box=(0.0, 7.4375)).g_box == (0.0, 7.4375)
