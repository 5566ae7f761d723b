"""The pure edge checks on hand-made readings: intervals, the LAV pass, the edge monitor,
recurring faults."""

from __future__ import annotations

import pytest

from controller.plausibility import (
    EdgeMonitor,
    Interval,
    LavSample,
    RecurrenceCounter,
    beside_a_plausible_edge,
    lah_offset_interval,
    lav_pass_at_height,
)


def test_lah_intervals_of_a_front_and_a_rear() -> None:
    front = lah_offset_interval(edge_m=0.300, belt_m=0.100, pitch_m=0.005, leading=True)
    assert (front.low_m, front.high_m) == pytest.approx((0.200, 0.205))
    rear = lah_offset_interval(edge_m=0.100, belt_m=0.100, pitch_m=0.005, leading=False)
    assert (rear.low_m, rear.high_m) == pytest.approx((-0.005, 0.0))
    wide = lah_offset_interval(
        edge_m=0.300, belt_m=0.100, pitch_m=0.005, leading=True, spread_m=0.001
    )
    assert (wide.low_m, wide.high_m) == pytest.approx((0.199, 0.206))


def test_interval_gap() -> None:
    a = Interval(low_m=0.0, high_m=0.01)
    assert a.gap_m(Interval(low_m=0.005, high_m=0.02)) == 0.0
    assert a.gap_m(Interval(low_m=0.03, high_m=0.04)) == pytest.approx(0.02)
    assert Interval(low_m=0.03, high_m=0.04).gap_m(a) == pytest.approx(0.02)


def pass_of(
    columns: list[tuple[float | None, float | None]], *, step_m: float = 0.01
) -> list[LavSample]:
    return [LavSample(belt_m=k * step_m, bottom_m=b, top_m=t) for k, (b, t) in enumerate(columns)]


def test_lav_pass_puts_front_and_rear_at_a_height() -> None:
    # belt at 0, 10, ..., 60 mm; columns 1..5 block 0..0.10 m, column 1 only up to 0.04 m
    samples = pass_of(
        [
            (None, None),
            (0.0025, 0.04),
            (0.0025, 0.1),
            (0.0025, 0.1),
            (0.0025, 0.1),
            (0.0025, 0.1),
            (None, None),
        ]
    )
    seen = lav_pass_at_height(samples=samples, height_m=0.05, pitch_m=0.0025, lav_x_m=0.1)
    assert seen is not None
    # at 0.05 m: column 1 neither surely nor maybe covers (0.04 + 0.0025 < 0.05), so the
    # front reached the LAV after belt 10 mm and by 20 mm: offset in [0.08, 0.09]
    assert (seen.front.low_m, seen.front.high_m) == pytest.approx((0.08, 0.09))
    # the rear left after belt 50 mm (last sure) and before 60 mm: offset in [0.04, 0.05]
    assert (seen.rear.low_m, seen.rear.high_m) == pytest.approx((0.04, 0.05))


def test_lav_pass_not_bounded_or_never_at_the_height_gives_nothing() -> None:
    unbounded = pass_of([(0.0025, 0.1), (0.0025, 0.1), (None, None)])
    assert lav_pass_at_height(samples=unbounded, height_m=0.05, pitch_m=0.0025, lav_x_m=0.1) is None
    low = pass_of([(None, None), (0.0025, 0.02), (0.0025, 0.02), (None, None)])
    assert lav_pass_at_height(samples=low, height_m=0.05, pitch_m=0.0025, lav_x_m=0.1) is None


def pair(lah_low: float, lav_low: float) -> tuple[Interval, Interval]:
    return (
        Interval(low_m=lah_low, high_m=lah_low + 0.005),
        Interval(low_m=lav_low, high_m=lav_low + 0.012),
    )


def test_edge_at_the_band_is_plausible_a_hair_over_is_not() -> None:
    monitor = EdgeMonitor(band_m=0.010, polls=3)
    at_band = pair(0.012 + 0.010, 0.0)  # LAH low 22 mm, LAV high 12 mm: 10 mm apart
    for _ in range(5):
        assert not monitor.update(leading_m=0.3, trailing_m=0.1, empty=False, front=at_band)
    over = pair(0.012 + 0.0101, 0.0)
    verdicts = [
        monitor.update(leading_m=0.3, trailing_m=0.1, empty=False, front=over) for _ in range(4)
    ]
    assert verdicts == [False, False, True, True]
    assert monitor.detail is not None
    assert "leading edge 10 mm" in monitor.detail


def test_a_latched_edge_holds_while_not_judged_and_clears_on_its_own_plausible_poll() -> None:
    monitor = EdgeMonitor(band_m=0.010, polls=1)
    assert monitor.update(leading_m=0.3, trailing_m=0.1, empty=False, front=pair(0.05, 0.0))
    # the trailing edge judged plausible does not clear what the leading edge showed
    assert monitor.update(leading_m=0.3, trailing_m=0.1, empty=False, rear=pair(0.0, 0.0))
    assert monitor.update(leading_m=None, trailing_m=None, empty=False)  # not judged
    assert not monitor.update(leading_m=0.3, trailing_m=0.1, empty=False, front=pair(0.0, 0.0))


def test_edge_order_and_the_empty_array() -> None:
    monitor = EdgeMonitor(band_m=0.010, polls=2)
    assert not monitor.update(leading_m=0.20, trailing_m=0.20, empty=False)  # one beam
    assert not monitor.update(leading_m=0.195, trailing_m=0.20, empty=False)
    assert monitor.update(leading_m=0.195, trailing_m=0.20, empty=False)
    assert monitor.update(leading_m=0.30, trailing_m=None, empty=False)  # not judged: held
    assert not monitor.update(leading_m=None, trailing_m=None, empty=True)  # array empty


def test_recurring_episodes_within_the_window() -> None:
    counter = RecurrenceCounter(count=3, window_s=2.0)
    polls = [0.0, 0.04, 0.5, 0.54, 1.0, 1.04, 1.5, 2.4, 3.0, 3.6]
    faulty = {0.0, 0.5, 1.0, 2.4, 3.6}  # three single-poll episodes by 1.0 s, never adjacent
    out = [counter.update(now_s=t, faulty=t in faulty) for t in polls]
    assert out[:4] == [None, None, None, None]
    assert out[4] == 3  # the third episode within 2 s
    assert out[7] == 3  # 0.5, 1.0, 2.4 within (0.4, 2.4]
    assert out[8] is None  # at 3.0 the window (1.0, 3.0] holds only 2.4
    assert out[9] is None


def test_one_long_fault_is_one_episode() -> None:
    counter = RecurrenceCounter(count=3, window_s=2.0)
    assert all(counter.update(now_s=k * 0.04, faulty=True) is None for k in range(40))


def test_after_a_slip_an_edge_is_judged_only_beside_a_plausible_one() -> None:
    lav_front = Interval(low_m=0.10, high_m=0.112)
    lav_rear = Interval(low_m=-0.10, high_m=-0.088)

    def at(low_m: float) -> Interval:
        return Interval(low_m=low_m, high_m=low_m + 0.005)

    front_moved = (at(0.14), lav_front)  # 28 mm beyond the LAV's interval
    front_kept = (at(0.105), lav_front)
    rear_moved = (at(-0.13), lav_rear)
    rear_kept = (at(-0.095), lav_rear)
    band = 0.010
    # one edge moved, the other stayed: the moved one is judged (the one that stayed is
    # not: its own partner is implausible)
    assert beside_a_plausible_edge(front_moved, rear_kept, band_m=band) == (front_moved, None)
    assert beside_a_plausible_edge(front_kept, rear_moved, band_m=band) == (None, rear_moved)
    # neither moved: both are judged (and found plausible)
    assert beside_a_plausible_edge(front_kept, rear_kept, band_m=band) == (front_kept, rear_kept)
    # both moved (a slip): neither is judged
    assert beside_a_plausible_edge(front_moved, rear_moved, band_m=band) == (None, None)
    # the other edge not in view: nothing to tell a slip from a fault with
    assert beside_a_plausible_edge(front_moved, None, band_m=band) == (None, None)
    assert beside_a_plausible_edge(None, rear_moved, band_m=band) == (None, None)
    # within the band the other edge still counts as where the LAV put it
    rear_in_band = (at(lav_rear.low_m - 0.005 - 0.9 * band), lav_rear)
    assert beside_a_plausible_edge(front_moved, rear_in_band, band_m=band)[0] == front_moved
