"""Foxglove views of a flight: ``flight.mcap`` beside the log, and the live WebSocket view.

Both are made from the flight log's rows by one set of channels
(:mod:`vt_offboard.viewer.channels`): the MCAP file at the end of the flight from the flight log
(:mod:`vt_offboard.viewer.mcap_file`), the live view from the same rows while flying, through a
bounded queue to a publisher thread (:mod:`vt_offboard.viewer.live`). Writing needs
``foxglove-sdk``, reading our MCAP needs ``mcap``: both are the ``live`` extra.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from vt_offboard.errors import ConfigError

#: what to run when the extra is missing (said in every error about it)
INSTALL_HINT = "pip install 'vt-offboard[live]'"


class MissingExtra(ConfigError):
    """An optional dependency of the ``live`` extra is not installed (exit 2)."""


def require(module: str, what: str) -> ModuleType:
    """``module`` imported, or :class:`MissingExtra` naming ``what`` needs it and the install."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        package = module.split(".", maxsplit=1)[0].replace("foxglove", "foxglove-sdk")
        raise MissingExtra(f"{what} needs {package}: {INSTALL_HINT}") from exc
