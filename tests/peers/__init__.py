"""What the tests against real autopilots (``tests/px4``, ``tests/ardupilot``) share, written
on pymavlink and the standard library, never on ``vt_offboard``: a pilot's ground station
(:mod:`tests.peers.gcs`), a simulator process started, waited for and stopped by its pid
(:mod:`tests.peers.sitl`), and a flight's ``.tlog`` read back with the autopilot's clock
(:mod:`tests.peers.tlog`). Each autopilot's package keeps only what is its own (ports, modes,
its ULog or dataflash)."""
