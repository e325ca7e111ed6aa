"""The law in the loop: an estimate (NED/FRD) in, a thrust + body-rate command (FRD) out, for
one flight. Pure: no I/O and no clock; time is the autopilot's, handed in.

One job a module:

- :mod:`~vt_offboard.flight.law`: :class:`FlightLaw` (anchoring, the tracking error, ``g(t)``
  with the flight extensions, the law, the command), :class:`Anchor`, :class:`Cycle`,
  :func:`elapsed_s`;
- :mod:`~vt_offboard.flight.start`: :class:`StartSegment` (the transfer and the gentle start);
- :mod:`~vt_offboard.flight.observer`: :class:`DisturbanceObserver` (ŵ),
  :func:`observer_bounds` (what it guarantees, :class:`ObserverBounds`);
- :mod:`~vt_offboard.flight.drag`: :class:`DragEstimator` (k̂_d);
- :mod:`~vt_offboard.flight.hover`: :class:`HoverThrustKF` (the hover thrust).

Their settings, :class:`FlightConfig`, are declared once in :mod:`vt_offboard.settings.flight`.
Every name is importable from here (``from vt_offboard.flight import FlightLaw``).
"""

from vt_offboard.flight.drag import DragEstimator
from vt_offboard.flight.hover import HoverThrustKF
from vt_offboard.flight.law import GROUND_HOLD_S, Anchor, Cycle, FlightLaw, elapsed_s
from vt_offboard.flight.observer import DisturbanceObserver, ObserverBounds, observer_bounds
from vt_offboard.flight.start import StartSegment
from vt_offboard.settings.flight import FlightConfig

__all__ = [
    "GROUND_HOLD_S",
    "Anchor",
    "Cycle",
    "DisturbanceObserver",
    "DragEstimator",
    "FlightConfig",
    "FlightLaw",
    "HoverThrustKF",
    "ObserverBounds",
    "StartSegment",
    "elapsed_s",
    "observer_bounds",
]
