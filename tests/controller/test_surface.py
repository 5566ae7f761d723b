"""Surface position from marker edges (Example 2's platform and rods), and slip of an
object against it (slip.surface_reference: lah2)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.config import SurfaceReference
from controller.core import ControllerCore, DriveActuals, PollInputs
from controller.surface import SurfaceTracker
from tests.controller.helpers import image, lah_beam_of, plant_config, watch_slipping

T = 0.04


@given(st.lists(st.floats(-0.06, 0.06), min_size=2, max_size=40))
def test_position_follows_the_markers_while_they_stay_in_view(steps: list[float]) -> None:
    tracker = SurfaceTracker(jump_m=0.1)
    x = 0.0
    start = tracker.update(leading_m=0.45, trailing_m=0.25)
    assert start == 0.0
    for step in steps:
        x += step
        position = tracker.update(leading_m=0.45 + x, trailing_m=0.25 + x)
        assert position == pytest.approx(x, abs=1e-9)
    assert tracker.epoch == 1


def test_one_marker_out_of_range_keeps_the_position_continuous() -> None:
    tracker = SurfaceTracker(jump_m=0.1)
    tracker.update(leading_m=0.45, trailing_m=0.25)
    assert tracker.update(leading_m=None, trailing_m=0.30) == pytest.approx(0.05)
    # the leading marker comes back: tied anew against the trailing one
    assert tracker.update(leading_m=0.52, trailing_m=0.32) == pytest.approx(0.07)
    assert tracker.update(leading_m=0.53, trailing_m=None) == pytest.approx(0.08)
    assert tracker.epoch == 1
    # both gone, then back: continuity is lost, a new epoch starts
    assert tracker.update(leading_m=None, trailing_m=None) is None
    assert tracker.update(leading_m=0.4, trailing_m=0.2) == 0.0
    assert tracker.epoch == 2


def run_platform(
    *,
    slip_m: float,
    frozen_at_s: float | None = None,
    over_s: list[float] | None = None,
    scan_skew_s: float = 0.0,
    polls: int = 40,
) -> list[bool]:
    """Broiler on LAH1 and two rods on LAH2 on an oscillating platform; the broiler
    slips by ``slip_m`` over 0.1 s from t = 0.6 s.  ``frozen_at_s``: the gateway's image
    freezes then (each poll after reads the image of that instant, LAH1 and LAH2 alike).
    ``over_s`` collects the polls whose slip sample was beyond the threshold.
    ``scan_skew_s``: LAH1 shows the broiler as it was this much before the instant LAH2
    shows the rods (the arrays scan on their own clocks)."""
    cfg = plant_config()
    cfg = cfg.model_copy(
        update={
            "slip": cfg.slip.model_copy(update={"surface_reference": SurfaceReference.LAH2}),
            # the hand-made drives below stand still whatever is commanded: no tracking
            "drives": cfg.drives.model_copy(update={"tracking_check": False}),
        }
    )
    core = ControllerCore(config=cfg)
    if over_s is not None:
        # (no public accessor: the unit under test)
        watch_slipping(core._slip["lah1"].detector, over_s)
    alarms = []
    for k in range(polls):
        now = k * T
        taken_s = now if frozen_at_s is None else min(now, frozen_at_s)
        broiler_at_s = taken_s - scan_skew_s
        slip = slip_m * min(1.0, max(0.0, (broiler_at_s - 0.6) / 0.1))
        front = 0.35 + platform_x_m(broiler_at_s) - slip
        rear = front - 0.28
        x = platform_x_m(taken_s)
        rod_down = 0.42 + x
        rod_up = 0.22 + x - 0.006
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(
                    lah1=(lah_beam_of(front), (lah_beam_of(rear) or 0) + 1),
                    lah2=(lah_beam_of(rod_down), (lah_beam_of(rod_up) or 0) + 1),
                ),
                c1=DriveActuals(velocity_m_s=0.0, position_m=0.0),
                c2=DriveActuals(velocity_m_s=0.0, position_m=0.0),
                singulator=DriveActuals(velocity_m_s=0.0, position_m=0.0),
            )
        )
        alarms.append(bool(cmd.output_word & 0b1))
    return alarms


def platform_x_m(t_s: float) -> float:
    """The platform's displacement (m): Example 2's 1.90 Hz, 0.1 m."""
    return 0.1 * math.cos(2 * math.pi * 1.9 * t_s)


def test_no_alarm_while_the_broiler_holds_on_the_platform() -> None:
    assert not any(run_platform(slip_m=0.0))


def test_a_slip_on_the_platform_is_detected() -> None:
    alarms = run_platform(slip_m=0.03)
    assert not any(alarms[:15])  # before the slip (t < 0.6 s)
    assert any(alarms[15:22])  # within about 0.2 s of its start


def test_a_slip_on_the_platform_is_alarmed_at_its_first_sample_beyond_the_threshold() -> None:
    """The surface is read from the same image as the broiler's edges, so a stale image
    cannot show a drift, and the alarm does not wait for a confirming poll.  (Before
    December 2026 it did: a confirming sample taken while the platform ran fast, its
    quantization wide, could fall under the threshold, and Example 2's slip at x0 =
    145 mm was alarmed up to 249 ms after its onset.)"""
    over_s: list[float] = []
    alarms = run_platform(slip_m=0.03, over_s=over_s)
    assert over_s, "the slip was never beyond the threshold"
    first = round(over_s[0] / T)
    assert alarms[first], f"sample {over_s[0]:.2f} s beyond the threshold, alarm not set"
    assert not any(alarms[:first])


@pytest.mark.parametrize("frozen_at_s", [0.412, 0.628, 0.852])
def test_an_image_frozen_since_the_previous_poll_raises_no_alarm_on_the_platform(
    frozen_at_s: float,
) -> None:
    """The gateway freezes between two polls and answers with the image of then from the
    next poll on: the broiler's edges and the rods that give the surface are as old as
    each other, so no drift shows and no alarm may be raised, although a fresh surface
    would put the stale edges beyond the threshold (measured here)."""
    freeze_poll = math.ceil(frozen_at_s / T)
    lag_m = abs(platform_x_m(freeze_poll * T) - platform_x_m(frozen_at_s))
    assert lag_m > 0.01  # beyond the threshold and the quantization at that speed
    assert not any(run_platform(slip_m=0.0, frozen_at_s=frozen_at_s))


def test_a_slip_that_ended_clears_its_alarm_with_the_arrays_scans_apart() -> None:
    """The broiler slips 14 mm and rides on, displaced; LAH1 shows it 5 ms after the
    instant LAH2 shows the rods, so each drift carries an error in proportion to the
    platform's speed at its poll (up to 6 mm at its 1.19 m/s).  Drifts read near the
    turning points differ from the one read at speed by more than the threshold alone:
    that is the error, not growth, and the
    alarm must clear one hold after the slip (with the threshold alone as the growth
    asked for, it was renewed to the end of the run here; docs/controller.md, "How it
    works").  At other skews the error can still renew the hold once."""
    alarms = run_platform(slip_m=0.014, scan_skew_s=-0.005, polls=75)
    lit_s = [k * T for k, on in enumerate(alarms) if on]
    assert lit_s, "slip not detected"
    assert 0.6 <= lit_s[0] <= 0.8
    hold_s = plant_config().slip.alarm_hold_s
    # the slip ends at 0.7 s; the last drift of it is read a couple of polls later
    assert lit_s[-1] <= 0.7 + hold_s + 3 * T
    assert not alarms[-1]
