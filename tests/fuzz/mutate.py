"""Mutations for the fuzz tests, drawn with numpy from one seeded generator.

Datagrams (:func:`datagrams`): random bytes, valid frames with bits flipped, valid frames with
corrupted fields and a correct CRC (random payload bytes: arbitrary values, NaN among them),
MAVLink 2 frames cut short, NaN/Inf payloads, wrong length fields (with the CRC made to match),
out-of-order sequence numbers, and spoofed HEARTBEATs: other system ids, and the autopilot's
own ids (to be sent from another address). Log files (:func:`log_mutations`): bit flips,
truncations, spliced headers (the file's first bytes pasted elsewhere), zeroed runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

KINDS = (
    "random_bytes",
    "bit_flips",
    "corrupted_fields",
    "truncated_v2",
    "nan_inf_payload",
    "wrong_length",
    "out_of_order_seq",
    "spoofed_heartbeat_other_sysid",
    "spoofed_heartbeat_autopilot_ids",
)
#: what may come from the autopilot's own address and ids in a fuzz test: faulty by
#: construction (a well-formed frame from there is, without signing, the autopilot's word)
SAME_ADDRESS_KINDS = (
    "random_bytes",
    "truncated_v2",
    "nan_inf_payload",
    "non_unit_quaternion",
    "wrong_length",
)
#: the kinds that, from the autopilot's ids, are samples its telemetry must refuse
REFUSED_SAMPLES = ("nan_inf_payload", "non_unit_quaternion")


def _frame(mav: mavlink.MAVLink, msg: object) -> bytes:
    return bytes(msg.pack(mav))  # type: ignore[attr-defined]


def valid_frames(system_id: int = 1, component_id: int = 1) -> list[bytes]:
    """Well-formed frames of what an autopilot sends (the bank the mutations start from)."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    return [
        _frame(mav, mav.heartbeat_encode(2, 12, 157, 6 << 16, 4)),
        _frame(mav, mav.attitude_quaternion_encode(1000, 1, 0, 0, 0, 0.1, 0.2, 0.3)),
        _frame(mav, mav.attitude_encode(1000, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03)),
        _frame(mav, mav.local_position_ned_encode(1000, 1, 2, -3, 0.1, 0.2, 0.3)),
        _frame(
            mav,
            mav.odometry_encode(
                10**6,
                1,
                12,
                1,
                2,
                -3,
                [1, 0, 0, 0],
                0.1,
                0.2,
                0.3,
                0,
                0,
                0,
                [math.nan] * 21,
                [math.nan] * 21,
                0,
                0,
                0,
            ),
        ),
        _frame(mav, mav.highres_imu_encode(10**6, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
        _frame(mav, mav.command_ack_encode(400, 0)),
        _frame(mav, mav.extended_sys_state_encode(0, 2)),
        _frame(mav, mav.statustext_encode(4, b"fuzz")),
    ]


def command_frames(mav: mavlink.MAVLink) -> list[bytes]:
    """Well-formed frames of what a controller sends an autopilot (signed if ``mav`` signs)."""
    return [
        _frame(mav, mav.heartbeat_encode(18, 8, 0, 0, 4)),
        _frame(mav, mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)),
        _frame(mav, mav.command_long_encode(1, 1, 176, 0, 1, 3 << 16 >> 16, 0, 0, 0, 0, 0)),
        _frame(mav, mav.set_mode_encode(1, 1, 3 << 16)),
        _frame(mav, mav.set_attitude_target_encode(1000, 1, 1, 128, [1, 0, 0, 0], 9, 0, 0, 1)),
        _frame(mav, mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 60.0, 9)),
        _frame(mav, mav.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1)),
        _frame(mav, mav.timesync_encode(0, 12345)),
    ]


def _with_crc(head_payload: bytearray, msg_id: int) -> bytes:
    """A MAVLink 2 frame (header + payload, no CRC) with its CRC appended."""
    crc = x25crc(bytes(head_payload[1:]))
    entry = mavlink.mavlink_map.get(msg_id)
    crc.accumulate(bytes([entry.crc_extra if entry is not None else 0]))
    return bytes(head_payload) + crc.crc.to_bytes(2, "little")


def _nan_frames(mav: mavlink.MAVLink, rng: np.random.Generator, t_ms: int) -> bytes:
    bad = float(rng.choice([math.nan, math.inf, -math.inf]))
    k = int(rng.integers(4))
    if k == 0:
        return _frame(mav, mav.attitude_quaternion_encode(t_ms, bad, 0, 0, 0, 0, 0, 0))
    if k == 1:  # the position source the mock (and PX4) send: ODOMETRY, LOCAL_NED, body FRD
        nan21 = [math.nan] * 21
        odo = mav.odometry_encode(
            t_ms * 1000, 1, 12, 0, bad, -1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21, 0, 0, 0
        )
        return _frame(mav, odo)
    if k == 2:
        return _frame(mav, mav.attitude_encode(t_ms, 0, 0, 0, bad, 0, 0))
    return _frame(mav, mav.attitude_quaternion_encode(t_ms, 0, 0, 0, 0, bad, 0, 0))


def datagrams(
    n: int,
    seed: int = 0,
    autopilot: tuple[int, int] = (1, 1),
    t_ms: int = 10**8,
    kinds: tuple[str, ...] = KINDS,
    bank: list[bytes] | None = None,
) -> Iterator[tuple[str, bytes]]:
    """``n`` mutated datagrams, each with its kind (round robin over ``kinds``). Samples carry
    ``t_ms`` and later: ahead of any real flight, so that only their faults refuse them. With
    :data:`SAME_ADDRESS_KINDS`, NaN/Inf and non-unit quaternion samples carry the autopilot's
    ids (every one a sample its telemetry must refuse). ``bank``: the well-formed frames the
    mutations start from (default: an autopilot's, :func:`valid_frames`)."""
    same_address = kinds == SAME_ADDRESS_KINDS
    rng = np.random.default_rng(seed)
    bank = bank or (valid_frames(*autopilot) + valid_frames(77, 1))
    ap_mav = mavlink.MAVLink(None, srcSystem=autopilot[0], srcComponent=autopilot[1])
    others = [mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in (2, 77, 200)]
    rand_lengths = rng.integers(1, 300, size=n)
    for i in range(n):
        kind = kinds[i % len(kinds)]
        base = bytearray(bank[int(rng.integers(len(bank)))])
        if kind == "random_bytes":
            out = rng.bytes(int(rand_lengths[i]))
        elif kind == "bit_flips":
            bits = rng.integers(0, 8 * len(base), size=int(rng.integers(1, 9)))
            for b in bits:
                base[b // 8] ^= 1 << (b % 8)
            out = bytes(base)
        elif kind == "corrupted_fields":
            body = base[:-2]
            plen = body[1]
            body[10 : 10 + plen] = rng.bytes(plen)
            out = _with_crc(body, int.from_bytes(body[7:10], "little"))
        elif kind == "truncated_v2":
            out = bytes(base[: int(rng.integers(1, len(base)))])
        elif kind == "nan_inf_payload":
            mav = ap_mav if same_address or i % 2 == 0 else others[i % 3]
            out = _nan_frames(mav, rng, t_ms + i)
        elif kind == "non_unit_quaternion":
            q = rng.normal(size=4)
            q *= float(rng.choice([0.0, 0.5, 0.98, 1.02, 2.0, 10.0])) / np.linalg.norm(q)
            aq = ap_mav.attitude_quaternion_encode(t_ms + i, *map(float, q), 0, 0, 0)
            out = _frame(ap_mav, aq)
        elif kind == "wrong_length":
            body = base[:-2]
            # from the autopilot's address: only longer than it is (never a shorter frame
            # whose CRC might, once in 65536, match)
            lo = body[1] + 1 if same_address else 0
            body[1] = int(rng.integers(min(lo, 255), 256))
            out = _with_crc(body, int.from_bytes(body[7:10], "little"))
        elif kind == "out_of_order_seq":
            body = base[:-2]
            body[4] = int(rng.integers(0, 256))
            out = _with_crc(body, int.from_bytes(body[7:10], "little"))
        elif kind == "spoofed_heartbeat_other_sysid":
            mav = others[i % 3]
            hb = mav.heartbeat_encode(2, 12, int(rng.integers(256)), 3 << 16, 4)
            out = _frame(mav, hb)
        else:
            hb = ap_mav.heartbeat_encode(2, 12, 1, 3 << 16, 4)  # disarmed, POSCTL
            out = _frame(ap_mav, hb)
        yield kind, out


def log_mutations(data: bytes, n: int, seed: int = 0) -> Iterator[tuple[str, bytes]]:
    """``n`` mutated copies of a log file's bytes, each with its kind."""
    rng = np.random.default_rng(seed)
    arr = np.frombuffer(data, dtype=np.uint8)
    size = len(arr)
    for i in range(n):
        kind = ("bit_flips", "truncation", "spliced_header", "zeroed_run")[i % 4]
        if kind == "bit_flips":
            out = arr.copy()
            pos = rng.integers(0, size, size=int(rng.integers(1, 64)))
            out[pos] ^= (1 << rng.integers(0, 8, size=len(pos))).astype(np.uint8)
            yield kind, out.tobytes()
        elif kind == "truncation":
            yield kind, data[: int(rng.integers(0, size))]
        elif kind == "spliced_header":
            head = data[: int(rng.integers(16, 4096))]
            at = int(rng.integers(0, size))
            yield kind, data[:at] + head + data[at + int(rng.integers(0, 4096)) :]
        else:
            at, run = int(rng.integers(0, size)), int(rng.integers(1, 8192))
            yield kind, data[:at] + bytes(min(run, size - at)) + data[at + run :]
