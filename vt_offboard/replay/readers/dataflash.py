"""ArduPilot dataflash logs (``.bin``: ``0xA3 0x95`` headers) through pymavlink's DFReader
(ATT, RATE, XKF1/NKF1, MODE), a corrupt FMT record defused first."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.frames import q_wxyz_from_euler_ned
from vt_offboard.replay.readers.data import FlightData, Topic
from vt_offboard.replay.readers.rows import (
    _DF_ATT_WIDTH,
    _DF_RATE_WIDTH,
    _DF_RATES,
    _DF_RATES_WANTED,
    _EULER,
    _POS,
    _POS_WIDTH,
    _T,
    _VEL,
    Reading,
    _arr,
    _messages,
)

_FMT_HEAD = b"\xa3\x95\x80"  # a dataflash FMT record: header, message type 128


def _bad_format_records(data: bytes) -> list[int]:
    """Offsets of FMT records that give a message a length below its own 3-byte header.

    pymavlink's DFReader steps through a message of that type by ``length − 3`` bytes, so it never
    gets past it: one corrupt byte in a FMT record hung the reader for good (found by the replay
    fuzz, issue 10)."""
    bad, i = [], data.find(_FMT_HEAD)
    while 0 <= i <= len(data) - 5:
        if data[i + 4] < 3:
            bad.append(i)
        i = data.find(_FMT_HEAD, i + 1)
    return bad


def read_bin(path: Path, show: Reading | None = None) -> FlightData:
    """An ArduPilot dataflash log through pymavlink's DFReader (ATT, RATE, XKF1/NKF1, MODE)."""
    from pymavlink.DFReader import DFReader_binary  # noqa: PLC0415

    d = FlightData("bin", path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UnknownLogFormat(f"{path}: cannot read it: {exc.strerror or exc}") from exc
    bad = _bad_format_records(data)
    if bad:
        # a copy with those records' headers broken: DFReader skips them as bad bytes, and the
        # messages they would have described are not read (said in a note)
        patched = bytearray(data)
        for i in bad:
            patched[i] = 0
        with tempfile.NamedTemporaryFile(suffix=".bin", delete=False) as tmp:
            tmp.write(patched)
        d.notes.append(
            f"{len(bad)} corrupt FMT record(s) (message length below 3 bytes, first at offset "
            f"{bad[0]}) skipped: the messages they describe are not read"
        )
        try:
            return _read_bin_file(Path(tmp.name), d, DFReader_binary, show)
        finally:
            os.unlink(tmp.name)
    return _read_bin_file(path, d, DFReader_binary, show)


def _read_bin_file(
    path: Path, d: FlightData, reader: Any, show: Reading | None = None
) -> FlightData:
    try:
        mlog = reader(str(path))
    except Exception as exc:
        raise UnknownLogFormat(f"{d.path}: not a readable dataflash log: {exc}") from exc
    att: list[list[float]] = []
    rate: list[list[float]] = []
    kf: list[list[float]] = []
    modes: list[tuple[float, str]] = []
    kinds = ["ATT", "RATE", "XKF1", "NKF1", "MODE"]
    lacking: set[str] = set()
    for m in _messages(mlog, d, "truncated or corrupt after what was read", show, type=kinds):
        try:
            kind = m.get_type()
            t = getattr(m, "TimeUS", None)
            if t is None:
                continue
            t *= 1e-6
            if kind == "ATT":
                att.append([t, math.radians(m.Roll), math.radians(m.Pitch), math.radians(m.Yaw)])
            elif kind == "RATE":
                rate.append(
                    [
                        t,
                        math.radians(m.R),
                        math.radians(m.P),
                        math.radians(m.Y),
                        math.radians(m.RDes),
                        math.radians(m.PDes),
                        math.radians(m.YDes),
                    ]
                )
            elif kind in ("XKF1", "NKF1") and getattr(m, "C", 0) == 0:
                kf.append([t, m.PN, m.PE, m.PD, m.VN, m.VE, m.VD])
            elif kind == "MODE":
                modes.append((t, str(getattr(m, "Mode", "?"))))
        except (AttributeError, KeyError, TypeError, ValueError):
            # a corrupt FMT definition: the message lacks its fields (issue 10's replay fuzz)
            lacking.add(m.get_type())
    if lacking:
        d.notes.append(f"{', '.join(sorted(lacking))} messages without their fields: skipped")

    if path.stat().st_size % 4096 == 0 and not d.notes:
        d.notes.append("the file ends on a block boundary: it may be truncated")
    if att:
        a = _arr(att, _DF_ATT_WIDTH)
        d.attitude = Topic(
            a[:, _T], {"q_wxyz": np.array([q_wxyz_from_euler_ned(*r) for r in a[:, _EULER]])}
        )
    if rate:
        r = _arr(rate, _DF_RATE_WIDTH)
        d.rates = Topic(r[:, _T], {"rates_frd": r[:, _DF_RATES]})
        wanted = r[:, _DF_RATES_WANTED]
        d.command = Topic(r[:, _T], {"rates_frd": wanted, "thrust": np.full(len(r), np.nan)})
    else:
        d.notes.append("no RATE messages: body rates unknown")
    if kf:
        k = _arr(kf, _POS_WIDTH)
        d.position = Topic(k[:, _T], {"position_ned": k[:, _POS], "velocity_ned": k[:, _VEL]})
    d.modes = modes
    return d
