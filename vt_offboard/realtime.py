"""Raise this process's scheduling priority for the control loop, where the OS allows it.

A companion computer's bridge shares its cores with other work; a setpoint that waits behind a
compile job is a late setpoint. Linux offers two steps: the real-time class (SCHED_FIFO, which
needs CAP_SYS_NICE or root) and a lower nice value (which also needs privileges below 0). Both
are tried in that order; when neither is permitted the caller gets the reason to warn with,
and the flight goes on at normal priority.
"""

from __future__ import annotations

import logging
import os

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
