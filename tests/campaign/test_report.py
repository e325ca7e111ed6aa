"""The report's re-run command flies the same run: ``vt-offboard simulate`` with it gives the
campaign's numbers for that run (the nominal model is the same system (1))."""

from __future__ import annotations

import html
import json
import re
import shlex
from pathlib import Path

import pyarrow.compute as pc

from vt_offboard.campaign.engine import read_results, run_campaign
from vt_offboard.campaign.report import write_report
from vt_offboard.campaign.spec import parse_spec
from vt_offboard.cli import main

SPEC = """
[campaign]
runs = 12
chunk_runs = 12
seed = 4
dt_s = 0.01
horizon_s = 1.0

[initial]
position_error_m = {uniform = [0.5, 1.5]}
velocity_m_s = 0.3
tilt_deg = {uniform = [100.0, 170.0]}
rate_rad_s = 0.4

[[law]]
name = "barrier"
preset = "flight"
v_theta = "barrier"
v_theta_k = 10.0
eps = 1.99
"""


def test_rerun_command_reproduces_a_worst_case(tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    out = tmp_path / "camp"
    run_campaign(spec, out, scheduler="inline", progress=False)
    page = write_report(spec, out).read_text(encoding="utf-8")
    assert "Theorem 7" in page
    cmds = [
        html.unescape(c) for c in re.findall(r"<code>(vt-offboard simulate [^<]*)</code>", page)
    ]
    assert cmds, "a 1 s horizon leaves runs from 100-170° unconverged: worst cases listed"
    table = read_results(out)
    status = dict(zip(table["run_id"].to_pylist(), table["status"].to_pylist(), strict=True))
    ids = [int(re.search(r"--out out/rerun-(\d+)", c).group(1)) for c in cmds]  # type: ignore[union-attr]
    timeouts = [i for i in ids if status[i] == "timeout"]
    assert timeouts, "a 1 s horizon leaves runs from 100-170° still flying"
    run_id = timeouts[0]
    argv = shlex.split(cmds[ids.index(run_id)])[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "rerun")
    assert main([*argv, "--no-plots"]) == 0
    summary = json.loads((tmp_path / "rerun" / "summary.json").read_text(encoding="utf-8"))
    row = table.filter(pc.equal(table["run_id"], run_id))
    assert row.num_rows == 1
    assert abs(row["max_tilt_deg"][0].as_py() - summary["max_tilt_deg"]) < 1e-6
    assert abs(row["final_position_error_m"][0].as_py() - summary["final_position_error_m"]) < 1e-9
    assert abs(row["V0"][0].as_py() - summary["V_initial"]) < 1e-9 * max(1.0, summary["V_initial"])
