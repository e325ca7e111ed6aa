"""Campaign specs: bad input is one clear error naming the key; grids are crossed; the runs
split over the (law, vehicle) groups adds up."""

from __future__ import annotations

import numpy as np
import pytest

from vt_offboard.campaign.spec import chunk_runs, parse_spec, preset_spec
from vt_offboard.errors import ConfigError


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("runs = 3", "unknown key(s) runs"),
        ('[campaign]\nruns = "x"', "runs must be a whole number"),
        ("[campaign]\nhorizon_s = -1.0", "horizon_s"),
        ("[initial]\ntilt_deg = {uniform = [0]}", "initial.tilt_deg"),
        ("[initial]\ntilt_deg = {uniform = [10, 0]}", "lo ≤ hi"),
        ('[[law]]\npreset = "nope"', "law preset"),
        ('[[law]]\npreset = "paper"\nk_theta = "x"', "k_theta"),
        ('[[law]]\npreset = "paper"\ngains_z = [5.0, 5.0, 5.0, 5.0]', "assumption (9)"),
        ('[[vehicle]]\ncontrol = "magic"', "control"),
        ("[[vehicle]]\nmass_scale = {normal = [1, -1]}", "std ≥ 0"),
        ("[[vehicle]]\nshare = 0", "share"),
        ("[[vehicle]]\nwingspan = 1", "unknown key(s) wingspan"),
    ],
)
def test_bad_specs_give_one_line_errors(text: str, needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_spec(text)
    assert needle in str(err.value)
    assert "\n" not in str(err.value)


def test_grids_are_crossed_and_shares_add_up() -> None:
    spec = parse_spec(
        "[campaign]\nruns = 12\nchunk_runs = 5\n"
        "[initial]\ntilt_deg = {grid = [0.0, 90.0]}\nrate_rad_s = {grid = [0.0, 1.0, 2.0]}\n"
        '[[vehicle]]\nname = "a"\nshare = 1\n[[vehicle]]\nname = "b"\nshare = 2\n'
    )
    assert [g.runs for g in spec.groups] == [4, 8]
    assert sum(c.count for c in spec.chunks()) == 12
    ids = [i for c in spec.chunks() for i in range(c.first_run_id, c.first_run_id + c.count)]
    assert ids == list(range(12))
    b = [c for c in spec.chunks() if c.group == 1]
    cols = [chunk_runs(spec, c).columns for c in b]
    tilt = np.concatenate([c["tilt_deg"] for c in cols])
    rate = np.concatenate([c["rate_rad_s"] for c in cols])
    pairs = {(float(t), float(r)) for t, r in zip(tilt[:6], rate[:6], strict=True)}
    assert pairs == {(t, r) for t in (0.0, 90.0) for r in (0.0, 1.0, 2.0)}
    first = chunk_runs(spec, b[0]).runs
    np.testing.assert_allclose(np.linalg.norm(first.n0, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arccos(first.n0[:, 2])), tilt[: b[0].count], atol=1e-9)
    np.testing.assert_allclose((first.omega0 * first.n0).sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(first.omega0, axis=1), rate[: b[0].count], atol=1e-12)


def test_the_robustness_preset_has_a_million_runs() -> None:
    spec = preset_spec("robustness")
    assert spec.runs >= 1_000_000
    assert sum(c.count for c in spec.chunks()) == spec.runs
    assert any(g.nominal for g in spec.groups)
