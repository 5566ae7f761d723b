"""StaleImageMonitor on hand-made images: what repeats, when it is judged, the latch."""

from __future__ import annotations

from controller.plausibility import StaleImageMonitor

T = 0.04


def feed(
    monitor: StaleImageMonitor, images: list[list[int]], *, expected: bool = True
) -> list[bool]:
    return [
        monitor.update(now_s=k * T, image=img, motion_expected=expected).stale
        for k, img in enumerate(images)
    ]


def test_an_image_unchanged_for_stale_after_s_while_motion_is_expected_is_stale() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2)
    # poll 0 live, polls 1..6 repeat it: unchanged since poll 0, 0.2 s at poll 5
    stale = feed(monitor, [[1, 2, 3]] * 7)
    assert stale == [False, False, False, False, False, True, True]


def test_a_hair_under_the_time_is_not_stale() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2 + 0.001)
    assert not any(feed(monitor, [[7, 7]] * 6))  # 0.2 s unchanged, limit 0.201 s


def test_nothing_in_view_or_belt_stopped_is_not_judged() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2)
    assert not any(feed(monitor, [[0, 0, 0]] * 50, expected=False))


def test_any_word_changing_restarts_the_count_and_clears_the_latch() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2)
    images = [[5, 9]] * 7 + [[5, 10]] + [[5, 10]] * 2
    stale = feed(monitor, images)
    assert stale[5]
    assert stale[6]
    assert stale[7:] == [False, False, False]


def test_once_stale_it_holds_while_the_belt_stops_until_the_image_changes() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2)
    feed(monitor, [[3]] * 6)
    assert monitor.stale
    # the safe state stops the belt: motion is no longer expected, the image still repeats
    held = [monitor.update(now_s=1.0 + k * T, image=[3], motion_expected=False) for k in range(10)]
    assert all(v.stale and v.repeated for v in held)
    assert not monitor.update(now_s=2.0, image=[4], motion_expected=False).stale


def test_judging_starts_when_motion_is_first_expected() -> None:
    monitor = StaleImageMonitor(stale_after_s=0.2)
    verdicts = [
        monitor.update(now_s=k * T, image=[1], motion_expected=k >= 10).stale for k in range(20)
    ]
    # unchanged since poll 0, but judged only from poll 10 (counted from poll 9): stale at 14
    assert verdicts.index(True) == 14
