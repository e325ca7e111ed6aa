"""The inner loop, shaped like PX4 v1.16's multicopter rate controller and control allocator.

Rate controller (PX4 ``src/lib/rate_control/rate_control.cpp``, ``mc_rate_control``): per axis,
on normalised torque (−1..1),

    torque = K (P e + I ∫ − D α_meas) + FF Ω_sp,      e = Ω_sp − Ω_meas

with the derivative on the *measured* angular acceleration (not on the error), the integrator
frozen while landed, reduced at large errors by ``i_factor = max(0, 1 − (e / 400°/s)²)``, clamped
to ``±INT_LIM`` and stopped in the direction the allocator reports saturated (the sign of the
unallocated torque). The measured rate is the gyro low-passed at ``IMU_GYRO_CUTOFF`` and the
angular acceleration its derivative low-passed at ``IMU_DGYRO_CUTOFF`` (first-order filters here;
PX4 uses second-order ones).

Allocator (PX4 ``ControlAllocationSequentialDesaturation``, ``MC_AIRMODE`` 0, the SIH airframe's
``CA_ROTOR*`` square quad-X): the pseudo-inverse mix normalised as PX4 normalises it (roll and
pitch columns ±1/√2, yaw ±1, collective 1 per rotor), then "airmode disabled": mix roll, pitch
and collective; desaturate by lowering the collective only; then by scaling roll, then pitch;
add yaw and desaturate it against a 15 % raised upper bound; lower the collective again; clip to
[0, 1]. The motor command is the normalised rotor thrust command (``THR_MDL_FAC`` 0: linear).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Any

from sitl_mock._jit import buffer, kernel
from sitl_mock.vehicle import VehicleParams

Vec3 = tuple[float, float, float]

_A = 1.0 / math.sqrt(2.0)
#: PX4's normalised mix for the SIH quad-X (rotors 1 front-right CCW, 2 rear-left CCW,
#: 3 front-left CW, 4 rear-right CW): rotor command per unit roll, pitch, yaw torque and per
#: unit collective thrust.
MIX_ROLL = (-_A, _A, _A, -_A)
MIX_PITCH = (_A, -_A, _A, -_A)
MIX_YAW = (1.0, 1.0, -1.0, -1.0)
_MIX_THRUST_Z = (-1.0, -1.0, -1.0, -1.0)  # PX4 mixes thrust along body z (negative up)
_I_FACTOR_RATE = math.radians(400.0)

# The buffers of :func:`rate_step`, where each part starts (module constants: numba compiles
# them in as literals). The state ``st``, per axis (roll, pitch, yaw) where three:
ST_RATE = 0  # the low-passed gyro (rad/s)
ST_GYRO_PREV = 3  # the previous gyro sample (rad/s), for the D term's derivative
ST_DRATE = 6  # the low-passed angular acceleration (rad/s²)
ST_INTEGRAL = 9  # the integrators (normalised torque)
ST_UNALLOCATED = 12  # the torque the allocator could not give (its saturation)
ST_YAW_TORQUE = 15  # the low-passed yaw torque (MC_YAW_TQ_CUTOFF)
ST_UNSTARTED = 16  # 1 while the filters have had no sample yet
N_ST = 17
# the gains ``g`` (per axis where three; PX4's MC_*RATE_K, _P, _I, _D, _FF, _INT_LIM):
G_K = 0
G_P = 3
G_I = 6
G_D = 9
G_FF = 12
G_I_LIMIT = 15
G_ALPHA_GYRO = 18  # the filter coefficients (per step: 1 − exp(−2π f dt))
G_ALPHA_DRATE = 19
G_ALPHA_YAW_TORQUE = 20
G_RATE_LIMIT = 21  # the rate setpoint's limit (rad/s)
# what it writes to ``out``: the motor commands (4), then the torque setpoint (3)
OUT_MOTORS = 0
OUT_TORQUE = 4
N_OUT = 7


@dataclass(frozen=True, slots=True)
class RateGains:
    """PX4's ``mc_rate_control`` parameters per axis roll, pitch, yaw (v1.16 defaults).

    Units: normalised torque (−1..1) per rad/s (``p``), per rad (``i``), per rad/s² (``d``);
    ``k`` multiplies P, I and D (PX4's ``MC_*RATE_K``).
    """

    p: Vec3 = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    i: Vec3 = (0.2, 0.2, 0.1)  # MC_*RATE_I
    d: Vec3 = (0.003, 0.003, 0.0)  # MC_*RATE_D
    k: Vec3 = (1.0, 1.0, 1.0)  # MC_*RATE_K
    ff: Vec3 = (0.0, 0.0, 0.0)  # MC_*RATE_FF
    i_limit: Vec3 = (0.3, 0.3, 0.3)  # MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
    #: Low-pass cut-offs (Hz) of the gyro and of its derivative; 0 turns a filter off.
    gyro_cutoff_hz: float = 40.0  # IMU_GYRO_CUTOFF
    dgyro_cutoff_hz: float = 30.0  # IMU_DGYRO_CUTOFF
    #: One-pole low-pass on the yaw torque output (Hz), MC_YAW_TQ_CUTOFF; 0: off.
    yaw_torque_cutoff_hz: float = 2.0
    #: Delay from a rate/thrust setpoint to the controller (s): PX4's MAVLink → uORB → rate
    #: controller → allocator → simulator hops, measured against PX4 SIH (tests/px4).
    setpoint_delay_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("p", "i", "d", "k", "ff", "i_limit"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ValueError(f"rate gain {name} must be three finite values ≥ 0, got {v!r}")
        if not (self.gyro_cutoff_hz >= 0 and self.dgyro_cutoff_hz >= 0):
            raise ValueError("filter cut-offs must be ≥ 0 Hz")
        if not (self.yaw_torque_cutoff_hz >= 0 and self.setpoint_delay_s >= 0):
            raise ValueError("the yaw torque cut-off and the setpoint delay must be ≥ 0")

    @classmethod
    def ideal(cls, vehicle: VehicleParams | None = None) -> RateGains:
        """A stiff, unfiltered loop (the mock's former inner loop: 18/s roll/pitch and 6/s yaw
        of angular acceleration per rad/s of error), in PX4's units for ``vehicle``."""
        v = vehicle or VehicleParams()
        t_max = v.max_thrust_per_rotor_n
        ix, iy, iz = v.inertia_kg_m2
        # angular acceleration (rad/s²) per unit normalised torque through the mix above
        acc = (
            4 * _A * v.roll_arm_m * t_max / ix,
            4 * _A * v.pitch_arm_m * t_max / iy,
            4 * v.max_torque_per_rotor_nm / iz,
        )
        kp, ki, kd, lim = (18.0, 18.0, 6.0), (2.0, 2.0, 0.5), (0.25, 0.25, 0.0), 8.0
        return cls(
            p=_per(kp, acc),
            i=_per(ki, acc),
            d=_per(kd, acc),
            i_limit=_per((lim, lim, lim), acc),
            gyro_cutoff_hz=0.0,
            dgyro_cutoff_hz=0.0,
            yaw_torque_cutoff_hz=0.0,
            setpoint_delay_s=0.0,
        )


def _per(num: Vec3, den: Vec3) -> Vec3:
    return (num[0] / den[0], num[1] / den[1], num[2] / den[2])


@dataclass(frozen=True, slots=True)
class Allocation:
    """Motor commands (0..1) and the torque the allocator could not deliver (normalised)."""

    motors: tuple[float, float, float, float]
    unallocated_torque: Vec3


@kernel
def _clip01(x: float) -> float:
    """``min(1, max(0, x))``, written as comparisons (the same result, NaN → 0 included)."""
    m = x if x > 0.0 else 0.0
    return m if m < 1.0 else 1.0


@kernel
def _clip_sym(x: float, lim: float) -> float:
    """``max(−lim, min(lim, x))``, written as comparisons (the same result, NaN → lim)."""
    m = x if x < lim else lim
    return m if m > -lim else -lim


@kernel
def _gain_terms(v: float, x: float, hi: float, k_min: float, k_max: float) -> tuple[float, float]:
    """One rotor's share of the desaturation gain: (k_min, k_max) updated."""
    if -1e-7 < v < 1e-7:
        return k_min, k_max
    # (comparisons, not min()/max(): the same result without a builtin call each)
    if x < 0.0:
        k = -x / v
        k_min = k if k < k_min else k_min
        k_max = k if k > k_max else k_max
    if x > hi:
        k = (hi - x) / v
        k_min = k if k < k_min else k_min
        k_max = k if k > k_max else k_max
    return k_min, k_max


@kernel
def _desaturation_gain(
    vec: tuple[float, float, float, float], u: tuple[float, float, float, float], hi: float
) -> float:
    k_min, k_max = _gain_terms(vec[0], u[0], hi, 0.0, 0.0)
    k_min, k_max = _gain_terms(vec[1], u[1], hi, k_min, k_max)
    k_min, k_max = _gain_terms(vec[2], u[2], hi, k_min, k_max)
    k_min, k_max = _gain_terms(vec[3], u[3], hi, k_min, k_max)
    return k_min + k_max


@kernel
def _desaturate(
    u: tuple[float, float, float, float],
    vec: tuple[float, float, float, float],
    increase_only: bool,
    hi: float,
) -> tuple[float, float, float, float]:
    gain = _desaturation_gain(vec, u, hi)
    if gain == 0.0:  # nothing saturated (the usual case): u stays as it is
        return u
    if increase_only and gain < 0.0:
        return u
    u = (u[0] + gain * vec[0], u[1] + gain * vec[1], u[2] + gain * vec[2], u[3] + gain * vec[3])
    gain = 0.5 * _desaturation_gain(vec, u, hi)
    return (u[0] + gain * vec[0], u[1] + gain * vec[1], u[2] + gain * vec[2], u[3] + gain * vec[3])


@kernel
def allocate_kernel(thrust_norm: float, roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """:func:`allocate` as a flat tuple: the four motor commands, then the unallocated roll,
    pitch and yaw torque."""
    t = thrust_norm if thrust_norm < 1.0 else 1.0  # min(1, ·), then max(0, ·), as before
    thrust_z = -(t if t > 0.0 else 0.0)
    r0, r1, r2, r3 = MIX_ROLL
    p0, p1, p2, p3 = MIX_PITCH
    y0, y1, y2, y3 = MIX_YAW
    z0, z1, z2, z3 = _MIX_THRUST_Z
    u = (
        r0 * roll + p0 * pitch + z0 * thrust_z,
        r1 * roll + p1 * pitch + z1 * thrust_z,
        r2 * roll + p2 * pitch + z2 * thrust_z,
        r3 * roll + p3 * pitch + z3 * thrust_z,
    )
    u = _desaturate(u, _MIX_THRUST_Z, True, 1.0)  # only ever lower the collective
    u = _desaturate(u, MIX_ROLL, False, 1.0)
    u = _desaturate(u, MIX_PITCH, False, 1.0)
    u = (u[0] + y0 * yaw, u[1] + y1 * yaw, u[2] + y2 * yaw, u[3] + y3 * yaw)
    u = _desaturate(u, MIX_YAW, False, 1.15)  # some yaw authority at full thrust
    u = _desaturate(u, _MIX_THRUST_Z, True, 1.0)
    m0, m1, m2, m3 = _clip01(u[0]), _clip01(u[1]), _clip01(u[2]), _clip01(u[3])
    achieved_roll = (0.0 + r0 * m0 + r1 * m1 + r2 * m2 + r3 * m3) / 2.0
    achieved_pitch = (0.0 + p0 * m0 + p1 * m1 + p2 * m2 + p3 * m3) / 2.0
    achieved_yaw = (0.0 + y0 * m0 + y1 * m1 + y2 * m2 + y3 * m3) / 4.0
    return (
        m0, m1, m2, m3, roll - achieved_roll, pitch - achieved_pitch, yaw - achieved_yaw,
    )  # fmt: skip


def allocate(thrust_norm: float, torque_norm: Vec3) -> Allocation:
    """PX4's sequential desaturation with air-mode off: collective thrust (0..1, along −z body)
    and normalised torques in, motor commands out (see the module docstring)."""
    roll, pitch, yaw = torque_norm
    m0, m1, m2, m3, ur, up, uy = allocate_kernel(
        float(thrust_norm), float(roll), float(pitch), float(yaw)
    )
    return Allocation((m0, m1, m2, m3), (ur, up, uy))


@kernel
def rate_step(
    dt_s: float,
    sp0: float,
    sp1: float,
    sp2: float,
    thrust_norm: float,
    w0: float,
    w1: float,
    w2: float,
    integrate: bool,
    st: Any,
    g: Any,
    out: Any,
) -> tuple[float, float, float, float]:
    """One step of PX4's rate PID and the allocator (the module docstring) on the state buffer
    ``st`` (``ST_*`` above: the filtered rates, the previous gyro sample, the filtered angular
    acceleration, the integrators, the unallocated torque, the filtered yaw torque, whether the
    filters have started) with the gains ``g`` (``G_*``). Returns the motor commands; writes
    them and the torque setpoint to ``out`` (``OUT_*``)."""
    lim = g[G_RATE_LIMIT]
    sp = (_clip_sym(sp0, lim), _clip_sym(sp1, lim), _clip_sym(sp2, lim))
    w = (w0, w1, w2)
    if st[ST_UNSTARTED] != 0.0:  # the filters start at this sample
        st[ST_RATE], st[ST_RATE + 1], st[ST_RATE + 2] = w0, w1, w2
        st[ST_GYRO_PREV], st[ST_GYRO_PREV + 1], st[ST_GYRO_PREV + 2] = w0, w1, w2
        st[ST_UNSTARTED] = 0.0
    a_g, a_d, a_y = g[G_ALPHA_GYRO], g[G_ALPHA_DRATE], g[G_ALPHA_YAW_TORQUE]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for i in range(3):
        wi = w[i]
        j_rate, j_drate, j_int = ST_RATE + i, ST_DRATE + i, ST_INTEGRAL + i
        rf = st[j_rate] + a_g * (wi - st[j_rate])
        st[j_rate] = rf
        af = st[j_drate] + a_d * ((wi - st[ST_GYRO_PREV + i]) / dt_s - st[j_drate])
        st[j_drate] = af
        e = sp[i] - rf
        gk = g[G_K + i]
        # PX4's gains are K·P, K·I, K·D; the integral state already carries K·I
        torque = gk * g[G_P + i] * e + st[j_int] - gk * g[G_D + i] * af + g[G_FF + i] * sp[i]
        if integrate:
            ei = e
            unalloc = st[ST_UNALLOCATED + i]
            if unalloc > 1e-7:  # saturated positive: no further positive
                ei = 0.0 if ei > 0.0 else ei  # min(ei, 0)
            elif unalloc < -1e-7:
                ei = 0.0 if ei < 0.0 else ei  # max(ei, 0)
            f = 1.0 - (ei / _I_FACTOR_RATE) ** 2
            i_factor = f if f > 0.0 else 0.0  # max(0, f)
            integ = st[j_int] + i_factor * gk * g[G_I + i] * ei * dt_s
            st[j_int] = _clip_sym(integ, g[G_I_LIMIT + i])
        if i == 0:
            t0 = torque
        elif i == 1:
            t1 = torque
        else:
            t2 = torque
    st[ST_GYRO_PREV], st[ST_GYRO_PREV + 1], st[ST_GYRO_PREV + 2] = w0, w1, w2
    # MC_YAW_TQ_CUTOFF: the yaw torque is low-passed after the PID (rotor inertia noise)
    yaw_f = st[ST_YAW_TORQUE] + a_y * (t2 - st[ST_YAW_TORQUE])
    st[ST_YAW_TORQUE] = yaw_f
    m0, m1, m2, m3, ur, up, uy = allocate_kernel(thrust_norm, t0, t1, yaw_f)
    st[ST_UNALLOCATED], st[ST_UNALLOCATED + 1], st[ST_UNALLOCATED + 2] = ur, up, uy
    out[OUT_MOTORS], out[OUT_MOTORS + 1], out[OUT_MOTORS + 2], out[OUT_MOTORS + 3] = m0, m1, m2, m3
    out[OUT_TORQUE], out[OUT_TORQUE + 1], out[OUT_TORQUE + 2] = t0, t1, yaw_f
    return m0, m1, m2, m3


@dataclass
class RateController:
    """PX4's body-rate PID + allocator. ``update`` returns the four motor commands (0..1)."""

    params: VehicleParams
    gains: RateGains = field(default_factory=RateGains)
    _sp_queue: collections.deque[tuple[float, Vec3, float]] = field(
        default_factory=collections.deque
    )
    _t_s: float = 0.0
    _alphas_dt: float = math.nan
    _st: Any = field(init=False)
    _g: Any = field(init=False)
    _out: Any = field(init=False)

    def __post_init__(self) -> None:
        self._st = buffer([0.0] * N_ST)
        self._out = buffer([0.0] * N_OUT)
        self.reset()

    @property
    def torque_sp(self) -> Vec3:
        """The last torque setpoint (normalised), for logs and tests."""
        o = self._out
        return (float(o[OUT_TORQUE]), float(o[OUT_TORQUE + 1]), float(o[OUT_TORQUE + 2]))

    def reset(self) -> None:
        """Clear the integrators and filters (PX4 resets the integrators while landed)."""
        st = self._st
        for i in range(N_ST):
            st[i] = 0.0
        st[ST_UNSTARTED] = 1.0

    @staticmethod
    def _alpha(cutoff_hz: float, dt_s: float) -> float:
        if cutoff_hz <= 0:
            return 1.0
        return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)

    def _delayed(self, dt_s: float, sp: Vec3, thrust: float) -> tuple[Vec3, float]:
        """The setpoint ``setpoint_delay_s`` ago (the first one until then)."""
        self._t_s += dt_s
        q = self._sp_queue
        q.append((self._t_s, sp, thrust))
        delay = self.gains.setpoint_delay_s
        while len(q) > 1 and q[1][0] <= self._t_s - delay + 1e-9:
            q.popleft()
        return q[0][1], q[0][2]

    def update(
        self,
        dt_s: float,
        rates_sp_frd: tuple[float, float, float],
        thrust_norm: float,
        rates_frd: tuple[float, float, float],
        integrate: bool = True,
    ) -> tuple[float, float, float, float]:
        """One control step: rate setpoint (FRD, rad/s), collective thrust (0..1) and the gyro
        (FRD, rad/s) in; the motor commands out (:func:`rate_step`)."""
        if self._alphas_dt != dt_s:  # the gains and filter coefficients, once per step size
            self._alphas_dt = dt_s
            g = self.gains
            self._g = buffer(
                (
                    *g.k, *g.p, *g.i, *g.d, *g.ff, *g.i_limit,
                    self._alpha(g.gyro_cutoff_hz, dt_s),
                    self._alpha(g.dgyro_cutoff_hz, dt_s),
                    self._alpha(g.yaw_torque_cutoff_hz, dt_s),
                    self.params.max_rate_rad_s,
                )
            )  # fmt: skip
        sp0, sp1, sp2 = rates_sp_frd
        if self.gains.setpoint_delay_s > 0:
            lim = self.params.max_rate_rad_s
            sp_in = (_clip_sym(sp0, lim), _clip_sym(sp1, lim), _clip_sym(sp2, lim))
            (sp0, sp1, sp2), thrust_norm = self._delayed(dt_s, sp_in, thrust_norm)
        w0, w1, w2 = rates_frd
        return rate_step(
            dt_s, float(sp0), float(sp1), float(sp2), float(thrust_norm),
            float(w0), float(w1), float(w2), bool(integrate), self._st, self._g, self._out,
        )  # fmt: skip
