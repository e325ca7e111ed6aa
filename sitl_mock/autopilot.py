"""The mock autopilot's logic: modes, arming, offboard rules, failsafes, ACK results.

Pure of sockets and clocks: time is the simulated time handed to :meth:`Autopilot.step`; what it
has to say goes to an outbox of STATUSTEXT lines that the endpoint sends. PX4 flavour rules follow
PX4 v1.16 as measured on its SITL (see the module's tests); the ArduPilot flavour follows
ArduCopter's GUIDED mode.
"""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from sitl_mock.dynamics import BodyState, Quadrotor
from sitl_mock.flight_control import PositionController, attitude_rates, heading, q_from_thrust_dir
from sitl_mock.modes import (
    ACCEPTED,
    AP_LAND,
    AP_MODES,
    AP_STABILIZE,
    GUID_OPTION_THRUST_AS_THRUST,
    POSCTL_FAILSAFE_DESCEND,
    PX4_MAIN_AUTO,
    PX4_MODES,
    PX4_SUB_LAND,
    PX4_SUB_LOITER,
    PX4_SUB_TAKEOFF,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_WARNING,
    TEMPORARILY_REJECTED,
    TYPE_MASK_ATTITUDE_IGNORE,
    TYPE_MASK_PITCH_RATE_IGNORE,
    TYPE_MASK_ROLL_RATE_IGNORE,
    TYPE_MASK_THRUST_IGNORE,
    TYPE_MASK_YAW_RATE_IGNORE,
    UNSUPPORTED,
    Behaviour,
    Flavour,
    Mode,
)
from sitl_mock.params import ARDUPILOT_PARAMS, PX4_PARAMS, ParamStore
from sitl_mock.rate_loop import RateController, RateGains
from sitl_mock.vehicle import VehicleParams

log = logging.getLogger("sitl_mock")


@dataclass(slots=True)
class AttitudeSetpoint:
    """The last accepted SET_ATTITUDE_TARGET, FRD/NED, at simulated time ``t_s``."""

    t_s: float
    type_mask: int
    q_wxyz: tuple[float, float, float, float]
    rates_frd: tuple[float, float, float]
    thrust: float


@dataclass
class Autopilot:
    """Modes, arming, offboard, failsafes and the flying of each mode around a Quadrotor."""

    vehicle: VehicleParams
    flavour: Flavour = Flavour.PX4
    initial_yaw_rad: float = 0.0
    #: The inner loop's gains (None: PX4 v1.16's defaults).
    rate_gains: RateGains | None = None
    #: Report the vehicle's true hover thrust as MPC_THR_HOVER (PX4 reports its default 0.5
    #: whatever the vehicle: SIH's true hover is 0.4905). ArduPilot's MOT_THST_HOVER is learnt
    #: in flight (MOT_HOVER_LEARN), so that flavour always reports the true value.
    hover_param_exact: bool = False
    #: The state the autopilot's own controllers fly on, from the truth (PX4 flies its modes on
    #: EKF2's estimate; the endpoint hands in its estimator model). None: the truth. The rate
    #: loop always runs on the gyro (the truth's body rates).
    estimate: Callable[[BodyState], BodyState] | None = None
    t_s: float = 0.0
    armed: bool = False
    outbox: list[tuple[int, str]] = field(default_factory=list)
    mode_changed: bool = False
    #: Simulated time of the last mode change and of the last arming change (for tests and logs).
    mode_since_s: float = 0.0
    armed_since_s: float = 0.0
    body: Quadrotor = field(init=False)
    params: ParamStore = field(init=False)
    mode: Mode = field(init=False)
    setpoint: AttitudeSetpoint | None = None
    _sp_times: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=64)
    )
    _rates: RateController = field(init=False)
    _pos: PositionController = field(init=False)
    _hold_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _hold_yaw: float = 0.0
    _armed_at: float = 0.0
    _took_off: bool = False
    _landed_since: float | None = None
    _thrust_cmd: float = 0.0
    _hover_thrust: float = field(init=False, default=0.0)
    _failsafe: bool = False
    _guided_timed_out: bool = False
    last_rates_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_q_sp: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        self.body = Quadrotor(self.vehicle, yaw_rad=self.initial_yaw_rad)
        self.params = ParamStore(PX4_PARAMS if self.flavour is Flavour.PX4 else ARDUPILOT_PARAMS)
        hover = self.vehicle.hover_thrust
        self._hover_thrust = hover  # the vehicle is frozen: its hover thrust, once
        if self.flavour is Flavour.ARDUPILOT:
            self.params.values["MOT_THST_HOVER"] = hover
        elif self.hover_param_exact:
            self.params.values["MPC_THR_HOVER"] = hover
        self._rates = RateController(self.vehicle, self.rate_gains or RateGains())
        self._pos = PositionController(hover_thrust=hover)
        self.mode = self._initial_mode()
        self._hold_yaw = self.initial_yaw_rad

    def _initial_mode(self) -> Mode:
        if self.flavour is Flavour.PX4:
            return PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LOITER)]  # PX4 SITL boots in Hold without RC
        return AP_MODES[AP_STABILIZE]

    # -- what the endpoint asks -----------------------------------------------------------------
    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (and log it)."""
        log.info("mock: %s", text)
        self.outbox.append((severity, text[:50]))

    @property
    def state(self) -> BodyState:
        """Ground truth."""
        return self.body.state()

    @property
    def landed(self) -> bool:
        """On the ground (MAV_LANDED_STATE_ON_GROUND)."""
        return self.body.on_ground

    @property
    def position_valid(self) -> bool:
        """Whether the (simulated) estimator has a position estimate yet."""
        return self.t_s >= self.params["MOCK_EKF_INIT_S"]

    @property
    def in_failsafe(self) -> bool:
        """A failsafe is active (reported as MAV_STATE_CRITICAL)."""
        return self._failsafe

    @property
    def thrust_cmd(self) -> float:
        """The normalised thrust the mock commands now (its own loops' or the setpoint's; 0
        disarmed): what PX4's ATTITUDE_TARGET reports outside rates-only offboard."""
        return self._thrust_cmd

    def position_target(self) -> tuple[tuple[float, float, float], float] | None:
        """The position setpoint the mock's own position loop flies (NED, m; NaN: that axis not
        position-controlled) and its yaw (rad), as PX4's ``vehicle_local_position_setpoint``;
        None when no position loop runs (disarmed, or offboard on attitude setpoints)."""
        if not self.armed:
            return None
        b = self.mode.behaviour
        hx, hy, _ = self._hold_pos
        if b is Behaviour.OFFBOARD:
            return None
        if b is Behaviour.LAND:
            return (hx, hy, math.nan), self._hold_yaw
        if b is Behaviour.TAKEOFF:
            return (hx, hy, -self.params.values["MIS_TAKEOFF_ALT"]), self._hold_yaw
        return self._hold_pos, self._hold_yaw

    def offboard_signal_ok(self) -> bool:
        """PX4's rule: setpoints at ≥ 2 Hz over the last second, the last within the timeout."""
        recent = [t for t in self._sp_times if self.t_s - t <= 1.0]
        if len(recent) < 2:
            return False
        return self.t_s - recent[-1] <= self.params["COM_OF_LOSS_T"]

    # -- commands -------------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool = False) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM; returns a MAV_RESULT and says why on refusal."""
        if not arm:
            if not self.armed:
                return ACCEPTED
            if not self.landed and not force:
                self.say(SEV_CRITICAL, "Disarming denied: not landed")
                return TEMPORARILY_REJECTED
            self._disarm("Disarmed by command")
            return ACCEPTED
        if self.armed:
            return ACCEPTED
        reason = self._prearm_failure()
        if reason:
            self.say(SEV_CRITICAL, f"Arming denied: {reason}")
            return TEMPORARILY_REJECTED
        self.armed = True
        self.armed_since_s = self.t_s
        self._armed_at = self.t_s
        self._took_off = False
        self._failsafe = False
        self._guided_timed_out = False
        self._rates.reset()
        self._pos.reset()
        self._capture_hold()
        self.mode_changed = True
        self.say(SEV_INFO, "Armed by external command")
        return ACCEPTED

    def _prearm_failure(self) -> str | None:
        if self.params["MOCK_PREARM_FAIL"] >= 1:
            return "pre-arm check failed (MOCK_PREARM_FAIL)"
        if not self.position_valid:
            return "estimator not ready, no position"
        if self.mode.behaviour is Behaviour.LAND:
            return f"not in an armable mode ({self.mode.name})"
        if (
            self.flavour is Flavour.PX4
            and self.mode.behaviour is Behaviour.OFFBOARD
            and not self.offboard_signal_ok()
        ):
            return "offboard signal not available"
        return None

    def set_mode_px4(self, base_mode: float, main: float, sub: float) -> int:
        """MAV_CMD_DO_SET_MODE in PX4's form: param1 has the custom flag, param2/3 main/sub."""
        if not math.isfinite(base_mode) or not (int(base_mode) & 1):
            self.say(SEV_WARNING, "Mode change rejected: custom mode flag not set")
            return UNSUPPORTED
        main_i = int(main) if math.isfinite(main) else -1
        sub_i = int(sub) if math.isfinite(sub) else 0
        if main_i != PX4_MAIN_AUTO:
            sub_i = 0
        mode = PX4_MODES.get((main_i, sub_i))
        if mode is None:
            self.say(SEV_CRITICAL, f"Mode change rejected: mode {main_i}.{sub_i} unsupported")
            return TEMPORARILY_REJECTED
        return self._switch(mode)

    def set_mode_ardupilot(self, custom_mode: float) -> int:
        """ArduPilot: DO_SET_MODE param2 (or SET_MODE) is the mode number."""
        mode = AP_MODES.get(int(custom_mode)) if math.isfinite(custom_mode) else None
        if mode is None:
            self.say(SEV_WARNING, f"Mode change to {custom_mode} failed: unsupported")
            return UNSUPPORTED
        return self._switch(mode)

    def set_mode_raw(self, custom_mode: int) -> int:
        """SET_MODE (the message): a whole custom_mode value."""
        if self.flavour is Flavour.ARDUPILOT:
            return self.set_mode_ardupilot(custom_mode)
        return self.set_mode_px4(1, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def _switch(self, mode: Mode) -> int:
        if mode == self.mode:
            return ACCEPTED
        if (
            self.flavour is Flavour.PX4
            and mode.behaviour is Behaviour.OFFBOARD
            and self.armed
            and not self.offboard_signal_ok()
        ):
            self.say(SEV_CRITICAL, "Switching to Offboard is currently not available")
            return TEMPORARILY_REJECTED
        self._enter(mode)
        return ACCEPTED

    def _enter(self, mode: Mode, reason: str = "") -> None:
        self.mode = mode
        self.mode_since_s = self.t_s
        self.mode_changed = True
        self._failsafe = bool(reason)
        self._guided_timed_out = False
        self._pos.reset()
        self._capture_hold()
        self.say(SEV_WARNING if reason else SEV_INFO, reason or f"Mode: {mode.name}")

    def _estimated(self, truth: BodyState) -> BodyState:
        return self.estimate(truth) if self.estimate is not None else truth

    def _capture_hold(self) -> None:
        s = self._estimated(self.state)
        self._hold_pos = s.position_ned
        self._hold_yaw = heading(s)

    def land(self) -> int:
        """MAV_CMD_NAV_LAND."""
        if self.flavour is Flavour.PX4:
            return self._switch(PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LAND)])
        return self._switch(AP_MODES[AP_LAND])

    def takeoff(self, altitude_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF (PX4 flavour): climb to the altitude, then Hold."""
        if self.flavour is not Flavour.PX4:
            return UNSUPPORTED
        if not self.armed:
            self.say(SEV_CRITICAL, "Takeoff denied: disarmed")
            return TEMPORARILY_REJECTED
        if math.isfinite(altitude_m) and altitude_m > 0:
            self.params.set("MIS_TAKEOFF_ALT", altitude_m)
        return self._switch(PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF)])

    def attitude_target(
        self,
        type_mask: int,
        q_wxyz: tuple[float, float, float, float],
        rates_frd: tuple[float, float, float],
        thrust: float,
    ) -> str | None:
        """A SET_ATTITUDE_TARGET for us; returns why it was rejected, or None."""
        use_att = not (type_mask & TYPE_MASK_ATTITUDE_IGNORE)
        # every field checked by name, not through lists and generators (a setpoint arrives
        # every lockstep cycle, on the mock's critical path); the same checks and arithmetic
        finite = math.isfinite
        r0, r1, r2 = rates_frd
        qw, qx, qy, qz = q_wxyz
        if not (finite(r0) and finite(r1) and finite(r2) and finite(thrust)) or (
            use_att and not (finite(qw) and finite(qx) and finite(qy) and finite(qz))
        ):
            return "non-finite field"
        if not (type_mask & TYPE_MASK_THRUST_IGNORE) and not 0.0 <= thrust <= 1.0:
            return f"thrust {thrust:.3g} outside [0, 1]"
        if use_att and abs(math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0) > 1e-3:
            return "attitude quaternion not unit"
        prev = self.setpoint
        if type_mask & TYPE_MASK_THRUST_IGNORE:
            thrust = prev.thrust if prev else self.vehicle.hover_thrust
        self.setpoint = AttitudeSetpoint(self.t_s, type_mask, q_wxyz, rates_frd, thrust)
        self._sp_times.append(self.t_s)
        return None

    # -- the step -------------------------------------------------------------------------------
    def step(self, dt_s: float, wind_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Fly the current mode for ``dt_s`` of simulated time, then check the rules."""
        s = self.body.state()
        rates_sp, thrust = self._control(dt_s, s)
        self.last_rates_sp = rates_sp
        self._thrust_cmd = thrust if self.armed else 0.0
        if self.armed:
            # PX4 resets the rate integrators while landed: nothing to integrate against
            cmd = self._rates.update(dt_s, rates_sp, thrust, s.rates_frd, not s.on_ground)
            if s.on_ground:
                self._rates.reset()
        else:
            cmd = (0.0, 0.0, 0.0, 0.0)
        self.body.step(dt_s, cmd, wind_ned)
        self.t_s += dt_s
        self._rules()

    def _control(self, dt_s: float, s: BodyState) -> tuple[tuple[float, float, float], float]:
        """(rates_sp_frd, thrust_norm) for the current mode."""
        if not self.armed:
            return (0.0, 0.0, 0.0), 0.0
        b = self.mode.behaviour
        last = self.setpoint
        rates_only = (
            b is Behaviour.OFFBOARD
            and self.flavour is Flavour.PX4
            and last is not None
            and bool(last.type_mask & TYPE_MASK_ATTITUDE_IGNORE)
        )
        estimate = self.estimate
        if not rates_only and estimate is not None:
            s = estimate(s)  # the position and attitude loops fly on the estimate
        if b is Behaviour.OFFBOARD:
            return self._offboard(dt_s, s)
        if b is Behaviour.LAND:
            sp = (self._hold_pos[0], self._hold_pos[1], math.nan)
            values = self.params.values
            speed = (
                values["MPC_LAND_SPEED"]
                if self.flavour is Flavour.PX4
                else values["LAND_SPEED"] / 100
            )
            q_sp, thrust = self._pos.update(dt_s, s, sp, (0.0, 0.0, speed), self._hold_yaw)
        elif b is Behaviour.TAKEOFF:
            alt = self.params.values["MIS_TAKEOFF_ALT"]
            target = (self._hold_pos[0], self._hold_pos[1], -alt)
            q_sp, thrust = self._pos.update(dt_s, s, target, (0.0, 0.0, 0.0), self._hold_yaw)
            if -s.position_ned[2] >= alt - 0.1:
                self._enter(PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LOITER)])
                # as PX4's Loiter after a take-off: it keeps the take-off's point as its hold
                # (handed over within 0.1 m of it, it then climbs the rest)
                self._hold_pos = target
        else:
            q_sp, thrust = self._pos.update(
                dt_s, s, self._hold_pos, (0.0, 0.0, 0.0), self._hold_yaw
            )
        self.last_q_sp = q_sp
        return attitude_rates(s.q_wxyz, q_sp), thrust

    def _offboard(self, dt_s: float, s: BodyState) -> tuple[tuple[float, float, float], float]:
        sp = self.setpoint
        values = self.params.values
        if self.flavour is Flavour.ARDUPILOT:
            if sp is None or self.t_s - sp.t_s > values["GUID_TIMEOUT"]:
                if not self._guided_timed_out and sp is not None:
                    self.say(SEV_WARNING, "Guided: setpoint timeout, levelling")
                self._guided_timed_out = True
                q_sp = q_from_thrust_dir((0.0, 0.0, 1.0), heading(s))
                _, thrust = self._pos.update(dt_s, s, (math.nan,) * 3, (0.0, 0.0, 0.0), heading(s))
                return attitude_rates(s.q_wxyz, q_sp), thrust
            self._guided_timed_out = False
        if sp is None:
            return (0.0, 0.0, 0.0), 0.0
        thrust = sp.thrust
        if self.flavour is Flavour.ARDUPILOT and not (
            int(values["GUID_OPTIONS"]) & GUID_OPTION_THRUST_AS_THRUST
        ):
            # ArduCopter: thrust is a climb rate, 0.5 = hold altitude, 0/1 = full descent/climb
            up = values["WPNAV_SPEED_UP"] / 100
            dn = values["WPNAV_SPEED_DN"] / 100
            climb = (sp.thrust - 0.5) * 2 * (up if sp.thrust >= 0.5 else dn)
            _, thrust = self._pos.update(dt_s, s, (math.nan,) * 3, (0.0, 0.0, -climb), heading(s))
        mask = sp.type_mask
        r0, r1, r2 = sp.rates_frd
        # the rates the mask does not ignore (a feed-forward on top of an attitude setpoint)
        f0 = 0.0 if mask & TYPE_MASK_ROLL_RATE_IGNORE else r0
        f1 = 0.0 if mask & TYPE_MASK_PITCH_RATE_IGNORE else r1
        f2 = 0.0 if mask & TYPE_MASK_YAW_RATE_IGNORE else r2
        if mask & TYPE_MASK_ATTITUDE_IGNORE:
            return (f0, f1, f2), thrust
        att = attitude_rates(s.q_wxyz, sp.q_wxyz)
        self.last_q_sp = sp.q_wxyz
        return (att[0] + f0, att[1] + f1, att[2] + f2), thrust

    def _rules(self) -> None:
        """Offboard loss, landing and auto-disarm, as the real autopilots apply them."""
        on_ground = self.body.on_ground
        if not on_ground:
            self._took_off = True
            self._landed_since = None
        if not self.armed:
            return
        # the parameter values themselves (ParamStore.set writes this dict): one lookup each,
        # not a method call, on every physics step
        values = self.params.values
        if self.flavour is Flavour.PX4 and self.mode.behaviour is Behaviour.OFFBOARD:
            sp = self.setpoint
            last = sp.t_s if sp else self._armed_at
            if self.t_s - last > values["COM_OF_LOSS_T"]:
                act = int(values["COM_OBL_RC_ACT"])
                if act == 4:
                    self._enter(
                        PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LAND)], "Failsafe: no offboard, landing"
                    )
                elif act in (0, 1):
                    # PX4 v1.16 SIH, defaults, no RC (measured): nav_state POSCTL with the
                    # failsafe flag 1.1 s after the last setpoint, descending (~0.85 m/s) until
                    # "Landing detected", disarmed by landing
                    self._enter(POSCTL_FAILSAFE_DESCEND, "Failsafe: no offboard, descending")
                else:
                    self._enter(
                        PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LOITER)], "Failsafe: no offboard, holding"
                    )
                return
        low_thrust = (
            self._thrust_cmd < 0.9 * self._hover_thrust or self.mode.behaviour is Behaviour.LAND
        )
        if on_ground and low_thrust:
            if self._landed_since is None:
                self._landed_since = self.t_s
        else:
            self._landed_since = None
        if self._took_off:
            delay = values["COM_DISARM_LAND"] if self.flavour is Flavour.PX4 else 2.0
            if (
                delay >= 0
                and self._landed_since is not None
                and self.t_s - self._landed_since >= delay
            ):
                self._disarm("Landing detected, disarmed")
        else:
            delay = (
                values["COM_DISARM_PRFLT"]
                if self.flavour is Flavour.PX4
                else values["DISARM_DELAY"]
            )
            if delay > 0 and self.t_s - self._armed_at >= delay:
                self._disarm("Disarmed: no takeoff")

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.armed_since_s = self.t_s
        self._rates.reset()
        self.mode_changed = True
        self._landed_since = None
        if (
            self.mode.behaviour in (Behaviour.LAND, Behaviour.TAKEOFF)
            and self.flavour is Flavour.PX4
        ):
            self.mode = PX4_MODES[(PX4_MAIN_AUTO, PX4_SUB_LOITER)]
            self.mode_since_s = self.t_s
        self._failsafe = False
        self.say(SEV_INFO, why)
