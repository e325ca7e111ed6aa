"""``vt-offboard replay``: a recorded flight (our ``.npz``, ``.tlog``, ``.ulg``, ArduPilot
``.bin``) through the law; the report, and the log played to Foxglove with ``--live``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vt_offboard.cli.common import (
    EXIT_OK,
    _add_talk_options,
    _output_dir,
    _settings,
    _warn_ignored,
)
from vt_offboard.config import ReplayCommand, add_options


def add_parser(sub: Any) -> None:
    """``replay``'s subcommand, its options generated from the settings."""
    rep = sub.add_parser(
        "replay",
        help="replay a recorded flight (our .npz, .tlog, .ulg, ArduPilot .bin) through the law",
        description="Rebuild the paper's state along a recorded flight, evaluate the law at every "
        "sample and report metrics (JSON and a table), plots and an HTML report.",
    )
    add_options(rep, ReplayCommand)
    _add_talk_options(rep)


def _cmd_replay(args: argparse.Namespace) -> int:
    from vt_offboard.replay.report import run_replay  # noqa: PLC0415

    cmd = _settings(args, ReplayCommand)
    _output_dir(cmd.replay.out)
    _warn_ignored(cmd.trajectory, None)
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.2f} s] {msg}", file=sys.stderr, flush=True)

    print("\n".join(run_replay(cmd, progress, _reading_bar(Path(cmd.replay.log)))))
    code = EXIT_OK
    if cmd.live.live is not None:  # issue 21: then the log, played to Foxglove
        from vt_offboard.viewer.live import play_file  # noqa: PLC0415

        play_file(Path(cmd.replay.log), cmd.live.live, cmd.live.live_speed, say=print)
    return code


def _reading_bar(path: Path) -> Callable[[float], None] | None:
    """A text progress bar on stderr for logs big enough to make a person wait (> 20 MB)."""
    try:
        if path.stat().st_size < 20_000_000:
            return None
    except OSError:  # not there (a directory's log, or a bad path: the reader says which)
        return None

    def show(fraction: float) -> None:
        n = int(30 * fraction)
        print(
            f"\rreading {path.name} [{'#' * n}{'.' * (30 - n)}] {fraction * 100:5.1f} %",
            end="" if fraction < 1 else "\n",
            file=sys.stderr,
            flush=True,
        )

    return show
