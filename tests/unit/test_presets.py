"""The law's presets: ``paper`` is Section V exactly (simulate's default), ``flight`` is what
``fly``/``demo`` use, both admissible (assumption (9)), with the cone angle α⋆ of Proposition 2."""

from __future__ import annotations

import math

import pytest

from vt_offboard.cli import _fly_config, _law_settings, _parser
from vt_offboard.config import build_controller
from vt_offboard.control import paper_controller


def _ctrl(argv: list[str]):  # type: ignore[no-untyped-def]
    s = _law_settings(_parser().parse_args(argv))
    return s, build_controller(**{**s, "g_box": tuple(s["g_box"])})


def test_simulate_defaults_to_the_papers_section_v_law() -> None:
    s, ctrl = _ctrl(["simulate"])
    assert ctrl == paper_controller()
    assert s["gains_xy"] == [0.5, 0.5, 0.5, 0.5]
    assert math.degrees(ctrl.alpha_star) == pytest.approx(24.5, abs=0.05)  # equations.md


@pytest.mark.parametrize("command", ["fly", "demo"])
def test_fly_and_demo_default_to_the_flight_preset_with_its_extensions(command: str) -> None:
    s, ctrl = _ctrl([command])
    assert s["gains_xy"] == [2.0, 2.5, 1.0, 1.0]
    assert ctrl.v_theta.k == 40.0  # type: ignore[attr-defined]
    assert ctrl.k_theta == 5.0
    # assumption (9): u∞_z = 2 · 0.5 + 2.5 · 0.5 = 2.25 < g − r_z = 9.80665 − 3.5
    assert ctrl.law.u_inf == (4.5, 2.25)
    a, b = 9.80665 - 3.5 - 2.25, 7.0 + 4.5  # Proposition 2, by hand
    assert ctrl.alpha_star == pytest.approx(math.acos(a / math.sqrt(a * a + 2 * b * b)))
    assert math.degrees(ctrl.alpha_star) == pytest.approx(76.0, abs=0.05)
    if command == "fly":
        fc = _fly_config(_parser().parse_args([command])).flight
        assert (fc.drag_per_mass, fc.drag_max, fc.disturbance_bw) == (0.5, 2.0, 4.5)


def test_fly_with_the_paper_preset_is_the_paper_law_without_extensions() -> None:
    args = _parser().parse_args(["fly", "--preset", "paper", "--gravity", "9.81"])
    s = _law_settings(args)
    assert build_controller(**{**s, "g_box": tuple(s["g_box"])}) == paper_controller()
    fc = _fly_config(args).flight
    assert (fc.drag_per_mass, fc.drag_max, fc.disturbance_bw) == (0.0, 0.0, 0.0)


def test_an_option_overrides_one_value_of_the_preset() -> None:
    s, _ = _ctrl(["fly", "--k-theta", "3", "--gains-z", "1,1,0.5,0.5"])
    assert s["k_theta"] == 3.0
    assert s["gains_z"] == [1.0, 1.0, 0.5, 0.5]
    assert s["gains_xy"] == [2.0, 2.5, 1.0, 1.0]
