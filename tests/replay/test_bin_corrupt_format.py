"""A dataflash log whose FMT record gives a message a length of 0: read, not hung.

(On the previous reader this case hangs pymavlink for minutes: checked by hand.)

pymavlink's DFReader steps through a message by its format's length minus the 3-byte header,
so a length below 3 keeps it at the same offset for ever (copy 151 of the replay fuzz on
pymavlink's test log). The reader must skip that record, read the rest, and say so.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "logs"
LOG = SHARED / "pymavlink__test.BIN"
FMT = b"\xa3\x95\x80"


def _zero_run_through_a_format(data: bytes) -> tuple[bytes, int]:
    """The log with ~8 kB zeroed from the type byte of the FMT record of GYR3 on: that record
    now defines message type 0 with length 0, and the log's own bytes hold an ``A3 95 00``
    header further on (the fuzz's copy 151, made by hand)."""
    i = data.find(FMT)
    while data[i + 5 : i + 9] != b"GYR3":
        i = data.find(FMT, i + 1)
        assert i >= 0, "no FMT record for GYR3 in the test log"
    out = bytearray(data)
    out[i + 3 : i + 3 + 7936] = bytes(7936)
    assert out.find(b"\xa3\x95\x00", i + 3 + 7936) > 0  # the header DFReader will stop at
    return bytes(out), i


@pytest.mark.skipif(not LOG.exists(), reason=f"{LOG} is absent (../shared/logs)")
def test_a_format_of_length_zero_is_skipped_with_a_note_not_a_hang(tmp_path: Path) -> None:
    bad, offset = _zero_run_through_a_format(LOG.read_bytes())
    path = tmp_path / "bad.BIN"
    path.write_bytes(bad)
    # in a subprocess with a deadline: the failure this guards against is a reader that never ends
    code = (
        "import sys; from pathlib import Path; from vt_offboard.replay.readers import read_bin\n"
        f"d = read_bin(Path({str(path)!r}))\n"
        "print('NOTES', d.notes)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"first at offset {offset}" in r.stdout
