"""``vt-offboard campaign``: parse, run the chunks on Dask, write the report (thin layer)."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from pathlib import Path
from typing import Any

from vt_offboard.errors import ConfigError

EXIT_OK = 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``campaign`` subcommand on ``subparsers`` (of ``vt-offboard``'s parser)."""
    ap: argparse.ArgumentParser = subparsers.add_parser(
        "campaign",
        help="robustness campaign: many closed-loop runs on Dask, Parquet results, HTML report",
        description="Simulate a campaign of closed-loop runs of system (1) (vectorised RK4) "
        "over distributions of initial states, vehicle variants and law settings; write one "
        "Parquet file per chunk to --out (resumable: finished chunks are kept) and "
        "report.html. Dask runs the chunks: a local cluster (one process per core) by "
        "default, or --scheduler tcp://HOST:PORT.",
    )
    ap.add_argument("spec", nargs="?", metavar="SPEC.toml", help="campaign spec (TOML)")
    ap.add_argument(
        "--preset",
        choices=("robustness", "flight"),
        help="a built-in campaign instead of SPEC.toml: 'robustness' (10⁶ runs: the paper's "
        "law, compiled, on model (1) and five vehicle variants) or 'flight' (2·10⁴ runs: the "
        "law fly flies, FlightLaw with the flight preset's drag estimate, disturbance "
        "observer and hover-thrust filter, against the paper's law with the same gains, on "
        "the honest vehicle: drag, estimate noise and latency, the rate loop; calm and windy). "
        "Example: vt-offboard campaign --preset flight --out out/flight --runs 2000",
    )
    ap.add_argument("--out", required=True, help="output directory (Parquet chunks, report)")
    ap.add_argument("--runs", type=int, default=None, help="total runs (default: the spec's)")
    ap.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="Dask scheduler of an existing cluster ('inline': this process, no Dask; default: "
        "a local cluster)",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local cluster: worker processes (default: one per core)",
    )
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    ap.add_argument("--no-report", action="store_true", help="write the Parquet chunks only")
    return ap


def run(args: argparse.Namespace) -> int:
    """Run the campaign of ``args``; :class:`ConfigError` for bad input (exit 2 upstream)."""
    from vt_offboard.campaign.engine import run_campaign  # noqa: PLC0415 (pyarrow, dask)
    from vt_offboard.campaign.spec import load_spec, preset_spec  # noqa: PLC0415

    if (args.spec is None) == (args.preset is None):
        raise ConfigError("campaign: give exactly one of SPEC.toml or --preset")
    if args.runs is not None and args.runs < 1:
        raise ConfigError(f"--runs must be ≥ 1, got {args.runs}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be ≥ 1, got {args.workers}")
    spec = (
        preset_spec(args.preset, runs=args.runs)
        if args.preset
        else load_spec(args.spec, runs=args.runs)
    )
    out = Path(args.out)
    if not args.verbose and args.scheduler != "inline":
        # Dask's INFO lines (nanny, scheduler) would bury the progress bar; its import sets
        # the level from its config, so import it first
        importlib.import_module("distributed")
        logging.getLogger("distributed").setLevel(logging.WARNING)
    res = run_campaign(
        spec,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print(
        f"campaign {spec.name}: {spec.runs} runs in {len(spec.chunks())} chunks "
        f"({len(res.computed)} computed, {len(res.reused)} already done) in {res.wall_s:.1f} s"
        + (f", {res.runs_per_s:.0f} runs/s" if res.runs_computed else "")
    )
    if not args.no_report:
        from vt_offboard.campaign.report import write_report  # noqa: PLC0415 (matplotlib)

        path = write_report(spec, out, wall_s=res.wall_s, runs_per_s=res.runs_per_s)
        print(f"  report: {path}")
    sys.stdout.flush()
    return EXIT_OK
