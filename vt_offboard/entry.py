"""The ``vt-offboard`` console script: stop requests are handled from its first line.

The signal handlers (:mod:`vt_offboard.stop`, standard library only) are installed before the
command line, numpy and pymavlink are imported, so a Ctrl-C in the first seconds is recorded
like any other (the command then stops at its first wait, having commanded nothing) instead of
a KeyboardInterrupt traceback.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Sequence

from vt_offboard.stop import StopRequest, handling_stop_signals


def say_on_stderr(text: str) -> None:
    """A stop request acknowledged on stderr at once, so the user sees it arrived (a closed
    stderr changes nothing)."""
    with contextlib.suppress(OSError, ValueError):
        print(text, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vt-offboard``."""
    stop = StopRequest(say_on_stderr)
    with handling_stop_signals(stop):
        from vt_offboard import cli  # noqa: PLC0415 (after the handlers: the slow imports)

        return cli.main(argv, stop=stop)


if __name__ == "__main__":
    sys.exit(main())
