"""Benchmark of the bridge's MAVLink 2 codec against pymavlink's: prints figures (not a test).

Per frame, in this one run: decoding a datagram (``codec.decode_datagram`` against pymavlink's
parser as the link used it, ``parse_datagram``), encoding (``codec.encode`` against
``msg.pack``), and a whole :meth:`Link.recv` / :meth:`Link.send` without sockets (the fast
link against ``fast_codec=False``). Each figure is the best of several interleaved rounds, so
a busy machine slows both sides alike; the ratio is the figure to read.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.codec import decode_datagram, encode
from vt_offboard.mavlink.link import Address, Link, UdpIn, parse_datagram

ROUNDS = 7
KEY = bytes(range(1, 33))


def _pair_us(fast: Callable[[], Any], ref: Callable[[], Any], n: int) -> tuple[float, float]:
    """The best of :data:`ROUNDS` rounds of ``n`` calls, µs per call, of ``fast`` and of
    ``ref``, their rounds interleaved (a load that comes and goes slows both alike)."""
    best = [float("inf"), float("inf")]
    for _ in range(ROUNDS):
        for k, fn in enumerate((fast, ref)):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / n)
    return best[0] * 1e6, best[1] * 1e6


def _frames(mav: Any) -> dict[str, bytes]:
    """The frames of a bridge cycle (what the mock and PX4 stream), packed by pymavlink."""
    q = [0.9, 0.1, -0.2, 0.3]
    msgs = {
        "ATTITUDE_QUATERNION": mav.attitude_quaternion_encode(
            1234, *q, 0.1, 0.2, 0.3, [1.0, 0, 0, 0]
        ),
        "LOCAL_POSITION_NED": mav.local_position_ned_encode(1234, 1.5, -2.0, -3.0, 0.1, 0.2, 0.3),
        "ODOMETRY": mav.odometry_encode(
            1234_000,
            1,
            8,
            1.5,
            -2.0,
            -3.0,
            q,
            0.1,
            0.2,
            0.3,
            0.01,
            0.02,
            0.03,
            [float("nan")] + [0.0] * 20,
            [float("nan")] + [0.0] * 20,
            0,
            0,
            90,
        ),
        "HEARTBEAT": mav.heartbeat_encode(2, 12, 157, 393216, 4),
        "STATUSTEXT": mav.statustext_encode(6, b"Takeoff detected"),
    }
    return {k: bytes(m.pack(mav)) for k, m in msgs.items()}


class _Queue(UdpIn):
    """A UDP transport without a socket: the same datagrams at every receive."""

    def __init__(self, datagrams: list[bytes]) -> None:
        self.peer: Address | None = ("127.0.0.1", 14580)
        self.pinned: Address | None = None
        self.batch = [(d, ("127.0.0.1", 14580)) for d in datagrams]

    def send(self, data: bytes) -> None:
        pass

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, Address]]:  # noqa: ARG002
        return self.batch

    def close(self) -> None:
        pass


def main() -> None:
    for signed in (False, True):
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        if signed:
            mav.signing.secret_key = KEY
            mav.signing.sign_outgoing = True
        frames = _frames(mav)
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        print(f"decode one datagram of one frame{' (signed)' if signed else ''}:")
        for name, f in frames.items():
            fast, ref = _pair_us(
                lambda f=f: decode_datagram(f), lambda f=f, p=parser: parse_datagram(p, f), 3000
            )
            row = f"{name:20s} {len(f):3d} B  fast {fast:6.2f} µs  pymavlink {ref:6.2f} µs"
            print(f"  {row}  ×{ref / fast:.1f}")

        print(f"encode SET_ATTITUDE_TARGET{' (signed)' if signed else ''}:")
        msg = mav.set_attitude_target_encode(1234, 1, 1, 7, [0.9, 0.1, -0.2, 0.3], 0, 0, 0, 0.6)
        fast, ref = _pair_us(
            lambda m=msg, v=mav: encode(m, v), lambda m=msg, v=mav: m.pack(v), 5000
        )
        print(f"  fast {fast:6.2f} µs  pymavlink pack {ref:6.2f} µs  ×{ref / fast:.1f}")

        if not signed:  # the link's figures once: its verifier costs the same on both paths
            _link_figures(
                [frames["ATTITUDE_QUATERNION"], frames["LOCAL_POSITION_NED"], frames["ODOMETRY"]],
                msg,
            )


def _link_figures(cycle: list[bytes], msg: Any) -> None:
    """``Link.recv`` of the datagrams of a cycle and ``Link.send`` of ``msg``, without sockets:
    the fast link against ``fast_codec=False``."""
    fast_link, ref_link = (Link(_Queue(cycle), fast_codec=fast) for fast in (True, False))
    recv = _pair_us(lambda: fast_link.recv(0.0), lambda: ref_link.recv(0.0), 2000)
    send = _pair_us(lambda: fast_link.send(msg), lambda: ref_link.send(msg), 3000)
    fast_us, ref_us = (t / len(cycle) for t in recv)
    print(
        f"Link.recv per datagram (no socket): fast {fast_us:6.2f} µs  pymavlink "
        f"{ref_us:6.2f} µs  ×{ref_us / fast_us:.1f}"
    )
    print(
        f"Link.send (no socket):              fast {send[0]:6.2f} µs  pymavlink "
        f"{send[1]:6.2f} µs  ×{send[1] / send[0]:.1f}"
    )


if __name__ == "__main__":
    parser(__doc__).parse_args()
    main()
