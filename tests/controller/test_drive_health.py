"""The drive data judges on hand-made inputs: age by gap and echo, tracking, agreement.

Every expected figure follows from the construction: a 40 ms poll, the limit 0.25 s,
the band max(20 mm/s, 10 %), ramps of 4 m/s^2, the lag 0.25 s.
"""

from __future__ import annotations

import math

import pytest

from controller.config import DrivesConfig
from controller.core import ControllerCore, DriveActuals, PollInputs
from controller.drive_health import (
    DataAgeJudge,
    DataAgeReading,
    FrameArrivals,
    TrackingJudge,
    echo_wanted,
)
from controller.safety import Mode, SafeCause
from tests.controller.helpers import image, plant_config

T = 0.04
LIMIT = 0.25


def fresh(**kw: float | None) -> DataAgeReading:
    return DataAgeReading(tpdo_age_s=0.01, **kw)  # type: ignore[arg-type]


# ---------------------------------------------------------------- data age


def test_a_gap_exactly_at_the_limit_is_fresh_a_hair_over_is_stale() -> None:
    judge = DataAgeJudge(limit_s=LIMIT)
    assert judge.update(now_s=1.0, reading=DataAgeReading(tpdo_age_s=LIMIT)) == []
    reasons = judge.update(now_s=1.04, reading=DataAgeReading(tpdo_age_s=LIMIT + 1e-6))
    assert len(reasons) == 1
    assert "last TPDO 0.250 s ago" in reasons[0]


def test_regular_gaps_after_stale_data_do_not_clear_them() -> None:
    # A delayed bus: after the onset's gap, frames arrive every 10 ms again, but old.
    judge = DataAgeJudge(limit_s=LIMIT)
    assert judge.update(now_s=2.3, reading=DataAgeReading(tpdo_age_s=0.3))
    for k in range(1, 100):  # four seconds of normal gaps, no echo
        reasons = judge.update(now_s=2.3 + k * T, reading=fresh())
        assert reasons == ["data not shown fresh since they were stale (waiting for an echo)"]
    assert judge.suspect


def test_an_echo_over_the_limit_keeps_them_stale_one_within_clears_them() -> None:
    judge = DataAgeJudge(limit_s=LIMIT)
    judge.update(now_s=2.3, reading=DataAgeReading(tpdo_age_s=0.3))
    # the echo waits: stale again once it has waited longer than the limit
    assert judge.update(now_s=3.0, reading=fresh(echo_pending_s=0.2))
    assert (
        "echo unanswered for 0.260 s"
        in judge.update(now_s=3.06, reading=fresh(echo_pending_s=0.26))[0]
    )
    # it came back after 0.3 s: still stale
    slow = fresh(echo_round_trip_s=0.3, echo_done_at_s=3.1)
    assert "echo round trip 0.300 s" in judge.update(now_s=3.12, reading=slow)[0]
    # the next echo, done after the last stale poll, 3 ms: fresh
    quick = fresh(echo_round_trip_s=0.003, echo_done_at_s=3.15)
    assert judge.update(now_s=3.16, reading=quick) == []
    assert not judge.suspect


def test_an_echo_exactly_at_the_limit_clears_an_older_one_does_not() -> None:
    judge = DataAgeJudge(limit_s=LIMIT)
    judge.update(now_s=1.0, reading=DataAgeReading(tpdo_age_s=1.0))
    # an echo that completed before the last stale poll proves nothing
    early = fresh(echo_round_trip_s=0.001, echo_done_at_s=0.99)
    assert judge.update(now_s=1.04, reading=early)
    at_limit = fresh(echo_round_trip_s=LIMIT, echo_done_at_s=1.05)
    assert judge.update(now_s=1.08, reading=at_limit) == []


def test_the_echo_is_asked_for_only_when_suspect_safe_stopped_and_standing() -> None:
    judge = DataAgeJudge(limit_s=LIMIT)
    kw = {"safe": True, "commanded_zero_for_s": 0.5, "velocity_m_s": 0.0, "after_stop_s": 0.5}
    assert not echo_wanted(judge=judge, **kw)  # type: ignore[arg-type]
    judge.update(now_s=1.0, reading=DataAgeReading(tpdo_age_s=1.0))
    assert echo_wanted(judge=judge, **kw)  # type: ignore[arg-type]
    assert not echo_wanted(judge=judge, **{**kw, "safe": False})  # type: ignore[arg-type]
    assert not echo_wanted(judge=judge, **{**kw, "commanded_zero_for_s": 0.49})  # type: ignore[arg-type]
    assert echo_wanted(judge=judge, **{**kw, "velocity_m_s": -0.02})  # type: ignore[arg-type]
    assert not echo_wanted(judge=judge, **{**kw, "velocity_m_s": 0.021})  # type: ignore[arg-type]


# ---------------------------------------------------------------- tracking


def judge(**cfg: float) -> TrackingJudge:
    return TrackingJudge(name="c1", config=DrivesConfig(**cfg), accel_m_s2=4.0, decel_m_s2=4.0)


def feed(
    j: TrackingJudge,
    *,
    start_s: float,
    polls: int,
    command: float,
    velocity: float,
    position0: float = 0.0,
    rate: float | None = None,
) -> list[str | None]:
    """Constant ``velocity`` actual, position moving at ``rate`` (default: velocity)."""
    moving = velocity if rate is None else rate
    out = []
    for k in range(polls):
        now = start_s + k * T
        out.append(
            j.update(
                now_s=now,
                command_m_s=command,
                velocity_m_s=velocity,
                position_m=position0 + moving * now,
                position_at_s=now,
            )
        )
    return out


def test_steady_speed_exactly_at_the_band_edge_is_in_a_hair_over_faults() -> None:
    # at 0.3 m/s the band is max(0.02, 0.03) = 0.03 m/s; the position agrees
    at_edge = judge()
    assert not any(feed(at_edge, start_s=0.0, polls=50, command=0.3, velocity=0.3))
    assert not any(feed(at_edge, start_s=2.0, polls=50, command=0.3, velocity=0.33 - 1e-9))
    over = judge()
    feed(over, start_s=0.0, polls=50, command=0.3, velocity=0.3)
    results = feed(over, start_s=2.0, polls=10, command=0.3, velocity=0.331)
    # out from the first poll at 2.0 s; reported once 0.2 s out: the sixth poll (2.2 s)
    assert results[:5] == [None] * 5
    assert results[5] is not None
    assert "c1: velocity actual 0.331 m/s" in results[5]


def test_the_band_floor_is_20_mm_s_at_low_speed() -> None:
    # at 0.1 m/s, 10 % is 10 mm/s: the floor of 20 mm/s holds
    ok = judge()
    assert not any(feed(ok, start_s=0.0, polls=40, command=0.1, velocity=0.1))
    assert not any(feed(ok, start_s=1.6, polls=40, command=0.1, velocity=0.12 - 1e-9))
    bad = judge()
    feed(bad, start_s=0.0, polls=40, command=0.1, velocity=0.1)
    assert any(feed(bad, start_s=1.6, polls=10, command=0.1, velocity=0.121))


def test_a_ramp_inside_the_model_is_no_fault_a_belt_that_does_not_move_is() -> None:
    # 0.3 -> 1.2 m/s: the drive ramps at 4 m/s^2 (0.225 s); the belt follows with its
    # 0.25 s lag. Both a lag-free belt and one with the full lag are in band.
    for lag in (0.0, 0.25):
        j = judge()
        feed(j, start_s=0.0, polls=25, command=0.3, velocity=0.3)
        demand, belt = 0.3, 0.3
        for k in range(1, 60):
            demand = min(1.2, demand + 4.0 * T)
            belt = demand if lag == 0.0 else demand + (belt - demand) * math.exp(-T / lag)
            now = 1.0 + k * T
            result = j.update(
                now_s=now, command_m_s=1.2, velocity_m_s=belt, position_m=0.0, position_at_s=None
            )
            assert result is None, (lag, now, result)
    # the same step with the belt staying at 0.3 m/s: a fault after 0.2 s out of band
    stuck = judge()
    feed(stuck, start_s=0.0, polls=25, command=0.3, velocity=0.3)
    results = feed(stuck, start_s=1.04, polls=15, command=1.2, velocity=0.3, rate=0.3)
    assert any(results)


def test_the_safe_state_ramp_to_zero_is_no_fault() -> None:
    # 0.46 m/s commanded to 0: the drive decelerates at 4 m/s^2 and the belt lags
    j = judge()
    feed(j, start_s=0.0, polls=25, command=0.46, velocity=0.46)
    demand, belt = 0.46, 0.46
    for k in range(1, 75):
        demand = max(0.0, demand - 4.0 * T)
        belt = demand + (belt - demand) * math.exp(-T / 0.25)
        assert (
            j.update(
                now_s=1.0 + k * T,
                command_m_s=0.0,
                velocity_m_s=belt,
                position_m=0.0,
                position_at_s=None,
            )
            is None
        )
    # and after it, standing at 0 is in band; running on at 0.46 is not
    assert not any(feed(j, start_s=4.0, polls=20, command=0.0, velocity=0.0))


def test_start_up_waits_for_the_belt_to_follow_at_most_the_start_time() -> None:
    # held still while commanded 0.3 m/s (the rig's settle): no fault for 2 s
    held = judge()
    results = feed(held, start_s=0.0, polls=60, command=0.3, velocity=0.0, rate=0.0)
    assert not any(results[:50])  # up to 1.96 s
    assert any(results[50:])  # from 2.0 s it is judged: out since then, 0.2 s later
    # a belt that starts after 0.5 s and follows is judged from then on, without fault
    started = judge()
    assert not any(feed(started, start_s=0.0, polls=12, command=0.3, velocity=0.0, rate=0.0))
    assert not any(feed(started, start_s=0.48, polls=30, command=0.3, velocity=0.3))
    late = feed(started, start_s=1.68, polls=10, command=0.3, velocity=0.8)
    assert any(late)  # armed: a local speed is caught in 0.2 s, not after 2 s


def test_a_frozen_velocity_actual_disagrees_with_the_position_rate() -> None:
    # the belt speeds up from 0.3 to 0.5 m/s; 0x606C stays at 0.3; the command is
    # not known to the judge (it says 0.3): only the position shows it
    j = judge()
    feed(j, start_s=0.0, polls=25, command=0.3, velocity=0.3)
    results = feed(j, start_s=1.0, polls=15, command=0.3, velocity=0.3, position0=-0.2, rate=0.5)
    assert any(r is not None and "position moves at 0.500 m/s" in r for r in results)
    # the same with the velocity actual following: no fault
    k = judge()
    feed(k, start_s=0.0, polls=25, command=0.5, velocity=0.5)
    assert not any(feed(k, start_s=1.0, polls=15, command=0.5, velocity=0.5))


def test_agreement_exactly_at_the_band_is_in() -> None:
    j = judge()
    # velocity 0.3 against a rate of 0.3 / 0.9 = 0.333: band 10 % of the rate = 0.0333
    rate = 0.3 / 0.9
    assert not any(feed(j, start_s=0.0, polls=40, command=0.3, velocity=0.3, rate=rate))
    k = judge()
    assert any(feed(k, start_s=0.0, polls=40, command=0.3, velocity=0.3, rate=rate * 1.01))


# ---------------------------------------------------------------- in the core


def drives_at(now: float, speed: float, **kw: object) -> dict[str, DriveActuals]:
    c1 = DriveActuals(
        velocity_m_s=speed,
        position_m=speed * now,
        position_received_m=speed * now,
        position_received_at_s=now,
        **kw,  # type: ignore[arg-type]
    )
    c2_speed = 0.0 if speed == 0.0 else 0.46  # standing with C1, else at its 0.46 m/s
    c2 = DriveActuals(
        velocity_m_s=c2_speed,
        position_m=c2_speed * now,
        position_received_m=c2_speed * now,
        position_received_at_s=now,
        **kw,  # type: ignore[arg-type]
    )
    return {"c1": c1, "c2": c2, "singulator": DriveActuals(velocity_m_s=0.0, position_m=0.0, **kw)}  # type: ignore[arg-type]


def test_the_core_goes_safe_on_stale_data_and_stays_until_an_echo() -> None:
    core = ControllerCore(config=plant_config())
    now = 0.0
    # running normally (C1 at its 0.3 m/s, C2 at 0.46 m/s, nothing on the belts)
    for _ in range(60):
        cmd = core.step(
            PollInputs(now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.3))
        )
        assert not cmd.safe_state, cmd.events
        now += T
    old = DataAgeReading(tpdo_age_s=0.3)
    cmd = core.step(
        PollInputs(now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.3, age=old))
    )
    assert cmd.safe_state
    assert core.safety.mode is Mode.SAFE
    entered = [e for e in cmd.events if e["event"] == "safe_state_entered"]
    assert entered[0]["causes"] == [SafeCause.DRIVE_DATA_STALE.value]
    assert cmd.c1_speed_m_s == 0.0
    assert cmd.echo_drives == frozenset()  # not yet commanded 0 for 0.5 s
    # regular gaps again, belts standing: no recovery, an echo is asked for
    asked: set[str] = set()
    for _ in range(60):
        now += T
        cmd = core.step(
            PollInputs(
                now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.0, age=fresh())
            )
        )
        assert cmd.safe_state
        asked |= cmd.echo_drives
    assert asked == {"c1", "c2", "singulator"}
    # the echo comes back in 3 ms: recovery after safety.recovery_healthy_polls
    done = fresh(echo_round_trip_s=0.003, echo_done_at_s=now + 0.01)
    polls = 0
    while cmd.safe_state:
        now += T
        polls += 1
        cmd = core.step(
            PollInputs(
                now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.0, age=done)
            )
        )
        assert polls <= 30
    assert polls == core.config.safety.recovery_healthy_polls


def test_the_core_reports_a_conveyor_that_does_not_follow() -> None:
    core = ControllerCore(config=plant_config())
    now = 0.0
    for _ in range(60):
        core.step(
            PollInputs(now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.3))
        )
        now += T
    cmd = None
    for _ in range(8):
        cmd = core.step(
            PollInputs(now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, 0.8))
        )
        now += T
    assert cmd is not None
    assert cmd.safe_state
    assert SafeCause.DRIVE_TRACKING in core.safety._latched
    off = plant_config().model_copy(update={"drives": DrivesConfig(tracking_check=False)})
    quiet = ControllerCore(config=off)
    now = 0.0
    for k in range(70):
        speed = 0.3 if k < 60 else 0.8
        cmd = quiet.step(
            PollInputs(now_s=now, next_poll_at_s=now + T, image=image(), **drives_at(now, speed))
        )
        now += T
        assert not cmd.safe_state


@pytest.mark.parametrize("speed", [0.0, 0.3])
def test_drive_data_fields_default_to_fresh(speed: float) -> None:
    reading = DriveActuals(velocity_m_s=speed, position_m=0.0).age
    assert reading == DataAgeReading()
    assert DataAgeJudge(limit_s=LIMIT).update(now_s=0.0, reading=reading) == []


# ---------------------------------------------------------------- frame arrivals

EPOCH_OFFSET_S = 1.7e9  # a SocketCAN stamp is wall time; the controller's clock is not


def test_a_frame_held_back_by_the_listener_is_dated_by_its_stamp() -> None:
    arrivals = FrameArrivals()
    # the bus's own latency is 0.1 ms; the listener ran 0.1, 20 and 5 ms after arrival
    sent_s = [10.000, 10.002, 10.004]
    lags_s = [0.0001, 0.0201, 0.0051]
    got = [
        arrivals.arrival_s(stamp_s=t + EPOCH_OFFSET_S, receipt_s=t + lag)
        for t, lag in zip(sent_s, lags_s, strict=True)
    ]
    assert got[0] == pytest.approx(10.0001, abs=1e-6)
    # 20 ms late to its listener, dated 0.1 ms after it was sent, like the first
    assert got[1] == pytest.approx(10.0021, abs=1e-6)
    assert got[2] == pytest.approx(10.0041, abs=1e-6)


def test_frame_arrivals_follow_a_drifting_stamp_clock_within_the_window() -> None:
    arrivals = FrameArrivals(window_s=1.0)
    # the stamp clock runs 100 ppm slow: after 10 s it is 1 ms behind
    for k in range(1001):
        t = 0.01 * k
        got = arrivals.arrival_s(stamp_s=100.0 + t * (1 - 1e-4), receipt_s=t + 0.0002)
    # only the last second's offsets count: the estimate is within 0.1 ms of the truth
    assert got == pytest.approx(10.0002, abs=1e-4)


def test_frame_arrivals_fall_back_to_the_receipt() -> None:
    arrivals = FrameArrivals(max_lateness_s=0.2)
    assert arrivals.arrival_s(stamp_s=None, receipt_s=5.0) == 5.0
    assert arrivals.arrival_s(stamp_s=math.nan, receipt_s=5.0) == 5.0
    assert arrivals.arrival_s(stamp_s=0.0, receipt_s=5.0) == 5.0
    arrivals.arrival_s(stamp_s=1000.0, receipt_s=10.0)
    # the stamp clock stepped back 3 s: the arrival is never put before receipt - 0.2 s
    assert arrivals.arrival_s(stamp_s=997.0 + 0.01, receipt_s=10.01) == pytest.approx(9.81)
    # nor after the receipt
    assert arrivals.arrival_s(stamp_s=1000.5, receipt_s=10.02) == pytest.approx(10.02)
