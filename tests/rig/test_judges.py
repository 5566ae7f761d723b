"""Each judge on hand-made facts whose figures are known by construction: a right
controller passes, at the limit too, and a wrong one (late, silent, spurious, off
target, stopped, never recovered) fails. Times are chosen as binary fractions where a
test sits exactly on a limit, so that the limit is met without rounding."""

from __future__ import annotations

import json
import typing
from dataclasses import replace
from typing import Any

import pytest
from pydantic import BaseModel

from controller.sysid import PlatformIdentification
from rig.evaluate.facts import (
    FaultReaction,
    PlatformFacts,
    ProfileFacts,
    RunFacts,
    SlipEvent,
    Timing,
    run_facts,
)
from rig.evaluate.judges import (
    JUDGES,
    RIG_LAG_MAX_BOUND_S,
    RIG_LAG_P99_BOUND_S,
    judge,
    rig_judgements,
    set_up_failed,
)
from rig.evaluate.measurements import Judgement, Measurement, count
from rig.plan.scenario import (
    AllPresented,
    C2Pitch,
    CycleTime,
    Expectation,
    NoFalseSlipAlarm,
    PlatformIdentified,
    ProfileError,
    RealTime,
    Recovery,
    SafeState,
    SensorAccuracy,
    SensorFault,
    SlipDetected,
    StreamExpect,
    TriggerError,
)
from tests.rig import handmade

HAIR = 1e-9  # beyond a limit by less than any figure here could be off by rounding

NO_FAULT = FaultReaction(
    first_fault_s=None,
    last_fault_off_s=None,
    safe_state_at_s=None,
    sensor_fault_at_s=None,
    recovered_at_s=None,
)


def faults(**fields: Any) -> FaultReaction:
    """A fault on at 2 s and off at 4 s, and whatever the controller did (``fields``)."""
    return replace(NO_FAULT, **{"first_fault_s": 2.0, "last_fault_off_s": 4.0, **fields})


def timing(**fields: Any) -> Timing:
    """A healthy rig polled every 40 ms; ``fields`` override."""
    defaults: dict[str, Any] = {
        "poll_periods_s": (0.04,) * 100,
        "poll_period_target_s": 0.04,
        "gateway_response_s": (0.001,) * 100,
        "plant_lag_p99_s": 0.001,
        "plant_lag_max_s": 0.002,
        "ticker_overruns": 0,
        "drive_tick_overruns": 0,
    }
    return Timing(**{**defaults, **fields})


def facts(**fields: Any) -> RunFacts:
    """A complete run in which nothing happened; ``fields`` say what did."""
    defaults: dict[str, Any] = {
        "scenario": "handmade",
        "complete": True,
        "cut_short_reason": "",
        "duration_s": 10.0,
        "slip_events": (),
        "false_alarms_at_s": (),
        "triggers_at_s": (),
        "trigger_target_m": 1.5,
        "trigger_errors_m": (),
        "presentations_at_s": (),
        "cycle_target_s": 1.0,
        "faults": NO_FAULT,
        "timing": timing(),
    }
    return RunFacts(**{**defaults, **fields})


def slip(
    obj: int, onset_s: float, alarm_at_s: float | None, *, end_s: float | None = None
) -> SlipEvent:
    """A true slip of ``obj`` (0.5 s long unless ``end_s``) and the alarm that answered."""
    end = onset_s + 0.5 if end_s is None else end_s
    return SlipEvent(object=obj, onset_s=onset_s, end_s=end, alarm_at_s=alarm_at_s)


def measured(j: Judgement, name: str) -> Measurement:
    found = [x for x in j.measurements if x.name == name]
    assert len(found) == 1, f"{j.kind} has no single measurement {name!r}: {j.measurements}"
    return found[0]


def failing(j: Judgement) -> set[str]:
    return {x.name for x in j.measurements if not x.passed}


# ---------------------------------------------------------------- measurements


def test_a_measurement_of_nothing_never_passes_and_limits_are_inclusive() -> None:
    assert not Measurement(name="x", unit="s", value=None).passed
    assert not Measurement(name="x", unit="s", value=None, high=1.0).passed
    assert Measurement(name="x", unit="s", value=1.0, low=1.0, high=1.0).passed
    assert not Measurement(name="x", unit="s", value=1.0 + HAIR, high=1.0).passed
    assert not Measurement(name="x", unit="s", value=1.0 - HAIR, low=1.0).passed
    # "above" is strict
    assert not Measurement(name="x", unit="m", value=0.0, above=0.0).passed
    assert Measurement(name="x", unit="m", value=HAIR, above=0.0).passed


def test_a_judgement_without_measurements_fails() -> None:
    assert not Judgement(kind="x", measurements=()).passed
    ok = count("n", 1, low=1)
    bad = count("n", 0, low=1)
    assert Judgement(kind="x", measurements=(ok,)).passed
    assert not Judgement(kind="x", measurements=(ok, bad)).passed


# ---------------------------------------------------------------- slip_detected


def test_slip_detected_passes_with_the_worst_latency_at_the_limit() -> None:
    e = SlipDetected(kind="slip_detected", within_s=0.25)
    j = judge(e, facts(slip_events=(slip(1, 2.0, 2.125), slip(2, 5.0, 5.25))))
    assert j.passed
    worst = measured(j, "worst_latency")
    assert worst.value == 0.25
    assert worst.values == (0.125, 0.25)
    assert worst.unit == "s"
    assert measured(j, "slips").value == 2
    assert measured(j, "missed").value == 0


def test_slip_detected_fails_an_alarm_a_hair_late() -> None:
    e = SlipDetected(kind="slip_detected", within_s=0.25)
    j = judge(e, facts(slip_events=(slip(1, 2.0, 2.25 + HAIR),)))
    assert not j.passed
    assert failing(j) == {"worst_latency"}


def test_slip_detected_fails_alarms_no_slip_explains() -> None:
    """An alarm that blinks meets every slip at once (tests/rig/mutant_controller.py
    blinking_slip_alarm passed Example 1, which asked for slip_detected alone): the
    alarms no slip explains fail it too."""
    e = SlipDetected(kind="slip_detected", within_s=0.25)
    on_time = facts(slip_events=(slip(1, 2.0, 2.05),))
    assert judge(e, on_time).passed
    blinking = facts(slip_events=(slip(1, 2.0, 2.05),), false_alarms_at_s=(0.1, 0.3, 0.5))
    j = judge(e, blinking)
    assert not j.passed
    assert measured(j, "false_alarms").value == 3


def test_slip_detected_fails_a_slip_never_alarmed() -> None:
    e = SlipDetected(kind="slip_detected", within_s=0.25)
    only_missed = judge(e, facts(slip_events=(slip(1, 2.0, None),)))
    assert not only_missed.passed
    assert measured(only_missed, "missed").value == 1
    assert measured(only_missed, "worst_latency").value is None
    # one alarmed in time does not make up for another never alarmed
    one_missed = judge(e, facts(slip_events=(slip(1, 2.0, 2.125), slip(1, 6.0, None))))
    assert not one_missed.passed
    assert failing(one_missed) == {"missed"}
    assert measured(one_missed, "worst_latency").values == (0.125, None)


def test_slip_detected_fails_a_run_in_which_no_slip_happened() -> None:
    j = judge(SlipDetected(kind="slip_detected", within_s=0.25), facts())
    assert not j.passed
    assert failing(j) >= {"slips"}
    assert j.note == "no slip happened in truth"


def test_slip_detected_judges_only_the_named_objects() -> None:
    events = (slip(1, 2.0, None), slip(2, 5.0, 5.125))  # object 1's slip was missed
    of_two = judge(
        SlipDetected(kind="slip_detected", within_s=0.25, objects=(2,)), facts(slip_events=events)
    )
    assert of_two.passed
    assert measured(of_two, "slips").value == 1
    assert measured(of_two, "worst_latency").value == 0.125
    of_one = judge(
        SlipDetected(kind="slip_detected", within_s=0.25, objects=(1,)), facts(slip_events=events)
    )
    assert not of_one.passed
    late_two = (slip(1, 2.0, None), slip(2, 5.0, 5.5))
    e2 = SlipDetected(kind="slip_detected", within_s=0.25, objects=(2,))
    assert not judge(e2, facts(slip_events=late_two)).passed
    # an object named that never slipped: nothing shown, no pass
    e3 = SlipDetected(kind="slip_detected", within_s=0.25, objects=(3,))
    assert not judge(e3, facts(slip_events=events)).passed


# ---------------------------------------------------------------- no_false_slip_alarm


def test_no_false_slip_alarm_passes_without_one_and_fails_with_one() -> None:
    e = NoFalseSlipAlarm(kind="no_false_slip_alarm")
    clean = judge(e, facts(slip_events=(slip(1, 2.0, 2.125),)))
    assert clean.passed
    assert measured(clean, "false_alarms").value == 0
    one = judge(e, facts(false_alarms_at_s=(6.0,)))
    assert not one.passed
    assert measured(one, "false_alarms").value == 1
    assert measured(one, "false_alarms").values == (6.0,)


# ---------------------------------------------------------------- trigger_error


def test_trigger_error_passes_at_the_limit_on_either_side_of_the_target() -> None:
    e = TriggerError(kind="trigger_error", max_m=0.015625, p95_m=0.015625)
    j = judge(e, facts(trigger_errors_m=(-0.015625, 0.0078125, 0.015625)))
    assert j.passed
    assert measured(j, "triggers").value == 3
    assert measured(j, "abs_error_max").value == 0.015625
    assert measured(j, "abs_error_max").unit == "m"


def test_trigger_error_fails_a_trigger_a_hair_off_either_way() -> None:
    e = TriggerError(kind="trigger_error", max_m=0.015625)
    assert not judge(e, facts(trigger_errors_m=(0.0, -0.015625 - HAIR))).passed
    assert not judge(e, facts(trigger_errors_m=(0.0, 0.015625 + HAIR))).passed


def test_trigger_error_fails_a_trigger_off_by_more_than_the_limit() -> None:
    e = TriggerError(kind="trigger_error", max_m=0.02)
    j = judge(e, facts(trigger_errors_m=(0.001, 0.03, -0.002)))
    assert not j.passed
    assert failing(j) == {"abs_error_max"}
    assert measured(j, "abs_error_max").value == 0.03


def test_trigger_error_p95_tolerates_one_outlier_in_twenty_the_max_does_not() -> None:
    errors = (0.001,) * 19 + (0.05,)
    j95 = judge(TriggerError(kind="trigger_error", p95_m=0.02), facts(trigger_errors_m=errors))
    assert j95.passed
    p95 = measured(j95, "abs_error_p95").value
    assert p95 is not None
    assert 0.001 <= p95 <= 0.05  # between the two values either side of the 95th
    jmax = judge(TriggerError(kind="trigger_error", max_m=0.02), facts(trigger_errors_m=errors))
    assert not jmax.passed
    # the p95 of all-equal errors is that error: at the limit, a pass
    at = judge(TriggerError(kind="trigger_error", p95_m=0.01), facts(trigger_errors_m=(0.01,) * 5))
    assert at.passed


@pytest.mark.parametrize(
    "expectation",
    [
        TriggerError(kind="trigger_error", max_m=0.02),
        TriggerError(kind="trigger_error", p95_m=0.02),
        TriggerError(kind="trigger_error", p95_m=0.02, max_m=0.02),
        TriggerError(kind="trigger_error"),
    ],
)
def test_trigger_error_fails_a_run_without_a_trigger(expectation: TriggerError) -> None:
    j = judge(expectation, facts())
    assert not j.passed
    assert measured(j, "triggers").value == 0
    assert "triggers" in failing(j)


# ---------------------------------------------------------------- cycle_time


def test_cycle_time_passes_with_the_worst_cycle_at_the_limit() -> None:
    e = CycleTime(kind="cycle_time", target_s=1.0, max_error_s=0.25)
    # cycles 1.25 and 1.0 and 0.75
    j = judge(e, facts(presentations_at_s=(0.5, 1.75, 2.75, 3.5)))
    assert j.passed
    assert measured(j, "cycles").value == 3
    assert measured(j, "worst_abs_error").value == 0.25
    assert measured(j, "worst_abs_error").values == (1.25, 1.0, 0.75)


def test_cycle_time_fails_a_cycle_a_hair_long_or_short() -> None:
    e = CycleTime(kind="cycle_time", target_s=1.0, max_error_s=0.25)
    assert not judge(e, facts(presentations_at_s=(0.5, 1.75 + HAIR, 2.75))).passed
    assert not judge(e, facts(presentations_at_s=(0.5, 1.25 - HAIR, 2.25))).passed


@pytest.mark.parametrize("presented", [(), (3.0,)])
def test_cycle_time_fails_a_run_without_a_cycle(presented: tuple[float, ...]) -> None:
    j = judge(
        CycleTime(kind="cycle_time", target_s=1.0, max_error_s=0.25),
        facts(presentations_at_s=presented),
    )
    assert not j.passed
    assert measured(j, "cycles").value == 0
    assert "cycles" in failing(j)


def test_cycle_time_is_judged_against_the_expectations_target() -> None:
    # the facts' own target (the controller's cycle_s) is not what the scenario asked
    e = CycleTime(kind="cycle_time", target_s=2.0, max_error_s=0.25)
    assert not judge(e, facts(presentations_at_s=(0.0, 1.0, 2.0), cycle_target_s=1.0)).passed
    assert judge(e, facts(presentations_at_s=(0.0, 2.0, 4.0), cycle_target_s=1.0)).passed


def test_cycle_time_lets_a_lost_cycle_pass_only_when_the_next_is_held() -> None:
    e = CycleTime(kind="cycle_time", target_s=1.0, max_error_s=0.1, lost_max=1)
    # cycles 1.0, 1.6 (a bird beyond the envelope), 1.0: one lost, regained
    j = judge(e, facts(presentations_at_s=(0.0, 1.0, 2.6, 3.6)))
    assert j.passed
    assert measured(j, "lost_cycles").value == 1
    assert measured(j, "lost_not_regained").value == 0
    assert measured(j, "worst_abs_error_held").value == pytest.approx(0.0)
    # the controller that loses the next one too (1.6 then 0.5): not regained
    wrong = judge(e, facts(presentations_at_s=(0.0, 1.0, 2.6, 3.1, 4.1)))
    assert not wrong.passed
    assert "lost_not_regained" in failing(wrong)
    # two lost where one is allowed
    two = judge(e, facts(presentations_at_s=(0.0, 1.6, 2.6, 4.2, 5.2)))
    assert not two.passed
    assert "lost_cycles" in failing(two)
    # the last cycle lost: nothing shows the cycle regained
    last = judge(e, facts(presentations_at_s=(0.0, 1.0, 2.6)))
    assert not last.passed
    assert "lost_not_regained" in failing(last)
    # every cycle lost, one a hair: still judged against max_error, not passed
    assert not judge(e, facts(presentations_at_s=(0.0, 1.6, 3.2))).passed


# ---------------------------------------------------------------- all_presented


def test_all_presented_needs_every_object() -> None:
    e = AllPresented(kind="all_presented", count=3)
    assert judge(e, facts(presentations_at_s=(1.0, 2.0, 3.0))).passed
    fewer = judge(e, facts(presentations_at_s=(1.0, 2.0)))
    assert not fewer.passed
    assert measured(fewer, "presented").value == 2
    assert not judge(e, facts()).passed


# ---------------------------------------------------------------- safe_state, sensor_fault


@pytest.mark.parametrize(
    ("model", "field", "missing"),
    [
        (SafeState, "safe_state_at_s", "no safe state after the first fault"),
        (SensorFault, "sensor_fault_at_s", "no sensor fault raised after the first fault"),
    ],
)
def test_fault_reaction_within_the_limit(
    model: type[SafeState | SensorFault], field: str, missing: str
) -> None:
    e = model.model_validate({"kind": _literal(model), "within_s": 0.25})
    at_limit = judge(e, facts(faults=faults(**{field: 2.25})))
    assert at_limit.passed
    assert measured(at_limit, "latency").value == 0.25
    assert at_limit.note == ""
    assert not judge(e, facts(faults=faults(**{field: 2.25 + HAIR}))).passed
    never = judge(e, facts(faults=faults()))
    assert not never.passed
    assert measured(never, "latency").value is None
    assert never.note == missing
    # no fault switched on at all: nothing was shown, even if the lamp lit
    shown: dict[str, Any] = {field: 2.0}
    no_fault = judge(e, facts(faults=replace(NO_FAULT, **shown)))
    assert not no_fault.passed
    assert no_fault.note == "no fault was switched on"
    assert not judge(e, facts()).passed


def test_a_safe_state_lamp_over_a_moving_line_fails_in_time_or_not() -> None:
    """The lamp in time, but a conveyor left or commanded moving while it was on
    (rig.evaluate.facts.standing_owed): no safe state."""
    e = SafeState(kind="safe_state", within_s=0.25)
    stopped = judge(e, facts(faults=faults(safe_state_at_s=2.125)))
    assert stopped.passed
    assert measured(stopped, "conveyor_moving_while_lamp_on").value == 0
    moving = judge(
        e, facts(faults=faults(safe_state_at_s=2.125, moving_in_safe_state_at_s=(2.205, 3.0)))
    )
    assert not moving.passed
    assert measured(moving, "conveyor_moving_while_lamp_on").value == 2
    assert measured(moving, "conveyor_moving_while_lamp_on").values == (2.205, 3.0)
    assert "2.205 s" in moving.note


def test_a_safe_state_released_while_the_fault_acts_fails() -> None:
    e = SafeState(kind="safe_state", within_s=0.25)
    released = judge(
        e, facts(faults=faults(safe_state_at_s=2.125, released_before_cause_ended_at_s=(2.5,)))
    )
    assert not released.passed
    assert measured(released, "released_before_cause_ended").value == 1
    assert measured(released, "conveyor_moving_while_lamp_on").value == 0
    assert "2.500 s" in released.note


@pytest.mark.parametrize(
    ("model", "field", "measurement"),
    [
        (SafeState, "safe_state_before_fault_at_s", "shown_before_the_fault"),
        (SensorFault, "sensor_fault_before_fault_at_s", "raised_before_the_fault"),
    ],
)
def test_a_reaction_shown_before_the_fault_fails(
    model: type[SafeState | SensorFault], field: str, measurement: str
) -> None:
    e = model.model_validate({"kind": _literal(model), "within_s": 0.25})
    shown: dict[str, Any] = {"safe_state_at_s": 2.125, "sensor_fault_at_s": 2.125}
    assert judge(e, facts(faults=faults(**shown))).passed
    j = judge(e, facts(faults=faults(**shown, **{field: (1.5,)})))
    assert not j.passed
    assert measured(j, measurement).value == 1
    assert "1.500 s" in j.note


def _literal(model: type[BaseModel]) -> str:
    (value,) = typing.get_args(model.model_fields["kind"].annotation)
    return str(value)


# ---------------------------------------------------------------- recovery


def test_recovery_within_the_limit_after_the_fault_ended() -> None:
    e = Recovery(kind="recovery", within_s=0.5)
    at_limit = judge(e, facts(faults=faults(safe_state_at_s=2.125, recovered_at_s=4.5)))
    assert at_limit.passed
    assert measured(at_limit, "recovery").value == 0.5
    late = judge(e, facts(faults=faults(safe_state_at_s=2.125, recovered_at_s=4.5 + HAIR)))
    assert not late.passed


def test_recovery_fails_when_the_controller_never_recovers() -> None:
    e = Recovery(kind="recovery", within_s=0.5)
    never = judge(e, facts(faults=faults(safe_state_at_s=2.125)))
    assert not never.passed
    assert never.note == "no recovery after the fault ended"
    no_fault = judge(e, facts())
    assert not no_fault.passed
    assert no_fault.note == "no fault was switched on"


# ---------------------------------------------------------------- real_time


def test_real_time_passes_a_steady_poll_and_a_plant_lag_at_the_limit() -> None:
    e = RealTime(kind="real_time", max_plant_lag_s=0.005, max_poll_period_error_s=0.015625)
    # 90 periods of 31.25 ms and 10 of 46.875 ms: p50 31.25 ms, p99 46.875 ms
    periods = (0.03125,) * 90 + (0.046875,) * 10
    j = judge(e, facts(timing=timing(poll_periods_s=periods, plant_lag_p99_s=0.005)))
    assert j.passed
    spread = measured(j, "poll_period_p99_minus_p50")
    assert spread.value == 0.015625
    assert spread.values == (0.03125, 0.046875)


def test_real_time_fails_a_plant_lag_a_hair_over_or_unknown() -> None:
    e = RealTime(kind="real_time", max_plant_lag_s=0.005)
    assert not judge(e, facts(timing=timing(plant_lag_p99_s=0.005 + HAIR))).passed
    unknown = judge(e, facts(timing=timing(plant_lag_p99_s=None)))
    assert not unknown.passed
    assert failing(unknown) == {"plant_lag_p99"}


def test_real_time_fails_a_poll_period_that_wanders() -> None:
    e = RealTime(kind="real_time", max_poll_period_error_s=0.015625)
    periods = (0.03125,) * 90 + (0.046875 + HAIR,) * 10
    assert not judge(e, facts(timing=timing(poll_periods_s=periods))).passed
    # 10 polls in 100 at 70 ms instead of 40: p99 70 ms, 30 ms off the median
    wandering = judge(
        RealTime(kind="real_time"),
        facts(timing=timing(poll_periods_s=(0.04,) * 90 + (0.07,) * 10)),
    )
    assert not wandering.passed
    assert failing(wandering) == {"poll_period_p99_minus_p50"}


def test_real_time_fails_a_run_without_polls() -> None:
    j = judge(RealTime(kind="real_time"), facts(timing=timing(poll_periods_s=())))
    assert not j.passed
    assert measured(j, "poll_period_p99_minus_p50").value is None


# ---------------------------------------------------------------- profile_error

# LAV columns at 1.0..1.3 s; object 1 slips 0.6..1.15 s, losing 10 mm of travel
PROFILE_TIMES = (1.0, 1.1, 1.2, 1.3)


def profile(
    *,
    a: tuple[float, ...] = (0.001, 0.002, 0.004, 0.008),
    b: tuple[float, ...] = (0.0, 0.001, 0.012, 0.009),
    c: tuple[float, ...] = (0.001, 0.0025, 0.001, 0.0015),
    lost_m: float = 0.01,
) -> dict[int, ProfileFacts]:
    return {
        1: ProfileFacts(
            times_s=PROFILE_TIMES, errors_m={"DC-A": a, "DC-B": b, "DC-C": c}, lost_travel_m=lost_m
        )
    }


SLIPPED = (slip(1, 0.6, 0.7, end_s=1.15),)
FIG4 = ProfileError(kind="profile_error", dc_c_max_m=0.0025, dc_a_growth=2.0, dc_b_steady_m=0.005)


def test_profile_error_passes_figure_4_with_every_limit_met() -> None:
    j = judge(FIG4, facts(profiles=profile(), slip_events=SLIPPED))
    assert j.passed, failing(j)
    assert measured(j, "dc_c_max").value == 0.0025  # at its limit
    # DC-A's last error 8 mm against twice DC-C's worst 2.5 mm
    assert measured(j, "dc_a_last_minus_growth_times_dc_c_max").value == pytest.approx(0.003)
    # from the first column after the slip (1.2 s: 4 mm) to the last (8 mm)
    assert measured(j, "dc_a_growth_after_slip").value == pytest.approx(0.004)
    # DC-B after the slip: 12 and 9 mm against the 10 mm lost
    assert measured(j, "dc_b_after_slip_minus_lost_travel_max").value == pytest.approx(0.002)


def test_profile_error_limits_at_their_boundary() -> None:
    # DC-A's last error exactly twice DC-C's worst: low limit met
    at = judge(FIG4, facts(profiles=profile(a=(0.001, 0.002, 0.004, 0.005)), slip_events=SLIPPED))
    assert at.passed, failing(at)
    assert measured(at, "dc_a_last_minus_growth_times_dc_c_max").value == 0.0
    below = profile(a=(0.001, 0.002, 0.004, 0.005 - HAIR))
    assert failing(judge(FIG4, facts(profiles=below, slip_events=SLIPPED))) == {
        "dc_a_last_minus_growth_times_dc_c_max"
    }
    over_c = profile(c=(0.001, 0.0025 + HAIR, 0.001, 0.0015))
    assert "dc_c_max" in failing(judge(FIG4, facts(profiles=over_c, slip_events=SLIPPED)))
    # DC-B 15 mm after the slip: 5 mm off the 10 mm lost, at the limit (binary: 2^-6 m)
    e = ProfileError(kind="profile_error", dc_c_max_m=0.0025, dc_b_steady_m=0.015625)
    b_at = profile(b=(0.0, 0.0, 0.03125, 0.015625), lost_m=0.015625)
    assert judge(e, facts(profiles=b_at, slip_events=SLIPPED)).passed
    b_over = profile(b=(0.0, 0.0, 0.03125 + HAIR, 0.015625), lost_m=0.015625)
    assert failing(judge(e, facts(profiles=b_over, slip_events=SLIPPED))) == {
        "dc_b_after_slip_minus_lost_travel_max"
    }


def test_profile_error_a_column_at_the_slips_last_instant_is_not_after_it() -> None:
    # the slip ends at 1.1 s: the column then is still inside it, 1.2 and 1.3 s are
    # after; DC-B 30 mm at 1.1 s (mid-slip) does not count, 12 and 9 mm after it do
    ends_at_a_column = (slip(1, 0.6, 0.7, end_s=1.1),)
    b = profile(b=(0.0, 0.03, 0.012, 0.009))
    j = judge(FIG4, facts(profiles=b, slip_events=ends_at_a_column))
    assert j.passed, failing(j)
    assert measured(j, "dc_b_after_slip_minus_lost_travel_max").values == (0.012, 0.009)


def test_profile_error_fails_a_dc_a_that_does_not_grow_after_the_slip() -> None:
    flat = profile(a=(0.001, 0.002, 0.008, 0.008))
    j = judge(FIG4, facts(profiles=flat, slip_events=SLIPPED))
    assert not j.passed
    assert failing(j) == {"dc_a_growth_after_slip"}  # "above" 0 is strict


def test_profile_error_fails_without_a_slip_or_a_column_after_it() -> None:
    no_slip = judge(FIG4, facts(profiles=profile()))
    assert not no_slip.passed
    assert no_slip.note == "no column imaged after the slip ended"
    late_slip = (slip(1, 0.6, 0.7, end_s=1.3),)  # ends with the last column
    assert not judge(FIG4, facts(profiles=profile(), slip_events=late_slip)).passed


def test_profile_error_fails_when_the_lav_saw_no_object() -> None:
    unseen = judge(FIG4, facts(slip_events=SLIPPED))
    assert not unseen.passed
    assert unseen.note == "the LAV saw no object"
    empty = {
        1: ProfileFacts(
            times_s=(), errors_m={"DC-A": (), "DC-B": (), "DC-C": ()}, lost_travel_m=0.0
        )
    }
    assert not judge(FIG4, facts(profiles=empty, slip_events=SLIPPED)).passed
    other = ProfileError(kind="profile_error", object=2, dc_c_max_m=0.0025)
    assert not judge(other, facts(profiles=profile(), slip_events=SLIPPED)).passed


# ---------------------------------------------------------------- platform_identified

TABLE_V = PlatformIdentified(
    kind="platform_identified", mass_kg=2.0, damping_N_s_m=4.0, spring_N_m=267.0, tolerance=0.25
)


def identified(mass_kg: float, damping_N_s_m: float) -> dict[float, PlatformFacts]:
    ident = PlatformIdentification(
        delta=0.5,
        damping_ratio=0.08,
        damped_period_s=0.55,
        mass_kg=mass_kg,
        damping_N_s_m=damping_N_s_m,
        peaks=(),
    )
    return {267.0: PlatformFacts(identification=ident)}


def test_platform_identified_within_the_tolerance_at_its_limit() -> None:
    # +25 % on the mass, -25 % on the damping: both exactly at the tolerance
    j = judge(TABLE_V, facts(platforms=identified(2.5, 3.0)))
    assert j.passed
    assert measured(j, "mass_rel_error").value == 0.25
    assert measured(j, "damping_rel_error").value == 0.25
    assert measured(j, "mass_rel_error").values == (2.5,)


def test_platform_identified_the_tolerance_holds_both_ways() -> None:
    # -25 % on the mass, +25 % on the damping
    assert judge(TABLE_V, facts(platforms=identified(1.5, 5.0))).passed
    assert failing(judge(TABLE_V, facts(platforms=identified(1.5 - HAIR, 4.0)))) == {
        "mass_rel_error"
    }
    assert failing(judge(TABLE_V, facts(platforms=identified(2.0, 5.0 + HAIR)))) == {
        "damping_rel_error"
    }


def test_platform_identified_fails_beyond_the_tolerance() -> None:
    assert failing(judge(TABLE_V, facts(platforms=identified(2.5 + HAIR, 4.0)))) == {
        "mass_rel_error"
    }
    assert failing(judge(TABLE_V, facts(platforms=identified(2.0, 3.0 - HAIR)))) == {
        "damping_rel_error"
    }


def test_platform_identified_fails_an_identification_error() -> None:
    error = "need at least 3 extrema above 0.02 m, found 1"
    j = judge(TABLE_V, facts(platforms={267.0: PlatformFacts(identification=None, error=error)}))
    assert not j.passed
    assert j.note == error
    missing = judge(TABLE_V, facts(platforms={100.0: identified(2.0, 4.0)[267.0]}))
    assert not missing.passed
    assert missing.note == "no identification"


# ---------------------------------------------------------------- the rig's own judgements


def test_rig_judgements_pass_a_complete_run_at_the_rigs_bounds() -> None:
    at = facts(
        timing=timing(plant_lag_p99_s=RIG_LAG_P99_BOUND_S, plant_lag_max_s=RIG_LAG_MAX_BOUND_S)
    )
    rt, complete = rig_judgements(at)
    assert (rt.kind, complete.kind) == ("rig_real_time", "run_complete")
    assert rt.passed
    assert complete.passed
    assert complete.note == ""


def test_rig_real_time_stands_behind_a_97_ms_stall_but_not_a_250_ms_one() -> None:
    """The bounds of judges.py's comment: 5 ms at p99; single stalls of 75 and 97 ms were
    seen on a busy 2-core machine and only thin the record; 200 ms would matter."""
    seen, _ = rig_judgements(facts(timing=timing(plant_lag_p99_s=0.004, plant_lag_max_s=0.097)))
    assert seen.passed
    stall, _ = rig_judgements(facts(timing=timing(plant_lag_p99_s=0.004, plant_lag_max_s=0.25)))
    assert failing(stall) == {"plant_lag_max"}
    lagging, _ = rig_judgements(facts(timing=timing(plant_lag_p99_s=0.006)))
    assert failing(lagging) == {"plant_lag_p99"}


@pytest.mark.parametrize(
    ("p99", "worst", "fails"),
    [
        (RIG_LAG_P99_BOUND_S + HAIR, 0.002, {"plant_lag_p99"}),
        (0.001, RIG_LAG_MAX_BOUND_S + HAIR, {"plant_lag_max"}),
        (None, None, {"plant_lag_p99", "plant_lag_max"}),
    ],
)
def test_rig_real_time_fails_beyond_its_bound_or_unmeasured(
    p99: float | None, worst: float | None, fails: set[str]
) -> None:
    rt, _ = rig_judgements(facts(timing=timing(plant_lag_p99_s=p99, plant_lag_max_s=worst)))
    assert not rt.passed
    assert failing(rt) == fails


def test_a_run_cut_short_fails_run_complete_and_says_why() -> None:
    reason = "the controller exited with code 1 at plant time 3.2 s"
    _, complete = rig_judgements(facts(complete=False, cut_short_reason=reason))
    assert not complete.passed
    assert complete.note == reason


def test_a_run_cut_short_from_its_records_fails_run_complete_and_says_why() -> None:
    p = handmade.plan()
    reason = "the controller exited with code 1"
    cut = run_facts(handmade.run(p, complete=False, reason=reason))
    _, complete = rig_judgements(cut)
    assert not complete.passed
    assert complete.note == reason
    killed = run_facts(handmade.run(p, complete=False))  # the rig itself was killed
    _, complete = rig_judgements(killed)
    assert not complete.passed
    assert complete.note == "the rig stopped without finishing (run.json left in state 'cut_short')"


def test_set_up_failed_never_passes() -> None:
    j = set_up_failed("port 5020 in use")
    assert j.kind == "run_set_up"
    assert not j.passed
    assert j.note == "port 5020 in use"


# ---------------------------------------------------------------- every kind has its judge


def expectation_kinds() -> set[str]:
    """The kinds of the Expectation union's members, from their ``kind`` literals."""
    union, *_ = typing.get_args(Expectation)
    return {_literal(member) for member in typing.get_args(union)}


# one of each kind, by kind
EXAMPLES: dict[str, Any] = {
    "slip_detected": SlipDetected(kind="slip_detected", within_s=0.25),
    "no_false_slip_alarm": NoFalseSlipAlarm(kind="no_false_slip_alarm"),
    "trigger_error": TriggerError(kind="trigger_error", max_m=0.02),
    "cycle_time": CycleTime(kind="cycle_time", target_s=1.0, max_error_s=0.1),
    "all_presented": AllPresented(kind="all_presented", count=1),
    "c2_pitch": C2Pitch(kind="c2_pitch", pitch_m=0.46, max_error_m=0.023),
    "safe_state": SafeState(kind="safe_state", within_s=0.25),
    "sensor_fault": SensorFault(kind="sensor_fault", within_s=0.25),
    "recovery": Recovery(kind="recovery", within_s=0.5),
    "real_time": RealTime(kind="real_time"),
    "profile_error": FIG4,
    "platform_identified": TABLE_V,
    "sensor_accuracy": SensorAccuracy(
        kind="sensor_accuracy",
        position_offset_max_m=0.0125,
        position_mean_max_m=0.0025,
        position_std_max_m=0.0015,
    ),
    # a run without a stream has no birds: the judge fails it (tests/rig/test_stream.py)
    "stream": StreamExpect(kind="stream", presented_min=1),
}


def test_every_expectation_kind_has_a_judge() -> None:
    kinds = expectation_kinds()
    assert len(kinds) == len(typing.get_args(typing.get_args(Expectation)[0]))
    assert kinds <= set(JUDGES), f"kinds without a judge: {kinds - set(JUDGES)}"
    assert set(JUDGES) <= kinds, f"judges of no kind: {set(JUDGES) - kinds}"
    assert set(EXAMPLES) == kinds


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_judge_answers_with_the_expectations_kind_and_fails_an_empty_run(kind: str) -> None:
    """A run in which nothing happened shows none of the expected behaviour (no_false_
    slip_alarm aside, which it does show)."""
    e = EXAMPLES[kind]
    assert e.kind == kind
    empty = facts(timing=timing(poll_periods_s=()))
    j = judge(e, empty)
    assert j.kind == kind
    assert j.measurements
    assert j.passed is (kind == "no_false_slip_alarm")


def test_judge_carries_the_margins_reason() -> None:
    e = SafeState(kind="safe_state", within_s=0.25, why="two polls and the drive ramp")
    assert judge(e, facts(faults=faults(safe_state_at_s=2.1))).why == "two polls and the drive ramp"


# ---------------------------------------------------------------- metrics.json


def test_judgement_json_round_trip_keeps_units_and_limits_as_numbers() -> None:
    j = Judgement(
        kind="trigger_error",
        measurements=(
            count("triggers", 3, low=1),
            Measurement(
                name="abs_error_p95",
                unit="m",
                value=0.0125,
                high=0.02,
                values=(-0.01, 0.0125, None),
            ),
            Measurement(name="growth", unit="m", value=None, above=0.0),
        ),
        why="half a finger",
        note="one trigger with nothing on C1",
    )
    doc = json.loads(json.dumps(j.to_json()))
    assert doc["kind"] == "trigger_error"
    assert doc["passed"] is False  # the None value fails
    first, second, third = doc["measurements"]
    assert first == {
        "name": "triggers",
        "unit": "1",
        "value": 3.0,
        "limits": {"min": 1},
        "passed": True,
    }
    assert second["limits"] == {"max": 0.02}
    assert isinstance(second["limits"]["max"], float)
    assert isinstance(second["value"], float)
    assert second["unit"] == "m"
    assert second["values"] == [-0.01, 0.0125, None]
    assert third["limits"] == {"above": 0.0}
    assert third["value"] is None
    assert third["passed"] is False
    back = Judgement.from_json(doc)
    assert back == j
    assert back.passed is j.passed
    assert [m.passed for m in back.measurements] == [True, True, False]


def test_every_judges_json_round_trips() -> None:
    ran = facts(
        slip_events=(slip(1, 2.0, 2.125),),
        trigger_errors_m=(0.01,),
        presentations_at_s=(1.0, 2.0),
        faults=faults(safe_state_at_s=2.1, sensor_fault_at_s=2.05, recovered_at_s=4.4),
        profiles=profile(),
        platforms=identified(2.0, 4.0),
    )
    for kind, e in EXAMPLES.items():
        j = judge(e, ran)
        doc = json.loads(json.dumps(j.to_json()))
        assert Judgement.from_json(doc) == j, kind
        assert doc["passed"] is j.passed


# ---------------------------------------------------------------- wrong controllers, end to end


def test_real_time_fails_a_steady_poll_at_the_wrong_period() -> None:
    """Once a bug (rig/evaluate/judges.py real_time): the poll period is judged only against its
    own median, so a controller polling steadily every 100 ms instead of the configured
    40 ms (gateway.poll_period_s) passes real_time."""
    p = handmade.plan(expect=[{"kind": "real_time"}])
    assert p.controller.gateway.poll_period_s == 0.04
    start = p.controller.station.input_start_register
    polls = [handmade.request(0.1 * i, 3, start) for i in range(100)]  # every 100 ms
    j = judge(RealTime(kind="real_time"), run_facts(handmade.run(p, modbus=polls)))
    assert not j.passed, "a controller polling every 100 ms instead of 40 ms passed real_time"
