"""Campaign runs flown by FlightLaw (``flight_law = true``, the ``flight`` campaign preset): the law
``fly`` flies, on the campaign's vehicle (issue 23 item 4).

Independent checks: with the flight extensions off, FlightLaw is the paper's law behind the frame
conversions, so its runs must be the paper-law runs of the same vehicle flown by the law's batch
path (no FlightLaw, no MAVLink frames); a steady wind leaves the paper's saturated PD an offset
downwind (no integral action) that the disturbance observer removes; the engine's resume and
the report work for these groups as for any other.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tests.campaign.helpers import assert_tables_equal
from vt_offboard.campaign.cli import add_parser
from vt_offboard.campaign.engine import chunk_path, read_results, run_campaign
from vt_offboard.campaign.flown import flight_config
from vt_offboard.campaign.report import write_report
from vt_offboard.campaign.runs import CONVERGED
from vt_offboard.campaign.sim import Outcome, Runs, SimSettings, simulate_batch
from vt_offboard.campaign.spec import PRESET_SPECS, parse_spec, preset_spec
from vt_offboard.config import FlyCommand, controller_from_kwargs
from vt_offboard.errors import ConfigError
from vt_offboard.model import P_COLS, P_DRAG, P_WIND, VehicleFlags, hover_g

#: fly's controller for its default (flight) preset
CTRL = controller_from_kwargs(FlyCommand().law.controller_kwargs())
#: every flight extension off: FlightLaw is then the paper's law in MAVLink's frames
OFF = {"drag_per_mass": 0.0, "drag_max": 0.0, "disturbance_bw": 0.0, "no_hover_estimate": True}


def _runs(p0: np.ndarray, n0: np.ndarray, **vehicle: object) -> Runs:
    """Runs from rest on the honest vehicle of the ``flight`` preset (drag, rate loop, thrust
    up to twice the hover), plus ``vehicle``'s (N,) or (N, 3) parameters."""
    N = p0.shape[0]
    base: dict[str, object] = {
        "rate_lag_s": np.full(N, 0.05),
        "max_rate_rad_s": np.full(N, 6.0),
        "thrust_max_m_s2": np.full(N, CTRL.g / 0.5),
        "drag_per_mass": np.full(N, 1.0),
    }
    base.update(vehicle)
    return Runs(
        p0=p0,
        v0=np.zeros((N, 3)),
        n0=n0,
        omega0=np.zeros((N, 3)),
        seed=np.arange(N, dtype=np.uint64),
        **base,  # type: ignore[arg-type]
    )


def _tilted(tilt_rad: np.ndarray, az_rad: np.ndarray) -> np.ndarray:
    return np.stack(
        [np.sin(tilt_rad) * np.cos(az_rad), np.sin(tilt_rad) * np.sin(az_rad), np.cos(tilt_rad)],
        axis=1,
    )


def _final(o: Outcome) -> np.ndarray:
    return np.concatenate([o.p, o.v, o.n, o.omega], axis=1)


def test_a_flight_law_group_flies_flys_own_controller_and_config() -> None:
    """The group's law is the one ``fly`` builds for its default preset (its controller from
    ``FlyCommand``'s law settings, its FlightConfig from ``FlightSettings.flight_config``),
    read in the local frame: the same numbers, setting by setting."""
    spec = preset_spec("flight", runs=8)
    (g,) = [g for g in spec.groups if g.flown and g.vehicle_name == "honest"]
    fly = FlyCommand()
    assert g.flight_config() == dataclasses.replace(
        fly.flight.flight_config(fly.law.preset), frame="local"
    )
    ours, theirs = g.controller(), controller_from_kwargs(fly.law.controller_kwargs())
    assert (ours.g, ours.g_box, ours.k_theta, ours.v_theta) == (
        theirs.g,
        theirs.g_box,
        theirs.k_theta,
        theirs.v_theta,
    )
    assert ours.law == theirs.law


def test_extensions_off_a_planar_start_is_the_paper_law_run_to_rounding() -> None:
    """Starts in the x–z plane from rest, the vehicle of the ``flight`` preset without noise
    (20 ms latency, drag 1 /s, rate loop): by symmetry ω^cl is along y, ⊥ n, so FlightLaw's
    command (Π(n) ω^cl as FRD rates, back through Π(n) R Ω) and the paper law's ω^cl are the
    same vector and only rounding separates the two paths (the frame round trip, ~1e-16 a
    step, in a contracting loop: 1e-9 leaves six orders of margin and catches any modelling
    difference, e.g. a thrust or rate scale off by 1e-7). Gentle starts (≤ 0.4 m, ≤ 15°):
    FlightLaw's own 3 rad/s command limit is not reached."""
    rng = np.random.default_rng(11)
    N = 8
    p0 = np.zeros((N, 3))
    p0[:, 0] = rng.uniform(-0.4, 0.4, N)
    p0[:, 2] = rng.uniform(-0.3, 0.3, N)
    n0 = _tilted(np.radians(rng.uniform(-15.0, 15.0, N)), np.zeros(N))
    runs = _runs(p0, n0)
    st = SimSettings(dt_s=0.02, horizon_s=6.0, control="sampled", delay_steps=1, stop=False)
    flown = simulate_batch(CTRL, runs, st, flight=flight_config("flight", OFF))
    paper = simulate_batch(CTRL, runs, st, compiled=False)
    assert float(np.abs(paper.p).max()) < 0.05, "the paper-law runs converge: a loop to compare"
    np.testing.assert_allclose(_final(flown), _final(paper), rtol=0, atol=1e-9)
    np.testing.assert_allclose(flown.max_rate_rad_s, paper.max_rate_rad_s, rtol=0, atol=1e-9)


def test_extensions_off_any_start_differs_from_the_paper_law_only_at_first_order_in_the_step() -> (
    None
):
    """Starts in 3-D with estimate noise: the paper law's ω^cl (25) has a component along n,
    FlightLaw commands Π(n) ω^cl (the rest is its yaw law's, an axis the reduced model does
    not have). Held over a step in the world frame, that component leaks into the rate loop
    as n turns within the step: a difference of first order in the step, which the
    continuous limit removes. So the paths agree to within that integration error: below
    50 µm at 20 ms, and halving the step halves it (ratio 1.6–2.6: first order, not a
    modelling difference, which would not shrink)."""
    rng = np.random.default_rng(5)
    N = 8
    p0 = rng.normal(size=(N, 3)) * 0.3
    n0 = _tilted(np.radians(rng.uniform(0.0, 20.0, N)), rng.uniform(0.0, 2 * math.pi, N))
    runs = _runs(p0, n0, noise_position_m=np.full(N, 0.01), noise_rate_rad_s=np.full(N, 0.02))
    gaps = []
    for h in (0.02, 0.01):
        st = SimSettings(dt_s=h, horizon_s=3.0, control="sampled", delay_steps=1, stop=False)
        flown = simulate_batch(CTRL, runs, st, flight=flight_config("flight", OFF))
        paper = simulate_batch(CTRL, runs, st, compiled=False)
        gaps.append(float(np.abs(flown.p - paper.p).max()))
    assert 0 < gaps[0] < 50e-6
    assert 1.6 < gaps[0] / gaps[1] < 2.6, gaps


def test_a_steady_wind_is_rejected_only_with_the_disturbance_observer() -> None:
    """A 1 m/s wind through the vehicle's drag of 1 /s pushes with 1 m/s² (within the
    observer's bound). The paper's saturated PD has no integral action: without the observer
    every run stops settled at an offset, downwind (the error along the wind); with
    ``fly``'s observer (4.5 rad/s) every run converges to 5 cm."""
    rng = np.random.default_rng(3)
    N = 6
    heading = rng.uniform(0.0, 2 * math.pi, N)
    wind_dir = np.stack([np.cos(heading), np.sin(heading), np.zeros(N)], axis=1)
    p0 = rng.normal(size=(N, 3)) * 0.2
    n0 = _tilted(np.radians(rng.uniform(0.0, 10.0, N)), rng.uniform(0.0, 2 * math.pi, N))
    runs = _runs(p0, n0, wind_mean_m_s=1.0 * wind_dir)
    st = SimSettings(
        dt_s=0.02, horizon_s=12.0, control="sampled", delay_steps=1, settle_window_s=1.0
    )
    with_dob = simulate_batch(CTRL, runs, st, flight=flight_config("flight", {}))
    without = simulate_batch(CTRL, runs, st, flight=flight_config("flight", {"disturbance_bw": 0}))
    assert (with_dob.status == CONVERGED).all(), with_dob.status
    assert not (without.status == CONVERGED).any(), without.status
    offset = np.linalg.norm(without.p[:, :2], axis=1)
    assert (offset > 0.3).all(), offset
    downwind = (without.p[:, :2] * wind_dir[:, :2]).sum(axis=1)
    assert (downwind > 0.95 * offset).all(), (downwind, offset)


def test_the_flight_preset_runs_through_the_engine_resumes_and_is_reported(
    tmp_path: Path,
) -> None:
    """The ``flight`` campaign (a few runs): each group its chunk; run again, nothing is
    recomputed; a lost chunk is recomputed to the same rows bit for bit (a run is a function
    of the spec alone); the report names FlightLaw and the preset it flies."""
    spec = preset_spec("flight", runs=8)
    out = tmp_path / "camp"
    first = run_campaign(spec, out, scheduler="inline", progress=False)
    assert len(first.computed) == len(spec.chunks()) == 4
    table = read_results(out)
    flown = np.asarray(table["flight_law"].to_numpy(zero_copy_only=False), dtype=bool)
    assert flown.sum() == 4
    assert set(table["law"].to_pylist()) == {"paper-law", "fly"}
    again = run_campaign(spec, out, scheduler="inline", progress=False)
    assert again.computed == ()
    (i,) = [c.index for c in spec.chunks() if spec.groups[c.group].flown][:1]
    chunk_path(out, i).unlink()
    redo = run_campaign(spec, out, scheduler="inline", progress=False)
    assert redo.computed == (i,)
    assert_tables_equal(read_results(out), table)
    page = write_report(spec, out).read_text(encoding="utf-8")
    assert "Campaign 'flight'" in page
    assert "FlightLaw (fly --preset flight)" in page
    assert "the law&#x27;s kernel (flight gains)" in page


@pytest.mark.parametrize(
    ("law", "vehicle", "says"),
    [
        ('flight_law = true\npreset = "flight"', 'control = "continuous"', "rate loop"),
        ('flight_law = true\npreset = "flight"', 'control = "sampled"', "rate_lag_s"),
        ('preset = "flight"\ndisturbance_bw = 2.0', 'control = "sampled"', "flight_law = true"),
        ('flight_law = "yes"', 'control = "sampled"\nrate_lag_s = 0.05', "true or false"),
        (
            "flight_law = true\ndisturbance_bw = -1.0",
            'control = "sampled"\nrate_lag_s = 0.05',
            r"--disturbance-bw must be in \[0, 100\]",  # fly's own check and message
        ),
    ],
    ids=["continuous", "no-rate-loop", "option-without-flag", "flag-not-bool", "bad-option"],
)
def test_a_flight_law_group_that_cannot_fly_is_refused_naming_why(
    law: str, vehicle: str, says: str
) -> None:
    text = f'[[law]]\nname = "fly"\n{law}\n\n[[vehicle]]\nname = "v"\n{vehicle}\n'
    with pytest.raises(ConfigError, match=says):
        parse_spec(text)


def test_the_command_line_offers_every_campaign_preset() -> None:
    """``--preset``'s choices (written out in ``campaign/cli.py``, which imports no numpy) are
    the presets ``preset_spec`` knows."""
    sub = argparse.ArgumentParser().add_subparsers()
    ap = add_parser(sub)
    (action,) = [a for a in ap._actions if a.dest == "preset"]
    assert tuple(action.choices or ()) == tuple(PRESET_SPECS)


def test_a_converged_run_in_a_steady_wind_leans_into_it() -> None:
    """Hand-worked: at rest on the point with drag 1 /s in a 1 m/s wind along x, (1) asks
    ``T n = g e3 − k_d w = (−1, 0, g)``: the thrust leans upwind by atan(1/g) (5.8°, so
    ``1 − nᵀe3 = 5.2e-3``, beyond the 1e-3 of convergence, which is why the convergence test
    takes this attitude and not the paper's n⋆ = e3). Without drag, the paper's g."""
    g = (0.0, 0.0, 9.81)
    pr = [0.0] * P_COLS
    pr[P_DRAG], pr[P_WIND] = 1.0, 1.0
    flags = VehicleFlags(*(False,) * 13)._replace(drag_on=True, wind_on=True)
    assert hover_g(g, (0.0, 0.0, 0.0), pr, flags) == (-1.0, 0.0, 9.81)
    # along a reference moving at 2 m/s upwind the drag on the air speed adds to the lean
    assert hover_g(g, (-2.0, 0.0, 0.0), pr, flags) == (-3.0, 0.0, 9.81)
    assert hover_g(g, (-2.0, 0.0, 0.0), pr, VehicleFlags(*(False,) * 13)) == g
    assert 1.0 - 9.81 / math.hypot(1.0, 9.81) == pytest.approx(5.2e-3, abs=1e-4)
