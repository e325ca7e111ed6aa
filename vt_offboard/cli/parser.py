"""The ``vt-offboard`` argument parser: the top-level options, then each command's subparser
from its own module (options generated from :mod:`vt_offboard.config`), in the order ``--help``
lists them."""

from __future__ import annotations

import argparse

from vt_offboard import __version__
from vt_offboard.cli import demo, fly, replay, shadow, simulate


def _parser() -> argparse.ArgumentParser:
    """The command line: every setting's option generated from :mod:`vt_offboard.config`;
    options outside the settings (``--config``) are added by the commands' modules."""
    ap = argparse.ArgumentParser(
        prog="vt-offboard",
        description="Vector-thrust nonlinear position control (the paper's law) over MAVLink.",
    )
    ap.add_argument("--version", action="version", version=f"vt-offboard {__version__}")
    talk = ap.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    talk.add_argument(
        "-q",
        "--quiet",
        dest="log_quiet",
        action="store_true",
        help="warnings and errors only; fly, demo and shadow also without the live status line",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    simulate.add_parser(sub)
    fly.add_parser(sub)
    demo.add_parser(sub)
    replay.add_parser(sub)
    shadow.add_parser(sub)  # issue 21: vt_offboard/shadow/
    # --- campaign (issue 12): its options live in vt_offboard/campaign/cli.py ---
    from vt_offboard.campaign import cli as campaign_cli  # noqa: PLC0415 (a separate block)

    campaign_cli.add_parser(sub)
    return ap
