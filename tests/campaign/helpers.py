"""Shared pieces of the campaign tests: a small spec and an exact table comparison."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

#: 2 laws × 2 vehicles (one nominal, one sampled/noisy/heavy), 8 chunks of 10 short flights.
SMALL_SPEC = """
[campaign]
name = "small"
runs = 80
chunk_runs = 10
seed = 7
dt_s = 0.02
horizon_s = 1.0

[initial]
position_error_m = {uniform = [0.0, 1.0]}
velocity_m_s = {uniform = [0.0, 0.5]}
tilt_deg = {grid = [0.0, 60.0, 120.0, 170.0]}
rate_rad_s = 0.2

[[law]]
name = "flight"
preset = "flight"

[[law]]
name = "barrier"
preset = "flight"
v_theta = "barrier"
v_theta_k = 10.0
eps = 1.9

[[vehicle]]
name = "nominal"

[[vehicle]]
name = "noisy"
control = "sampled"
delay_steps = 1
mass_scale = {uniform = [1.0, 1.2]}
noise_position_m = 0.02
"""


def assert_tables_equal(a: pa.Table, b: pa.Table) -> None:
    """Same columns, same values in the same rows, NaN equal to NaN (bit-for-bit floats)."""
    assert a.column_names == b.column_names
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        x, y = a.column(name), b.column(name)
        if pa.types.is_floating(x.type):
            np.testing.assert_array_equal(x.to_numpy(), y.to_numpy(), err_msg=name)
        else:
            assert x.to_pylist() == y.to_pylist(), name
