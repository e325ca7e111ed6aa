"""End to end against the real ArduCopter 4.7-dev SITL: ``vt-offboard fly --autopilot ardupilot``
(in a subprocess, on SERIAL0) flies GUIDED with SET_ATTITUDE_TARGET; the verdicts come from what
ArduCopter did and said, never from our code about itself:

- ArduCopter's dataflash log (pymavlink's DFReader, :mod:`tests.ardupilot.records`): the modes it
  was in (MODE), every command it acted on and who sent it (MAVC, source system: ours is 245, the
  ground station's 255), every SET_ATTITUDE_TARGET GUIDED took (GUIA), EKF3's estimate (XKF1
  core 0), the simulator's truth (SIM2), its throttle (CTUN) and parameters (PARM);
- its HEARTBEATs and PARAM_VALUEs, heard by the tests' own ground station on SERIAL1
  (:mod:`tests.ardupilot.gcs`, system 255);
- the bytes our tlog recorded (what we sent, and when relative to ArduCopter's HEARTBEATs there,
  on ArduPilot's clock mapped by the ``time_boot_ms`` its messages carried).

One ArduCopter boot (instance 3, ``-s 4``: ArduPilot's time is exact there, README; fly at
``--rate-hz 50`` of ArduPilot's time, as the README's ``-s 4`` check) serves five runs of fly
(:mod:`tests.ardupilot.campaign`), each judged on its own stretch of the one log: a run refused
for GUID_OPTIONS 0 (the boot's default), the hover with ``--fix-guid-options``, the paper's route,
the paper's route that a pilot takes over (BRAKE from the ground station mid-route), and the paper's
route on softer input shaping (ATC_ACCEL_R/P_MAX lowered by the ground station). Sharing
the boot is honest because each verdict reads only its own flight's time, and the order is the
one the GUID_OPTIONS test needs (the default first, then the fix, which persists). Between runs
the vehicle is on the ground and disarmed (ArduCopter's own LAND after our hand-over; a flight
that leaves it in the air is landed by the ground station, and says so). A failed flight is
reported, never flown again. Every wait has a deadline. Skipped, with the reason, where
``../shared/peers/ardupilot-sitl`` is absent. About 35-45 s of wall time.

Bounds, from the README's measured figures (``-s 1``, fly's defaults; the same in ArduPilot time
at ``-s 4``):

- hover: tracking RMS 12.9 cm on the route (the climb's settling into the 1 m hold is in it),
  1.7 cm over its last 5 s. Guards 20 cm and 5 cm: ~1.5x and ~3x, the smaller figure the more
  sensitive to EKF3's 10 Hz samples and the run-to-run spread;
- estimate vs truth: ≤ 2.7 cm in a hover (RMS 1.5 cm), ≤ 4.9 cm on the paper's route (RMS 2.1
  cm). Guards: RMS < 3 cm in the hover. With it, the truth's RMS against the reference is within
  3 cm of the estimate's (Minkowski), i.e. the vehicle itself flew where the estimate says;
- the paper's route: 5.8 cm (5.2–7.0, 7 runs) against the estimate and 8.0 cm against the truth
  with the drag estimated in flight (it was 30–33 cm with PX4 SIH's drag written in); guard 15 cm,
  ~2x the worst run, the figure printed.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.ardupilot.campaign import (
    HOVER_S,
    PAPER_S,
    SOFT_ACCEL_CDSS,
    SOFT_PARAMS,
    Campaign,
    fly_campaign,
)
from tests.ardupilot.flights import (
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_TAKEN_OVER,
    GCS_ID,
    OURS,
    RATE_HZ,
    Figures,
    Flight,
    armed_at,
    route_figures,
)
from tests.ardupilot.gcs import BRAKE, GUIDED, LAND, mode_name
from tests.ardupilot.records import Dataflash
from tests.ardupilot.sitl import ardupilot_missing_reason
from tests.peers.tlog import BootClock, TlogFrame, sent_by

pytestmark = [
    pytest.mark.ardupilot,
    pytest.mark.skipif(
        ardupilot_missing_reason() is not None, reason=str(ardupilot_missing_reason())
    ),
]

#: guards (module docstring)
HOVER_ROUTE_M, HOVER_LAST_5S_M, HOVER_EST_VS_TRUTH_M = 0.20, 0.05, 0.03
PAPER_M = 0.15
HOVER_THRUST_REL = 0.05
MAV_CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    """One ArduCopter boot and the runs of fly on it (:func:`fly_campaign`)."""
    c = fly_campaign(tmp_path_factory.mktemp("arducopter"))
    for f in c.flights.values():
        print(
            f"{f.name}: exit {f.returncode}, ArduPilot {f.t_start_s:.1f}-{f.t_end_s:.1f} s;",
            f.notes,
        )
    return c


def _df(c: Campaign) -> Dataflash:
    assert c.dataflash is not None
    return c.dataflash


def _completed(f: Flight) -> None:
    assert f.returncode == EXIT_OK and f.report.get("outcome") == "completed", f.describe()


def _describe_log(df: Dataflash, f: Flight) -> str:
    """ArduCopter's side of a flight: its modes and the commands it acted on."""
    mavc = df.msg("MAVC", f.t_start_s, f.t_end_s)
    cmds = ", ".join(
        f"{t:.2f}:{int(cmd)}({p2:g}) from {int(ss)} res {int(r)}"
        for t, cmd, p2, ss, r in zip(
            mavc["t_s"], mavc["Cmd"], mavc["P2"], mavc["SS"], mavc["Res"], strict=True
        )
        if int(cmd) != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    )
    modes = ", ".join(f"{t:.2f}:{mode_name(m)}" for t, m in df.modes(f.t_start_s, f.t_end_s))
    return f"ArduCopter's modes {modes}; commands {cmds}"


def _print_figures(name: str, fig: Figures) -> None:
    print(
        f"{name}: RMS {fig.rms_estimate_m * 100:.1f} cm vs ArduCopter's estimate (XKF1), "
        f"{fig.rms_truth_m * 100:.1f} cm vs its truth (SIM2); estimate vs truth RMS "
        f"{fig.rms_estimate_vs_truth_m * 100:.1f} cm, max {fig.max_estimate_vs_truth_m * 100:.1f}"
        f" cm ({fig.samples} samples, ArduPilot {fig.window_s[0]:.1f}-{fig.window_s[1]:.1f} s)"
    )


def _our_setpoint_thrusts(f: Flight) -> set[float]:
    """The thrust of every SET_ATTITUDE_TARGET our tlog says we sent (float32, as decoded)."""
    return {
        float(np.float32(x.msg.thrust)) for x in sent_by(f.tlog, OURS, ("SET_ATTITUDE_TARGET",))
    }


# -- 1. the hover -----------------------------------------------------------------------------
def test_hover_is_flown_in_guided_on_our_setpoints_and_tracks_the_estimate(
    campaign: Campaign,
) -> None:
    """``fly --fix-guid-options --trajectory hover --duration 10`` completes (exit 0). In
    ArduCopter's log: the flight is GUIDED then LAND, the LAND asked for by us (MAVC from 245);
    every GUIA (a SET_ATTITUDE_TARGET GUIDED took, sub-mode 6: attitude/rates + thrust) lies in
    GUIDED, at least 90 % of the setpoints our tlog says the loop sent from arming to the LAND
    arrived, none further apart
    than GUID_TIMEOUT (after which ArduCopter drops them), and their thrusts are ones our tlog
    says we sent. Against EKF3's estimate the route's RMS is < 20 cm and its last 5 s < 5 cm;
    the estimate is within 3 cm RMS of the truth."""
    f, df = campaign.flight("hover"), _df(campaign)
    _completed(f)
    print(_describe_log(df, f))
    modes = df.modes(f.t_start_s, f.t_end_s)
    assert [m for _, m in modes] == [GUIDED, LAND], _describe_log(df, f)
    t_land = modes[1][0]
    mavc = df.msg("MAVC", t_land - 1e-3, t_land + 1e-3)
    lands = (mavc["Cmd"] == MAV_CMD_DO_SET_MODE) & (mavc["P2"] == LAND)
    assert lands.any() and set(mavc["SS"][lands]) == {OURS}, _describe_log(df, f)

    guia = df.msg("GUIA", f.t_start_s, f.t_end_s)
    t = guia["t_s"]
    # In SITL every record of a scheduler tick has the tick's time, so a GUIA stamped at the
    # very tick a mode changed (CI: GUIA, our MAVC and the MODE to LAND all at 81.822258 s) may
    # have come before or after the change in that tick: there both modes are in force. A GUIA
    # at any other time must lie in GUIDED.
    in_guided = (df.modes_at(t, same_tick="before") == GUIDED) | (df.modes_at(t) == GUIDED)
    assert t.size and np.all(in_guided), f"{np.sum(~in_guided)} of {t.size} GUIA outside GUIDED"
    assert set(guia["Type"]) == {6}, f"GUIDED sub-modes {set(guia['Type'])}, not 6 (angle)"
    t_arm = armed_at(df, f)
    on = t[(t >= t_arm) & (t <= t_land)]
    gap = float(np.max(np.diff([t_arm, *on, t_land])))
    timeout = df.param("GUID_TIMEOUT", t_arm)
    # What the loop sent over the same stretch of ArduPilot's time, from our tlog: how many of
    # them arrived is the link's and GUIDED's doing; how many the loop sent (a rate) is the
    # machine's (at -s 4 the loop runs at 200 Hz of wall time; CI run of stop 25 on a loaded
    # 2-core machine: 44.6 Hz of ArduPilot's 50), which no verdict here depends on.
    clock = BootClock(f.tlog, 1)
    sent_ap = np.array(
        [clock.boot_at(x.wall_s) for x in sent_by(f.tlog, OURS, ("SET_ATTITUDE_TARGET",))]
    )
    sent = int(np.sum((sent_ap >= t_arm) & (sent_ap <= t_land)))
    print(
        f"hover: {on.size} GUIA from arming to LAND ({on.size / (t_land - t_arm):.1f} Hz of "
        f"ArduPilot time, {RATE_HZ:g} asked), {sent} sent meanwhile by our tlog; largest gap "
        f"{gap * 1e3:.0f} ms (GUID_TIMEOUT {timeout} s)"
    )
    assert sent > 0 and on.size >= 0.9 * sent, f"only {on.size} of {sent} setpoints reached GUIDED"
    assert timeout is not None and gap < timeout, f"a {gap:.2f} s gap in GUIA"
    ours = _our_setpoint_thrusts(f)
    matched = np.array([x in ours for x in guia["Thrust"]])
    assert matched.mean() >= 0.99, f"{np.sum(~matched)} of {matched.size} GUIA thrusts not ours"

    route = route_figures(f, df, t_arm, (0.0, HOVER_S))
    last = route_figures(f, df, t_arm, (HOVER_S - 5.0, HOVER_S))
    _print_figures("hover, route", route)
    _print_figures("hover, last 5 s", last)
    assert route.samples >= 0.8 * HOVER_S * 10, "too few XKF1 samples on the route"
    assert route.rms_estimate_m < HOVER_ROUTE_M
    assert last.rms_estimate_m < HOVER_LAST_5S_M
    assert route.rms_estimate_vs_truth_m < HOVER_EST_VS_TRUTH_M


# -- 2. the paper's route ---------------------------------------------------------------------
def test_paper_route_completes_and_its_rms_is_reported(campaign: Campaign) -> None:
    """``fly --trajectory paper --duration 20`` completes (exit 0; GUIDED then our LAND in
    ArduCopter's log); the route's RMS against EKF3's estimate and against the truth are printed
    and each is < 15 cm (5.8 cm against the estimate in the runs measured)."""
    f, df = campaign.flight("paper"), _df(campaign)
    _completed(f)
    modes = df.modes(f.t_start_s, f.t_end_s)
    assert [m for _, m in modes][-2:] == [GUIDED, LAND], _describe_log(df, f)
    fig = route_figures(f, df, armed_at(df, f), (0.0, PAPER_S))
    _print_figures("paper, route", fig)
    print(
        f"paper: the bridge's own figure {f.report.get('rms_error_m', float('nan')) * 100:.1f} cm"
    )
    assert fig.samples >= 0.8 * PAPER_S * 10, "too few XKF1 samples on the route"
    assert fig.rms_estimate_m < PAPER_M
    assert fig.rms_truth_m < PAPER_M


# -- 3. a pilot takes over --------------------------------------------------------------------
def _first_pilot_heartbeat(f: Flight) -> TlogFrame | None:
    """In our tlog: the first HEARTBEAT from ArduCopter in BRAKE after one armed in GUIDED
    (ArduCopter boots in STABILIZE: the pilot's mode is looked for after GUIDED was seen)."""
    guided = False
    for x in f.tlog:
        if x.type != "HEARTBEAT" or x.src_system != 1 or x.src_component != 1:
            continue
        if x.msg.custom_mode == GUIDED and x.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            guided = True
        elif guided and x.msg.custom_mode == BRAKE:
            return x
    return None


def test_pilot_brake_mid_route_is_left_alone(campaign: Campaign) -> None:
    """Mid-route the ground station on SERIAL1 (system 255) switches ArduCopter to BRAKE. fly
    exits 7 (taken over); ArduCopter's log shows, from the pilot's BRAKE to the ground station's
    own LAND, no mode but BRAKE and no command acted on from us (MAVC from 245), and its
    HEARTBEATs meanwhile say BRAKE; our tlog holds nothing sent (no setpoint, no command) later
    than one loop period (ArduPilot time) after the first HEARTBEAT in BRAKE after GUIDED."""
    f, df = campaign.flight("pilot"), _df(campaign)
    assert not f.problem, f.describe()
    assert f.acks.get("pilot") == mavlink.MAV_RESULT_ACCEPTED, f"BRAKE refused: {f.acks}"
    print(_describe_log(df, f))
    mavc = df.msg("MAVC", f.t_start_s, f.t_end_s)
    from_gcs = (mavc["SS"] == GCS_ID) & (mavc["Cmd"] == MAV_CMD_DO_SET_MODE)
    brakes = mavc["t_s"][from_gcs & (mavc["P2"] == BRAKE)]
    lands = mavc["t_s"][from_gcs & (mavc["P2"] == LAND)]
    assert brakes.size and lands.size, (
        f"ArduCopter's log lacks the pilot's commands: {_describe_log(df, f)}"
    )
    t_brake, t_land = float(brakes[0]), float(lands[0])
    assert df.modes_at(np.array([t_brake - 1e-3]))[0] == GUIDED, (
        "not in GUIDED when the pilot acted"
    )
    modes = df.modes(t_brake, f.t_end_s)
    assert [m for _, m in modes] == [BRAKE, LAND], _describe_log(df, f)
    assert modes[1][0] >= t_land - 1e-6, "LAND before the ground station's LAND"
    ours = mavc["t_s"][(mavc["SS"] == OURS) & (mavc["t_s"] >= t_brake)]
    assert not ours.size, f"ArduCopter acted on commands from us after the pilot's: {ours}"
    heard = [(t, m) for t, m, _ in f.heartbeats if t_brake + 1.0 < t < f.events["gcs_land"]]
    assert len(heard) >= 2 and {m for _, m in heard} == {BRAKE}, (
        f"ArduCopter's HEARTBEATs after the pilot's BRAKE: {heard}"
    )
    assert f.returncode == EXIT_TAKEN_OVER, f.describe()
    assert f.report.get("outcome") == "taken_over", f.describe()

    first = _first_pilot_heartbeat(f)
    assert first is not None, "our tlog holds no HEARTBEAT in BRAKE after GUIDED"
    clock = BootClock(f.tlog, 1)
    period_wall_s = 1.0 / (RATE_HZ * clock.rate_at(clock.boot_at(first.wall_s)))
    late = [
        x
        for x in sent_by(f.tlog, OURS)
        if x.type != "HEARTBEAT" and x.wall_s > first.wall_s + period_wall_s
    ]
    if late:
        print(
            f"sent after the first BRAKE HEARTBEAT: {len(late)} frames "
            f"({sorted({x.type for x in late})}), the first "
            f"{(late[0].wall_s - first.wall_s) * 1e3:.1f} ms after it (wall)"
        )
    assert not late, f"we kept sending after the pilot's BRAKE: {sorted({x.type for x in late})}"


# -- 4. GUID_OPTIONS --------------------------------------------------------------------------
def test_guid_options_default_is_refused_and_the_fix_sets_bit_3(campaign: Campaign) -> None:
    """With GUID_OPTIONS 0 (the boot's default, as ArduCopter's PARAM_VALUE gives it to our own
    client) fly without --fix-guid-options is refused: exit 5, naming GUID_OPTIONS, the vehicle
    never armed (its HEARTBEATs; no dataflash log of that time) and GUID_OPTIONS still 0. With
    --fix-guid-options it flies to completion, and ArduCopter's PARAM_VALUE afterwards reads 8
    (INT32, sent as 8.0), as does the PARM the log wrote at the hover's arming."""
    df = _df(campaign)
    assert campaign.guid_options["boot"] == (0.0, mavlink.MAV_PARAM_TYPE_INT32)
    refused = campaign.flight("refused")
    assert refused.returncode == EXIT_REFUSED, refused.describe()
    assert "GUID_OPTIONS" in refused.output, refused.describe()
    assert refused.heartbeats, "no HEARTBEAT heard during the refused run"
    assert not any(b & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for _, _, b in refused.heartbeats)
    assert not df.msg("SIM2", refused.t_start_s, refused.t_end_s)["t_s"].size, "logged: armed?"
    assert campaign.guid_options["after refusal"][0] == 0.0, "the refused run changed GUID_OPTIONS"
    hover = campaign.flight("hover")
    assert "--fix-guid-options" in hover.args
    _completed(hover)
    assert campaign.guid_options["after fix"] == (8.0, mavlink.MAV_PARAM_TYPE_INT32)
    assert df.param("GUID_OPTIONS", armed_at(df, hover) + 1.0) == 8.0


# -- 5. the hover thrust ----------------------------------------------------------------------
def test_hover_thrust_estimate_matches_ardupilots_own_throttle_in_the_steady_hover(
    campaign: Campaign,
) -> None:
    """The bridge's hover-thrust estimate (its report) is within 5 % of the throttle ArduCopter
    itself put out (CTUN.ThO) while the vehicle hung still, the last 5 s of the hover's route.

    Why ThO: with GUID_OPTIONS bit 3 our thrust is ArduCopter's throttle in (ThI), and ThO is
    that after the angle boost, what went to the mixer; in a still hover (the truth's vertical
    speed ~0) it is the throttle that holds the vehicle up, whatever the bridge estimated (a
    wrong estimate changes the law's thrust command, not the physics). CTUN.ThH
    (MOT_THST_HOVER, learnt) is not: ArduCopter learns it with a 10 s time constant, only when
    its own position controller holds a zero climb rate, and here it stayed at the
    copter.parm default 0.39 (printed)."""
    f, df = campaign.flight("hover"), _df(campaign)
    _completed(f)
    a = f.anchor()
    w0 = a.t0_s + f.takeoff_s() + HOVER_S - 5.0
    w1 = w0 + 5.0
    ctun = df.msg("CTUN", w0, w1)
    vd = df.msg("SIM2", w0, w1)["VD"]
    assert ctun["ThO"].size >= 20 and vd.size > 100, "too few CTUN/SIM2 samples in the hover"
    vd_rms = float(np.sqrt(np.mean(vd**2)))
    assert vd_rms < 0.05, f"not a still hover: the truth's vertical speed RMS {vd_rms:.3f} m/s"
    tho = float(np.mean(ctun["ThO"]))
    estimate = float(f.report["hover_thrust"])
    print(
        f"hover thrust: the bridge's estimate {estimate:.4f}, ArduCopter's ThO {tho:.4f} "
        f"(ThI {np.mean(ctun['ThI']):.4f}, ThH {np.mean(ctun['ThH']):.4f}, "
        f"MOT_THST_HOVER {df.param('MOT_THST_HOVER', w1)}); truth VD RMS {vd_rms * 100:.1f} cm/s"
    )
    assert estimate == pytest.approx(tho, rel=HOVER_THRUST_REL)


# -- 6. softer input shaping: a slewed report is not another controller -----------------------
def _mid_slew_reports(f: Flight) -> tuple[int, int]:
    """From our tlog: ArduCopter's ATTITUDE_TARGET reports after its first exact echo of a
    rates command of ours (float32, bit for bit) that equal none we had sent (its target on
    the way between two of ours), and all such reports."""
    sent: set[tuple[float, float, float]] = set()
    echoing, odd, total = False, 0, 0
    for x in f.tlog:
        if x.type not in ("SET_ATTITUDE_TARGET", "ATTITUDE_TARGET"):
            continue
        m = x.msg
        rates = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
        if x.type == "SET_ATTITUDE_TARGET":
            if x.src_system == OURS and m.type_mask & ATTITUDE_IGNORE:
                sent.add(rates)
        elif x.src_system == 1:
            echoing = echoing or rates in sent
            if echoing:
                total += 1
                odd += rates not in sent
    return odd, total


def test_softer_input_shaping_is_not_taken_for_another_controller(campaign: Campaign) -> None:
    """With ATC_ACCEL_R_MAX and ATC_ACCEL_P_MAX at 18000 cdeg/s² (set by the ground station,
    PARAM_VALUE and the log's PARM agree), ArduCopter's reported rate target lags our larger
    steps: some of its reports (counted from our tlog) lie between two of our commands, which
    an exact-echo rule takes for another controller (at 36000, one flight of five was ended so,
    ArduCopter SITL, 2026-12-24; the rule itself is pinned by tests/unit/test_authority.py's
    model of the shaper, this is its check on the real one). ``fly`` completes the paper's
    route (exit 0) and ArduCopter's log shows GUIDED then our own LAND."""
    f, df = campaign.flight("soft"), _df(campaign)
    assert campaign.soft_params == dict.fromkeys(SOFT_PARAMS, SOFT_ACCEL_CDSS)
    t_arm = armed_at(df, f)
    for name in SOFT_PARAMS:
        assert df.param(name, t_arm + 1.0) == SOFT_ACCEL_CDSS, name
    odd, total = _mid_slew_reports(f)
    print(f"soft: {odd} of {total} ATTITUDE_TARGET reports between our commands")
    assert odd >= 1, "no report between our commands: the slew was not exercised"
    _completed(f)
    modes = df.modes(f.t_start_s, f.t_end_s)
    assert [m for _, m in modes][-2:] == [GUIDED, LAND], _describe_log(df, f)
    mavc = df.msg("MAVC", f.t_start_s, f.t_end_s)
    lands = (mavc["Cmd"] == MAV_CMD_DO_SET_MODE) & (mavc["P2"] == LAND)
    assert lands.any() and set(mavc["SS"][lands]) == {OURS}, _describe_log(df, f)
