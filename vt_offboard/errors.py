"""The project's exception hierarchy: one base, each error also a builtin; and
:func:`required`, the check that a step's prerequisite was set up."""

from typing import TypeVar

T = TypeVar("T")


class VtOffboardError(Exception):
    """Base of every error raised on purpose by vt_offboard."""


class ConfigError(VtOffboardError, ValueError):
    """A gain, bound or option violates an assumption of the paper or is out of range."""


class LogDirError(ConfigError):
    """The log directory cannot take the flight (not creatable, not writable, too little
    space): a configuration error (exit 2), raised before anything moves."""


class InvalidStateError(VtOffboardError, ValueError):
    """A state or reference handed to the law is not admissible (non-finite, |n| != 1, ξ ≥ ε)."""


class LinkError(VtOffboardError, OSError):
    """The MAVLink connection cannot be opened or has failed."""


class LinkTimeout(VtOffboardError, TimeoutError):
    """Nothing (or not the expected message) arrived within the timeout."""


class CommandRejected(VtOffboardError, RuntimeError):
    """The autopilot answered a command with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, command: str, result: int, result_name: str, detail: str = "") -> None:
        self.command = command
        self.result = result
        self.result_name = result_name
        super().__init__(
            f"{command} rejected: {result_name} ({result}){': ' + detail if detail else ''}"
        )


class FlightRefused(VtOffboardError, RuntimeError):
    """The bridge will not fly: a precondition (armed, mode, position estimate, …) is not met."""


class FlightAborted(VtOffboardError, RuntimeError):
    """The safety supervisor or the link ended the flight; the vehicle was told to land or hold."""


class UnknownLogFormat(VtOffboardError, ValueError):
    """A log file is not in any format the replay can read."""


class TakenOver(VtOffboardError, RuntimeError):
    """Someone else has the vehicle: it left OFFBOARD/GUIDED not by our command (an RC switch, a
    ground station, the autopilot's own failsafe), was disarmed, or another controller's
    setpoints reached it. The bridge sent nothing after it saw this (exit 7)."""


class StopRequested(VtOffboardError, RuntimeError):
    """A stop request (SIGINT, SIGTERM, SIGHUP) seen by a wait of the bridge (never raised by a
    signal handler: :mod:`vt_offboard.stop` records, the waits raise this)."""


class ForcedExit(VtOffboardError, RuntimeError):
    """Three stop requests within two seconds: the bridge leaves at once, sending nothing more;
    the autopilot's offboard-loss failsafe takes the vehicle (exit 8)."""


class SequenceError(VtOffboardError, RuntimeError):
    """A step ran before the step that sets up what it needs (the session before discovery, the
    law before the setup): a bug of this package, named. Not an ``assert``: that vanishes
    under ``python -O`` and leaves an AttributeError on None in its place."""


def required(value: T | None, what: str) -> T:
    """``value``, or :class:`SequenceError` saying ``what`` is not set up yet."""
    if value is None:
        raise SequenceError(f"{what} is not set up yet")
    return value
