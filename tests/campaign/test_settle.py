"""The "settled" stop: a run stopped as SETTLED has really stopped converging — flown on to
a much longer horizon without the stop it does not converge and stays where it settled."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vt_offboard.campaign.sim import CONVERGED, SETTLED, Runs, SimSettings, simulate_batch
from vt_offboard.config import build_controller
from vt_offboard.control.presets import PRESETS


def _runs(n: int, seed: int) -> Runs:
    rng = np.random.default_rng(seed)
    tilt = np.radians(rng.uniform(0, 40.0, n))
    az = rng.uniform(0, 2 * math.pi, n)
    n0 = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=1)
    return Runs(
        p0=rng.uniform(-1, 1, (n, 3)),
        v0=rng.uniform(-0.5, 0.5, (n, 3)),
        n0=n0,
        omega0=np.zeros((n, 3)),
        seed=np.arange(n, dtype=np.uint64),
        mass_scale=rng.uniform(0.85, 1.15, n),
        thrust_max_m_s2=np.full(n, 19.6),
        thrust_curve_quadratic=rng.uniform(0.0, 0.3, n),
    )


@pytest.mark.parametrize("law", ["flight", "paper"])
def test_a_settled_run_stays_put_and_never_converges(law: str) -> None:
    kw = dict(PRESETS[law]) | {"g_box": tuple(PRESETS[law]["g_box"])}
    ctrl = build_controller(**kw)
    runs = _runs(300, len(law))
    st = SimSettings(dt_s=0.02, horizon_s=8.0, control="sampled", settle_window_s=1.0)
    short = simulate_batch(ctrl, runs, st)
    long = simulate_batch(ctrl, runs, dataclasses.replace(st, horizon_s=40.0, settle_window_s=0))
    settled = np.flatnonzero(short.status == SETTLED)
    if law == "flight":
        assert settled.size >= 10, "mass and thrust-curve errors leave steady offsets"
    for i in settled:
        assert long.status[i] != CONVERGED
        # where it settled is where it still is 32 s or more later: the error it is recorded
        # with is within 10 % (or 2 cm) of the error then (a slow creep is left)
        err_settled, err_later = np.linalg.norm(short.p[i]), np.linalg.norm(long.p[i])
        gap = np.linalg.norm(short.p[i] - long.p[i])
        assert gap <= max(0.02, 0.1 * err_later), (i, err_settled, err_later)
        assert np.linalg.norm(long.v[i]) <= 0.05
    # a run the long flight converges was never called settled
    assert not np.any((long.status == CONVERGED) & (short.status == SETTLED))


def test_settle_settings_are_checked() -> None:
    from vt_offboard.errors import ConfigError

    with pytest.raises(ConfigError, match="settle"):
        SimSettings(dt_s=0.02, settle_window_s=0.001)
    with pytest.raises(ConfigError, match="settle"):
        SimSettings(settle_drop=1.5)
