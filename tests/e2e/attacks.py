"""Flights under attack: the one way the fuzz and injection tests fly while they send.

:func:`fly_under_attack` flies a lockstep bridge while ``attack()`` runs on a thread from the
moment the flight is on its way, then lets at least 5 s of the route pass (1000 cycles at
100 Hz after the 5 s take-off) and stops the flight as Ctrl-C stops it. The flight's own
duration is only a cap: how fast an attacker sends against how fast a lockstep flight runs
depends on the machine, and the attack must neither outlast the flight nor be cut short by it.
Every wait has a deadline (:func:`wait_for`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from vt_offboard.bridge import Bridge


def wait_for(cond: Callable[[], bool], what: str, timeout_s: float = 30.0) -> None:
    """Poll ``cond`` every 2 ms until it holds; AssertionError naming ``what`` after
    ``timeout_s`` of wall time (a deadline against a hang, never a measure: the waits here are
    for events of the flight, whose numbers are the lockstep mock's)."""
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.002)


def still_flying(bridge: Bridge, what: str) -> None:
    """AssertionError when the flight ended before the attack did (``what`` was sent)."""
    assert bridge.phase == "flying", f"the flight ended after {what}"


def fly_under_attack(
    bridge: Bridge, attack: Callable[[], None], join_s: float = 60.0
) -> tuple[Any, list[str]]:
    """Fly ``bridge`` with ``attack()`` on a thread once it flies; (the report, the failures:
    the AssertionErrors the attack or the waits raised)."""
    failures: list[str] = []

    def run() -> None:
        try:
            wait_for(lambda: bridge.phase == "flying", "the flight", 60.0)
            attack()
            # 1000 cycles: the 5 s transfer and 5 s of the route at the default 100 Hz
            wait_for(lambda: bridge.recorder.cycles >= 1000, "5 s of the route", 120.0)
        except AssertionError as exc:
            failures.append(str(exc))
        finally:
            bridge.stop.record("SIGINT")

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        rep = bridge.run()
    finally:
        th.join(timeout=join_s)
    return rep, failures
