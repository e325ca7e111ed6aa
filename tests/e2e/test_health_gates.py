"""The health gates in the bridge, against the mock (issue 20 item 3): FlyConfig.health and
wait_ready_s, Session feeding Health.update, the gate before OFFBOARD/GUIDED and the check on
each loop pass. The verdicts
are the mock's (its mode, armed state and simulated time) and the refusal's one line; the
numbers are simulated time (lockstep), never wall-clock thresholds."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_mock.modes import Behaviour, Flavour
from tests.e2e.conftest import SitlMock, fly, mock_config
from vt_offboard.errors import FlightRefused
from vt_offboard.mavlink.health import HealthOptions

pytestmark = pytest.mark.e2e
SPEED = 4.0


def test_a_low_battery_is_refused_before_anything_is_commanded(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, battery_pct=25.0)) as mock:
        with pytest.raises(FlightRefused, match=r"battery 25 % < --min-battery-pct 30"):
            fly(mock, tmp_path, wait_ready_s=2.0)
        assert not mock.autopilot.armed
        assert mock.autopilot.mode.behaviour is not Behaviour.OFFBOARD


def test_no_3d_fix_is_refused_with_what_was_awaited(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, gps_fix_type=1)) as mock:
        with pytest.raises(FlightRefused, match=r"no 3D GPS fix \(fix type 1, 3 satellites\)"):
            fly(mock, tmp_path, wait_ready_s=2.0)
        assert not mock.autopilot.armed


def test_a_skipped_gate_flies(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, battery_pct=25.0)) as mock:
        _, rep = fly(
            mock,
            tmp_path,
            duration_s=3.0,
            health=HealthOptions(skip=frozenset({"battery"})),
        )
        assert rep.outcome == "completed", rep.reason


@pytest.mark.parametrize("flavour", [Flavour.PX4, Flavour.ARDUPILOT])
def test_estimate_lost_in_flight_hands_over_and_lands(tmp_path: Path, flavour: Flavour) -> None:
    """The estimator fails at 20 s simulated; its status comes at 1 Hz (PX4's onboard default;
    the hook asks for 5 Hz): the hand-over no later than 20 + 0.2 + 1.0 s plus a loop pass."""
    fail_s = 20.0
    with SitlMock(mock_config(SPEED, flavour, ekf_fail_at_s=fail_s)) as mock:
        ap_only = {"fix_guid_options": True} if flavour is Flavour.ARDUPILOT else {}
        _, rep = fly(mock, tmp_path, duration_s=60.0, **ap_only)
        ap = mock.autopilot
        assert rep.outcome == "health", rep.reason
        assert rep.reason.startswith("estimator: velocity, horizontal position invalid")
        assert ap.mode.behaviour is Behaviour.LAND
        # PX4's ESTIMATOR_STATUS carries its own time: the loss counts from 20 s exactly.
        # ArduPilot's EKF_STATUS_REPORT carries none: the bridge knows when it was sent only to
        # the attitude sample before it, one loop period (10 ms at 100 Hz) at most, so the loss
        # may count from up to one period before 20 s (seen: the hand-over at 20.995 s)
        timeless_s = 0.01 if flavour is Flavour.ARDUPILOT else 0.0
        # the first status saying so: at most one 5 Hz period (0.2 s) after 20 s; the loss
        # counts from it, and the hand-over (lockstep: every pass at a 10 ms sample's time) comes
        # on the first pass at or past estimate_loss_s (1.0 s, HealthOptions) of it: 10 ms, and
        # 10 ms more where now − since lands a hair under 1.0 in floating point (was 0.05; seen:
        # 21.095 s for PX4, 21.135 s for ArduPilot)
        assert fail_s + 1.0 - timeless_s <= rep.handover_t_s <= fail_s + 0.2 + 1.0 + 0.02, (
            rep.handover_t_s
        )


def test_a_draining_battery_lands_at_the_land_level(tmp_path: Path) -> None:
    """40 % draining 100 % per 100 s reaches 19.x % (reported 20 by PX4's ceil) at 20 s and 19
    after 21 s: the hand-over at the first SYS_STATUS (2 Hz asked) saying 19, by 21.5 s."""
    with SitlMock(mock_config(SPEED, battery_pct=40.0, battery_drain_s=100.0)) as mock:
        _, rep = fly(mock, tmp_path, duration_s=60.0)
        assert rep.outcome == "health", rep.reason
        assert rep.reason == "battery 19 % < --land-battery-pct 20"
        # the first SYS_STATUS saying 19 is sent in [21.0, 21.5) (one 2 Hz period; its phase
        # is set where lockstep engaged, so anywhere in it); the pass that reads it hands over
        # at the latest sample's time (lockstep). SYS_STATUS carries no time of its own and goes
        # out before the same step's sample: read alone, it is stamped with the sample before,
        # up to a period (10 ms) early, as ArduPilot's EKF_STATUS_REPORT above. So
        # [21.0 − 0.01, 21.5) (was [21.0, 21.55]: its lower end would fail a status sent at
        # 21.0 exactly and read before its sample; seen 21.185 s)
        assert 21.0 - 0.01 <= rep.handover_t_s < 21.0 + 0.5, rep.handover_t_s
        assert mock.autopilot.mode.behaviour is Behaviour.LAND
