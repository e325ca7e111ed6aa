"""What keeps the control loop on time: this process's scheduling priority, where the OS allows
it, and no garbage-collector pauses while flying (:func:`collector_paused`).

A companion computer's bridge shares its cores with other work; a setpoint that waits behind a
compile job is a late setpoint. Linux offers two steps: the real-time class (SCHED_FIFO, which
needs CAP_SYS_NICE or root) and a lower nice value (which also needs privileges below 0). Both
are tried in that order; when neither is permitted the caller gets the reason to warn with,
and the flight goes on at normal priority.
"""

from __future__ import annotations

import gc
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger("vt_offboard.realtime")

#: SCHED_FIFO priority: above ordinary threads, well below the kernel's own (IRQ threads at 50)
FIFO_PRIORITY = 10
NICE = -10


def raise_priority(fifo_priority: int = FIFO_PRIORITY, nice: int = NICE) -> tuple[bool, str]:
    """Try SCHED_FIFO at ``fifo_priority``, else ``nice``; returns (raised, what happened)."""
    sched_setscheduler = getattr(os, "sched_setscheduler", None)
    fifo = getattr(os, "SCHED_FIFO", None)
    why_not: list[str] = []
    if sched_setscheduler is not None and fifo is not None:
        try:
            sched_setscheduler(0, fifo, os.sched_param(fifo_priority))
        except OSError as exc:
            why_not.append(f"SCHED_FIFO: {exc.strerror or exc}")
        else:
            return True, f"SCHED_FIFO priority {fifo_priority}"
    else:
        why_not.append("SCHED_FIFO: not available on this OS")
    try:
        current = os.nice(0)
        if current > nice:
            os.nice(nice - current)
    except OSError as exc:
        why_not.append(f"nice {nice}: {exc.strerror or exc}")
    else:
        return True, f"nice {os.nice(0)}"
    return False, "; ".join(why_not)


@contextmanager
def collector_paused() -> Iterator[None]:
    """No garbage-collector pauses while flying: a full collection of a process holding numpy,
    scipy and pymavlink takes tens of milliseconds, and it comes at whatever pass allocates.
    Everything alive before the flight is frozen out of the collector's view (``gc.freeze``) and
    the automatic collector is off; the loop's own garbage is freed by reference counting (its
    per-cycle objects hold no cycles). Restored afterwards."""
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()
