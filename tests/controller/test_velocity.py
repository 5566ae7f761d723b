"""Velocity (5), the slip test (6), and our drift detector."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.errors import ControllerError
from controller.velocity import (
    DriftSlipDetector,
    PaperSlipDetector,
    ReferenceBand,
    backward_difference_velocity_m_s,
    is_slipping,
)

T = 0.04  # the paper's t_s = 40 ms
PITCH = 0.005  # LAH beam pitch, 5 mm


def test_backward_difference_by_hand() -> None:
    # edges at beams 10, 12, 14 (5 mm): (3*14 - 4*12 + 10) * 5 mm / (2 * 40 ms)
    # = 4 * 0.005 / 0.08 = 0.25 m/s
    v = backward_difference_velocity_m_s(
        edge_m=14 * PITCH, previous_edge_m=12 * PITCH, before_previous_edge_m=10 * PITCH, period_s=T
    )
    assert v == pytest.approx(0.25)


@given(st.floats(-2.0, 2.0), st.floats(-5.0, 5.0), st.floats(-1.0, 1.0), st.floats(0.005, 0.1))
def test_backward_difference_is_exact_on_quadratics(
    v0: float, a: float, x0: float, period: float
) -> None:
    # (5) is the exact derivative at t = 0 of a parabola sampled at 0, -T, -2T
    def x(t: float) -> float:
        return x0 + v0 * t + 0.5 * a * t * t

    v = backward_difference_velocity_m_s(
        edge_m=x(0.0),
        previous_edge_m=x(-period),
        before_previous_edge_m=x(-2 * period),
        period_s=period,
    )
    assert v == pytest.approx(v0, abs=1e-6)


def test_slip_test_6() -> None:
    assert is_slipping(belt_speed_m_s=0.46, object_speed_m_s=0.30, threshold_m_s=0.1)
    assert not is_slipping(belt_speed_m_s=0.46, object_speed_m_s=0.40, threshold_m_s=0.1)
    with pytest.raises(ControllerError):
        is_slipping(belt_speed_m_s=0.0, object_speed_m_s=0.0, threshold_m_s=0.0)


def test_paper_detector_needs_three_samples_and_restarts_on_jumps() -> None:
    det = PaperSlipDetector(period_s=T, threshold_m_s=0.1, jump_m=0.05)
    outs = [
        det.update(now_s=k * T, leading_m=0.1 + 0.012 * k, trailing_m=None, belt_speed_m_s=0.3)
        for k in range(3)
    ]
    assert outs[0].object_speed_m_s is None
    assert outs[1].object_speed_m_s is None
    assert outs[2].object_speed_m_s == pytest.approx(0.3)
    assert not outs[2].slipping
    # a jump back of 0.2 m (another object) restarts the history
    out = det.update(now_s=3 * T, leading_m=0.0, trailing_m=None, belt_speed_m_s=0.3)
    assert out.object_speed_m_s is None


def quantize(x: float) -> float:
    """What an LAH reports for a front at x: the last beam blocked, 5 mm steps."""
    return math.floor(x / PITCH) * PITCH


def test_drift_detector_quiet_without_slip_and_alarms_on_slip() -> None:
    det = DriftSlipDetector(threshold_m=0.008, reference_samples=3)
    belt_speed = 0.46
    alarm_at: float | None = None
    for k in range(60):
        now = k * T
        belt = belt_speed * now
        slip_m = 0.0 if now < 1.0 else -0.05 * (now - 1.0)  # object lags at 0.05 m/s
        front = 0.05 + belt + slip_m
        out = det.update(
            now_s=now,
            leading_m=quantize(front),
            trailing_m=quantize(front - 0.2),
            belt_position_m=belt,
            belt_speed_m_s=belt_speed,
        )
        if out.slipping and alarm_at is None:
            alarm_at = now
        if now < 1.0:
            assert not out.slipping, f"false alarm at {now:.2f} s"
    assert alarm_at is not None
    # drift 8 mm + up to one pitch of quantization at 0.05 m/s: within 0.06 .. 0.30 s
    assert 1.0 < alarm_at <= 1.0 + (0.008 + PITCH) / 0.05 + T


def test_drift_detector_rereferences_when_the_edge_jumps() -> None:
    det = DriftSlipDetector(threshold_m=0.008, reference_samples=2, jump_m=0.03)
    for k in range(5):
        det.update(
            now_s=k * T,
            leading_m=0.3 + 0.01 * k,
            trailing_m=None,
            belt_position_m=0.01 * k,
            belt_speed_m_s=0.25,
        )
    # leading signal now shows an object 0.2 m further upstream: not a slip
    out = det.update(
        now_s=5 * T, leading_m=0.15, trailing_m=None, belt_position_m=0.05, belt_speed_m_s=0.25
    )
    assert not out.slipping
    assert out.statistic is None


@given(
    st.floats(0.05, 2.0),
    st.floats(0.0, 0.2),
    st.lists(st.floats(-0.0024, 0.0024), min_size=30, max_size=30),
)
def test_drift_detector_never_alarms_on_bounded_noise(
    speed: float, offset: float, noise: list[float]
) -> None:
    # Noise within half a pitch on each edge moves the fused drift by at most one pitch
    # (point samples: the reference midrange and a sample each off by < 2.4 mm): a 5 mm
    # threshold never trips.
    det = DriftSlipDetector(threshold_m=0.005, reference_samples=3)
    for k, n in enumerate(noise):
        belt = speed * k * T
        out = det.update(
            now_s=k * T,
            leading_m=offset + belt + n,
            trailing_m=None,
            belt_position_m=belt,
            belt_speed_m_s=speed,
        )
        assert not out.slipping


@given(st.floats(0.05, 2.0), st.floats(-0.5, 0.5))
def test_drift_detector_speed_estimate_sees_relative_speed(speed: float, rel: float) -> None:
    det = DriftSlipDetector(threshold_m=10.0, reference_samples=2, jump_m=1.0, slope_samples=5)
    out = None
    for k in range(10):
        belt = speed * k * T
        out = det.update(
            now_s=k * T,
            leading_m=0.1 + belt + rel * k * T,
            trailing_m=None,
            belt_position_m=belt,
            belt_speed_m_s=speed,
        )
    assert out is not None
    assert out.object_speed_m_s is not None
    assert out.object_speed_m_s == pytest.approx(speed + rel, abs=1e-6)


def test_drift_detector_rejects_bad_settings() -> None:
    with pytest.raises(ControllerError):
        DriftSlipDetector(threshold_m=0.0)
    with pytest.raises(ControllerError):
        DriftSlipDetector(threshold_m=0.01, reference_samples=0)


@given(st.floats(0.05, 2.0), st.floats(0.0, 0.3), st.sampled_from([0.01, 0.02, 0.04]))
def test_paper_detector_is_exact_and_quiet_on_unquantized_motion(
    speed: float, offset: float, period: float
) -> None:
    # Without quantization (5) is exact on constant speed, so (6) never fires.
    det = PaperSlipDetector(period_s=period, threshold_m_s=0.01, jump_m=1.0)
    for k in range(10):
        out = det.update(
            now_s=k * period,
            leading_m=offset + speed * k * period,
            trailing_m=None,
            belt_speed_m_s=speed,
        )
        if out.object_speed_m_s is not None:
            assert out.object_speed_m_s == pytest.approx(speed, abs=1e-9)
        assert not out.slipping


@given(st.floats(0.05, 2.0), st.floats(0.1, 0.5))
def test_paper_detector_sees_a_relative_speed_above_v_m(speed: float, rel: float) -> None:
    det = PaperSlipDetector(period_s=T, threshold_m_s=0.05, jump_m=1.0)
    outs = [
        det.update(
            now_s=k * T,
            leading_m=0.1 + (speed - rel) * k * T,
            trailing_m=None,
            belt_speed_m_s=speed,
        )
        for k in range(5)
    ]
    assert all(o.slipping for o in outs[2:])


def test_drift_detector_ignores_a_filter_transient_and_sees_a_stuck_object() -> None:
    det = DriftSlipDetector(threshold_m=0.006, reference_samples=3)
    belt_speed = 0.5
    alarms = []
    for k in range(30):
        now = k * T
        belt = belt_speed * now
        if k == 10:
            trailing = 0.2 + belt - 0.04  # one reading half-way to another edge
        elif k < 20:
            trailing = 0.2 + belt
        else:
            trailing = 0.2 + belt_speed * 19 * T  # the object stops (stuck) from k = 20
        out = det.update(
            now_s=now,
            leading_m=None,
            trailing_m=trailing,
            belt_position_m=belt,
            belt_speed_m_s=belt_speed,
        )
        if out.slipping:
            alarms.append(k)
    assert alarms, "the stuck object was not seen"
    assert min(alarms) >= 20  # not at the transient
    # stuck at 0.5 m/s: 20 mm per poll, held back one poll then believed
    assert min(alarms) <= 22


@pytest.mark.parametrize("belt_speed", [0.3, 1.0, 2.0])
def test_drift_detector_sees_an_object_that_never_rides_a_fast_belt(belt_speed: float) -> None:
    # An edge that stands still from its first reading while the belt runs (a bird
    # stuck at the array's upstream end, or a drifting signal read as an edge there):
    # every poll its offset steps by the belt's travel, 80 mm at 2 m/s, more than the
    # jump allowance (30 mm). Each step is held back one poll and believed when the
    # next continues it in a straight line; it must never be taken for another object.
    det = DriftSlipDetector(threshold_m=0.006, reference_samples=3, settle_samples=1)
    alarms = []
    for k in range(20):
        now = k * T
        out = det.update(
            now_s=now,
            leading_m=0.03,
            trailing_m=None,
            belt_position_m=belt_speed * now,
            belt_speed_m_s=belt_speed,
        )
        if out.slipping:
            alarms.append(k)
    # settle 1, then three references among every other sample (the held-back ones are
    # not used), then the first drift: by poll 10 whatever the speed
    assert alarms, "the held object was never alarmed"
    assert min(alarms) <= 10, alarms


def test_settle_samples_delay_the_reference() -> None:
    det = DriftSlipDetector(threshold_m=0.006, reference_samples=2, settle_samples=5)
    outs = [
        det.update(
            now_s=k * T,
            leading_m=0.1 + 0.01 * k,
            trailing_m=None,
            belt_position_m=0.01 * k,
            belt_speed_m_s=0.25,
        )
        for k in range(8)
    ]
    assert [o.statistic is None for o in outs] == [True] * 7 + [False]


def test_same_object_needs_both_edges_to_drift() -> None:
    # One object in view whose trailing output is stuck (a dirty lens) while the front
    # rides the belt: not a slip.  The same trailing edge on another object would count.
    def run(same: bool) -> bool:
        det = DriftSlipDetector(threshold_m=0.006, reference_samples=3)
        alarmed = False
        for k in range(25):
            belt = 0.3 * k * T
            out = det.update(
                now_s=k * T,
                leading_m=0.3 + belt,
                trailing_m=0.195,
                belt_position_m=belt,
                belt_speed_m_s=0.3,
                same_object=same,
            )
            alarmed |= out.slipping
        return alarmed

    assert not run(True)
    assert run(False)


def test_reference_band_by_hand() -> None:
    # offsets 0 and 3 mm, each +-2.5 mm: the true offset lies in [0.5, 2.5] mm
    band = ReferenceBand.of([(0.0, 0.005), (0.003, 0.005)])
    assert (band.low_m, band.high_m) == pytest.approx((0.0005, 0.0025))
    assert band.centre_m == pytest.approx(0.0015)
    # a reading at 6 mm (+-2.5 mm) overlaps the band at 3.5 mm: 1 mm beyond it
    assert band.excess_m(0.006, quantization_m=0.005) == pytest.approx(0.001)
    assert band.excess_m(-0.004, quantization_m=0.005) == pytest.approx(-0.002)
    assert band.excess_m(0.004, quantization_m=0.005) == 0.0
    # readings 8 mm apart cannot both be within 2.5 mm: the band is their midrange
    wide = ReferenceBand.of([(0.0, 0.005), (0.008, 0.005)])
    assert (wide.low_m, wide.high_m) == pytest.approx((0.004, 0.004))


@given(
    st.floats(0.05, 2.0),
    st.floats(0.0, 0.2),
    st.floats(0.0, 0.04),
    st.sampled_from([0.01, 0.02, 0.04]),
)
def test_quantization_alone_makes_no_drift(
    speed: float, offset: float, phase_s: float, period: float
) -> None:
    # An object riding the belt, read through a 5 mm beam grid at any speed and phase:
    # every reading is consistent with the reference band, so the statistic stays 0
    # (the mean of the first readings as a reference would read up to a pitch here).
    det = DriftSlipDetector(threshold_m=0.001, reference_samples=5, quantization_m=PITCH)
    for k in range(40):
        belt = speed * (phase_s + k * period)
        out = det.update(
            now_s=k * period,
            leading_m=quantize(offset + belt),
            trailing_m=None,
            belt_position_m=belt,
            belt_speed_m_s=speed,
        )
        # (an edge exactly on a beam boundary may read either beam: 1e-9 m of rounding)
        assert (out.statistic or 0.0) < 1e-9
        assert not out.slipping


def test_a_held_reading_needs_the_hold_in_the_quantization() -> None:
    # The array updates its output every 5 ms; polled at random instants in between,
    # a reading is up to 5 mm (at 1 m/s) older than the poll on top of its pitch.
    import random

    rng = random.Random(7)
    speed, scan = 1.0, 0.005

    def worst(per_speed_s: float) -> float:
        det = DriftSlipDetector(
            threshold_m=1.0,
            reference_samples=5,
            quantization_m=PITCH,
            quantization_per_speed_s=per_speed_s,
        )
        statistic = 0.0
        for k in range(200):
            now = k * T + rng.uniform(0.0, scan)  # polls drift against the scans
            held_at = math.floor(now / scan) * scan  # the array's last scan
            out = det.update(
                now_s=now,
                leading_m=quantize(0.1 + speed * held_at),
                trailing_m=None,
                belt_position_m=speed * now,
                belt_speed_m_s=speed,
            )
            statistic = max(statistic, out.statistic or 0.0)
        return statistic

    assert worst(scan) == 0.0
    assert worst(0.0) > 0.001  # the hold alone reads as millimetres of drift


def test_a_slow_read_widens_the_quantization_by_the_travel_in_its_uncertainty() -> None:
    # Readings 4 mm off in one poll (a read answered late: the image was taken up to
    # 4 ms from the poll instant at 1 m/s): alarmed unless that uncertainty is declared.
    def statistic(uncertainty_s: float) -> float:
        det = DriftSlipDetector(
            threshold_m=1.0, reference_samples=3, quantization_m=PITCH, settle_samples=0
        )
        out = None
        # the reference readings -2.5, +2.5 and 0 mm pin the band to the single offset 0
        for k, off_m in enumerate((-PITCH / 2, PITCH / 2, 0.0, 0.0, 0.0, 0.0045)):
            belt = 1.0 * k * T
            out = det.update(
                now_s=k * T,
                leading_m=0.1 + belt + off_m,
                trailing_m=None,
                belt_position_m=belt,
                belt_speed_m_s=1.0,
                timing_uncertainty_s=uncertainty_s if k == 5 else 0.0,
            )
        assert out is not None
        assert out.statistic is not None
        return out.statistic

    assert statistic(0.0) == pytest.approx(0.0045 - PITCH / 2)
    assert statistic(0.004) == 0.0  # 2.5 mm + 4 mm of travel each side


def _plant_detector() -> DriftSlipDetector:
    # plant.yaml's slip settings on LAH1
    return DriftSlipDetector(
        threshold_m=0.003,
        reference_samples=5,
        quantization_m=PITCH,
        quantization_per_speed_s=0.005,
        jump_m=0.03,
        settle_samples=1,
        threshold_per_speed_s=0.003,
    )


def _beam_floor(x_m: float) -> float:
    return math.floor(x_m / PITCH + 1e-9) * PITCH


@pytest.mark.parametrize("stand_polls", [5, 7, 9, 11])
def test_an_unconfirmed_edge_that_never_rode_the_belt_is_not_the_reference(
    stand_polls: int,
) -> None:
    # LAH1's leading loop of an empty array has drifted into its first beams: it reads
    # an edge at 25 mm that stands while the belt runs at 0.7 m/s (drift.yaml); then the
    # next bird's front enters and rides the belt.  The standing samples, averaged into
    # the reference, make the riding front a drift; unconfirmed (nothing but the edge
    # says an object is there), they are dropped from it.
    speed = 0.7

    def alarms(unconfirmed: bool) -> list[int]:
        det = _plant_detector()
        out = []
        for k in range(stand_polls + 15):
            belt = speed * k * T
            standing = k < stand_polls
            lead = 0.025 if standing else _beam_floor(0.04 + speed * (k - stand_polls) * T)
            est = det.update(
                now_s=k * T,
                leading_m=lead,
                trailing_m=None,
                belt_position_m=belt,
                belt_speed_m_s=speed,
                leading_unconfirmed=unconfirmed and lead < 0.1,
            )
            if est.slipping:
                out.append(k)
        return out

    assert alarms(False), "the mixed reference should read the riding front as a drift"
    assert alarms(True) == []


def test_an_unconfirmed_edge_stays_one_while_it_rides() -> None:
    # An entering front that rides the belt from the start gets its reference at once,
    # unconfirmed or not, and a slip after it is seen as before.
    speed = 0.3

    def first_alarm(unconfirmed: bool) -> int | None:
        det = _plant_detector()
        for k in range(40):
            belt = speed * k * T
            slip = 0.0 if k < 15 else 0.1 * (k - 15) * T
            lead = _beam_floor(0.01 + belt - slip)
            est = det.update(
                now_s=k * T,
                leading_m=lead,
                trailing_m=None,
                belt_position_m=belt,
                belt_speed_m_s=speed,
                leading_unconfirmed=unconfirmed and lead < 0.1,
            )
            if est.slipping:
                return k
        return None

    assert first_alarm(True) is not None
    assert first_alarm(True) == first_alarm(False)


def test_one_object_waits_for_its_second_edge_before_alarming() -> None:
    # One bird in view: its leading loop drifts (18.75 mm/s) from the start; its rear
    # comes into view at poll 10 and rides the belt.  Until the rear gives a drift the
    # front's alone is not a slip; once it does, it contradicts the front.
    speed = 0.5

    def alarms(same_object: bool) -> list[int]:
        det = _plant_detector()
        out = []
        for k in range(30):
            now = k * T
            belt = speed * now
            lead = _beam_floor(0.06 + belt + 0.01875 * now)
            trail = _beam_floor(belt - 0.14) if k >= 10 else None
            est = det.update(
                now_s=now,
                leading_m=lead,
                trailing_m=trail,
                belt_position_m=belt,
                belt_speed_m_s=speed,
                same_object=same_object,
            )
            if est.slipping:
                out.append(k)
        return out

    assert alarms(True) == []
    assert alarms(False), "two objects' edges are not fused this way: the front alarms"


def _alarms_on_offsets(offsets_m: list[float], belt_speed_m_s: float = 0.3) -> list[int]:
    """The polls a drift detector alarms at for a leading edge at these offsets from a
    belt at ``belt_speed_m_s``."""
    det = DriftSlipDetector(threshold_m=0.006, reference_samples=3)
    alarms = []
    for k, offset_m in enumerate(offsets_m):
        belt = belt_speed_m_s * k * T
        out = det.update(
            now_s=k * T,
            leading_m=offset_m + belt,
            trailing_m=None,
            belt_position_m=belt,
            belt_speed_m_s=belt_speed_m_s,
        )
        if out.slipping:
            alarms.append(k)
    return alarms


@pytest.mark.parametrize("step_m", [0.0155, 0.02, 0.025])
def test_drift_detector_sees_a_short_slip_that_steps_once_and_rides_on(step_m: float) -> None:
    # A slip within one poll (Example 2's broiler released on the platform): the offset
    # steps by more than the suspect step (15 mm) once, then the object rides on where
    # it went. The step is held back a poll and must then be believed, not taken for
    # the object's new normal (a re-reference would never show the slip).
    alarms = _alarms_on_offsets([0.2 + (step_m if k >= 8 else 0.0) for k in range(20)])
    assert alarms, "the slip was never seen"
    assert min(alarms) == 9  # the step held back one poll, then believed


def test_drift_detector_still_drops_a_step_that_goes_back() -> None:
    # one reading 20 mm off, then back where it was: a transient, not a slip
    assert _alarms_on_offsets([0.2 + (0.02 if k == 8 else 0.0) for k in range(20)]) == []
