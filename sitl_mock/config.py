"""What the mock can be told: :class:`MockConfig` (the network, the vehicle, the clock, the
realism options, lockstep, the link, the health faults) and its checks, made once when the
configuration is. The endpoint (:mod:`sitl_mock.endpoint`) runs what it says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl_mock.environment import NoiseConfig, WindConfig
from sitl_mock.estimator import EstimatorConfig
from sitl_mock.modes import Flavour
from sitl_mock.radio import DEFAULT_FIFO_BYTES
from sitl_mock.rate_loop import RateGains
from sitl_mock.streams import HealthFaults
from sitl_mock.vehicle import VehicleParams

__all__ = ["MockConfig", "NoiseConfig", "WindConfig"]


@dataclass(frozen=True, slots=True)
class MockConfig:
    """Everything the mock can be told. Defaults: PX4 SITL's network and PX4's SIH quadrotor."""

    flavour: Flavour = Flavour.PX4
    bind: tuple[str, int] = ("127.0.0.1", 14580)
    #: Where telemetry goes before anyone talks to us (PX4 SITL: 127.0.0.1:14540); None: nowhere.
    target: tuple[str, int] | None = ("127.0.0.1", 14540)
    system_id: int = 1
    component_id: int = 1
    speedup: float = 1.0
    physics_hz: float = 400.0
    seed: int = 0
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    initial_yaw_deg: float = 0.0
    #: The local position frame's origin is not the take-off point on a real autopilot (PX4 SITL
    #: reports z between −0.1 and −0.7 m on the ground): this offset is added to what is reported.
    local_origin_offset_ned: tuple[float, float, float] = (0.0, 0.0, -0.3)
    wind: WindConfig = field(default_factory=WindConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    #: Telemetry latency (s): what is reported is the state this long ago. 0 by default: PX4
    #: SIH's attitude as stamped (time_boot_ms) lags its ground truth by < 10 ms (measured, the
    #: fidelity flight of tests/px4); its command path adds none measurable either.
    latency_s: float = 0.0
    #: The reported state is an estimate (:mod:`sitl_mock.estimator`); ``EstimatorConfig.off()``
    #: reports the truth.
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    #: The inner loop's gains (None: PX4 v1.16's defaults; ``RateGains.ideal(vehicle)``: stiff).
    rate_gains: RateGains | None = None
    #: Report the true hover thrust as MPC_THR_HOVER (PX4 reports its default 0.5).
    hover_param_exact: bool = False
    truth_log: Path | None = None
    stream_rates_hz: dict[int, float] = field(default_factory=dict)
    #: Lockstep: once a controller streams SET_ATTITUDE_TARGET, simulated time advances only when
    #: it has answered the latest ATTITUDE_QUATERNION (a setpoint stamped with the sample's
    #: ``time_boot_ms``), or after ``lockstep_timeout_s`` of wall time (counted as a miss).
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    #: Free-running: how far (wall seconds) the mock may fall behind its schedule and catch up;
    #: beyond that its clock slows down (the real-time factor drops) instead of skipping ahead.
    max_catch_up_s: float = 0.005
    #: MAVLink 2 signing key (32 bytes; None: no signing), as ArduPilot signs (sitl_mock.link)
    signing_key: bytes | None = field(default=None, repr=False)
    #: Talk over this tty instead of UDP ("pty": make a pty pair and offer its slave), through
    #: a radio paced at ``baud / 10`` bytes per simulated second with a FIFO of
    #: ``radio_fifo_bytes`` each way (:class:`sitl_mock.serial_link.SerialLink`); None: UDP.
    serial: str | None = None
    baud: int = 57600
    radio_fifo_bytes: int = DEFAULT_FIFO_BYTES
    #: The health the streams report (:class:`sitl_mock.streams.HealthFaults`): the battery's
    #: start level (%) and the simulated seconds it takes to fall by 100 % (None: never); the
    #: simulated second from which the estimator reports its position invalid (None: never);
    #: GPS_RAW_INT's fix type (GPS_FIX_TYPE; 3: 3D).
    battery_pct: float = 100.0
    battery_drain_s: float | None = None
    ekf_fail_at_s: float | None = None
    gps_fix_type: int = 3

    @property
    def health(self) -> HealthFaults:
        """The health options as the streams take them."""
        return HealthFaults(
            self.battery_pct, self.battery_drain_s, self.ekf_fail_at_s, self.gps_fix_type
        )

    @classmethod
    def ideal(cls, **overrides: Any) -> MockConfig:
        """Every realism option off: the ideal vehicle (:meth:`VehicleParams.ideal`: no drag, no
        damping), the truth reported (no estimator errors, no latency), the stiff unfiltered inner
        loop of :meth:`RateGains.ideal` and the true hover thrust as MPC_THR_HOVER. For tests that
        check the law's exactness over UDP; ``overrides`` are fields on top."""
        vehicle = overrides.get("vehicle") or VehicleParams.ideal()
        base: dict[str, Any] = {
            "vehicle": vehicle,
            "latency_s": 0.0,
            "estimator": EstimatorConfig.off(),
            "rate_gains": RateGains.ideal(vehicle),
            "hover_param_exact": True,
        }
        return cls(**{**base, **overrides})

    def __post_init__(self) -> None:
        if not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if not (self.physics_hz >= 400 and float(self.physics_hz).is_integer()):
            raise ValueError(f"physics rate must be a whole number ≥ 400 Hz, got {self.physics_hz}")
        if not (self.lockstep_timeout_s > 0 and math.isfinite(self.lockstep_timeout_s)):
            raise ValueError(f"lockstep timeout must be > 0 s, got {self.lockstep_timeout_s}")
        if not (0 <= self.max_catch_up_s <= 1.0):
            raise ValueError(f"max catch-up must be in [0, 1] s, got {self.max_catch_up_s}")
        if self.latency_s < 0:
            raise ValueError("latency must be ≥ 0 s")
        if self.baud <= 0 or self.radio_fifo_bytes < 1:
            raise ValueError(
                f"baud must be > 0 and the radio FIFO ≥ 1 byte, got {self.baud} and "
                f"{self.radio_fifo_bytes}"
            )
        self.health  # noqa: B018 (checks the health options: one ValueError line)
        if self.wind.windy and self.vehicle.linear_drag_n_per_m_s <= 0:
            raise ValueError(
                "wind acts through linear drag: give the vehicle linear_drag_n_per_m_s > 0"
            )
