"""One judge per expectation kind: from a run's facts to a :class:`Judgement` of typed
measurements. A judge never passes on a quantity it could not measure (a measurement of
None fails), and a judgement with no measurement fails.

:data:`JUDGES` maps each expectation kind to its judge; :func:`rig_judgements` are the
rig's own requirements that every run must meet before any of its figures count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rig.evaluate import metrics as m
from rig.evaluate.facts import RunFacts
from rig.evaluate.measurements import Judgement, Measurement, count
from rig.evaluate.stream import stream_judge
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
    TriggerError,
)

# The rig's own real-time bound: beyond it no figure of the run is trustworthy. The plant
# lag is that of the ticker, which records the truth and feeds the input filters between
# events; every Modbus answer and CAN frame is computed at its own instant, and truth is
# recorded there too (a row at each request and each drum frame), whatever the ticker
# does. 5 ms at p99 is an eighth of the 40 ms poll. A single stall of the ticker (the OS
# descheduling the rig on a busy 2-core machine: 75 and 97 ms seen with two runs in
# parallel) only thins the record between events; 200 ms, five polls in which the input
# filters would see no new value between requests, is where it would start to matter.
RIG_LAG_P99_BOUND_S = 0.005
RIG_LAG_MAX_BOUND_S = 0.200


def _seconds(name: str, value: float | None, *, high: float) -> Measurement:
    return Measurement(name=name, unit="s", value=value, high=high)


def slip_detected(e: SlipDetected, facts: RunFacts) -> Judgement:
    """Every true slip (of the named objects) alarmed within ``within_s`` of its onset,
    and no alarm that no slip explains (an alarm that blinks meets every slip at once);
    a run in which no slip happened in truth fails (nothing was shown)."""
    events = [ev for ev in facts.slip_events if e.objects is None or ev.object in e.objects]
    latencies = tuple(ev.latency_s for ev in events)
    measured = [x for x in latencies if x is not None]
    return Judgement(
        kind=e.kind,
        measurements=(
            count("slips", len(events), low=1),
            count("missed", len(latencies) - len(measured), high=0),
            Measurement(
                name="worst_latency",
                unit="s",
                value=max(measured, default=None),
                high=e.within_s,
                values=latencies,
            ),
            _instants("false_alarms", facts.false_alarms_at_s),
        ),
        why=e.why,
        note="" if events else "no slip happened in truth",
    )


def no_false_slip_alarm(e: NoFalseSlipAlarm, facts: RunFacts) -> Judgement:
    alarms = facts.false_alarms_at_s
    return Judgement(
        kind=e.kind,
        measurements=(
            Measurement(
                name="false_alarms", unit="1", value=float(len(alarms)), high=0, values=alarms
            ),
        ),
        why=e.why,
    )


def trigger_error(e: TriggerError, facts: RunFacts) -> Judgement:
    """|front - E_D| at each trigger: at least one trigger, none with nothing on C1 to
    present, p95 and max within limits."""
    errors = [abs(x) for x in facts.trigger_errors_m if x is not None]
    empty = len(facts.trigger_errors_m) - len(errors)
    measurements = [
        count("triggers", len(facts.trigger_errors_m), low=1),
        count("triggers_with_nothing_on_c1", empty, high=0),
    ]
    if e.p95_m is not None:
        measurements.append(
            Measurement(
                name="abs_error_p95",
                unit="m",
                value=m.percentile(errors, 95),
                high=e.p95_m,
                values=facts.trigger_errors_m,
            )
        )
    if e.max_m is not None:
        measurements.append(
            Measurement(
                name="abs_error_max", unit="m", value=max(errors, default=None), high=e.max_m
            )
        )
    return Judgement(kind=e.kind, measurements=tuple(measurements), why=e.why)


def cycle_time(e: CycleTime, facts: RunFacts) -> Judgement:
    errors = [abs(c - e.target_s) for c in facts.cycle_times_s]
    worst = Measurement(
        name="worst_abs_error",
        unit="s",
        value=max(errors, default=None),
        high=e.max_error_s if e.lost_max == 0 else None,
        values=tuple(facts.cycle_times_s),
    )
    measurements = [count("cycles", len(errors), low=1), worst]
    if e.lost_max > 0:
        lost = [i for i, err in enumerate(errors) if err > e.max_error_s]
        # a lost cycle regained is followed by a held one; the last cycle lost is not
        unregained = [i for i in lost if i + 1 >= len(errors) or errors[i + 1] > e.max_error_s]
        held = [err for err in errors if err <= e.max_error_s]
        measurements += [
            count("lost_cycles", len(lost), high=e.lost_max),
            count("lost_not_regained", len(unregained), high=0),
            Measurement(
                name="worst_abs_error_held",
                unit="s",
                value=max(held, default=None),
                high=e.max_error_s,
            ),
        ]
    return Judgement(kind=e.kind, measurements=tuple(measurements), why=e.why)


def c2_pitch(e: C2Pitch, facts: RunFacts) -> Judgement:
    pitches = [p for _, p in facts.c2_pitches]
    told = [p for p in pitches if p is not None]
    errors = [abs(p - e.pitch_m) for p in told]
    return Judgement(
        kind=e.kind,
        measurements=(
            count("pitches", len(pitches), low=1),
            # a pitch that could not be told (a bird gone from C2 before it settled)
            count("pitches_not_told", len(pitches) - len(told), high=0),
            Measurement(
                name="worst_abs_error",
                unit="m",
                value=max(errors, default=None),
                high=e.max_error_m,
                values=tuple(told),
            ),
        ),
        why=e.why,
    )


def all_presented(e: AllPresented, facts: RunFacts) -> Judgement:
    return Judgement(
        kind=e.kind,
        measurements=(count("presented", len(facts.presentations_at_s), low=e.count),),
        why=e.why,
    )


def _instants(name: str, at_s: tuple[float, ...]) -> Measurement:
    """How many instants something owed not to happen did (none allowed)."""
    return Measurement(name=name, unit="1", value=float(len(at_s)), high=0, values=at_s)


def _reaction(
    e: SafeState | SensorFault | Recovery,
    facts: RunFacts,
    *,
    name: str,
    value_s: float | None,
    missing: str,
    owed_not: Sequence[tuple[str, tuple[float, ...], str]] = (),
) -> Judgement:
    """A reaction to the faults, timed (s) and held against ``within_s``; and, for
    each of ``owed_not`` (measurement name, the instants it happened, what it was), a
    count of what it owed not to do, none allowed (the note names the first found)."""
    note = _fault_note(facts, value_s, missing)
    for _, at_s, what in owed_not:
        if at_s and not note:
            note = f"{what} ({at_s[0]:.3f} s)"
    return Judgement(
        kind=e.kind,
        measurements=(
            _seconds(name, value_s, high=e.within_s),
            *(_instants(n, at_s) for n, at_s, _ in owed_not),
        ),
        why=e.why,
        note=note,
    )


def safe_state(e: SafeState, facts: RunFacts) -> Judgement:
    """Its first sign (the lamp, or both conveyors commanded to 0) within ``within_s``
    of the first fault, and the line held stopped on the bus while the lamp shows it and
    until the cause is gone (a lamp over a running line, or a line restarted while the
    fault still acts, is no safe state: rig.evaluate.facts.standing_owed); not shown
    before the first fault."""
    f = facts.faults
    return _reaction(
        e,
        facts,
        name="latency",
        value_s=f.since_first_fault(f.safe_state_at_s),
        missing="no safe state after the first fault",
        owed_not=(
            (
                "conveyor_moving_while_lamp_on",
                f.moving_in_safe_state_at_s,
                "a conveyor moving while the lamp showed the safe state",
            ),
            (
                "released_before_cause_ended",
                f.released_before_cause_ended_at_s,
                "the line moving again before the fault was gone",
            ),
            (
                "shown_before_the_fault",
                f.safe_state_before_fault_at_s,
                "the safe state shown before the first fault",
            ),
        ),
    )


def sensor_fault(e: SensorFault, facts: RunFacts) -> Judgement:
    """The sensor-fault output rises within ``within_s`` of the first fault, and not
    before it (an output that rises with nothing to react to meets any latency)."""
    f = facts.faults
    return _reaction(
        e,
        facts,
        name="latency",
        value_s=f.since_first_fault(f.sensor_fault_at_s),
        missing="no sensor fault raised after the first fault",
        owed_not=(
            (
                "raised_before_the_fault",
                f.sensor_fault_before_fault_at_s,
                "the sensor fault was raised before the first fault",
            ),
        ),
    )


def recovery(e: Recovery, facts: RunFacts) -> Judgement:
    missing = "no recovery after the fault ended"
    return _reaction(e, facts, name="recovery", value_s=facts.faults.recovery_s, missing=missing)


def _fault_note(facts: RunFacts, value: float | None, missing: str) -> str:
    if facts.faults.first_fault_s is None:
        return "no fault was switched on"
    return missing if value is None else ""


def real_time(e: RealTime, facts: RunFacts) -> Judgement:
    """The plant lag; the poll period's median against the controller's configured
    period, and its p99 against its own median (each within ``max_poll_period_error_s``)."""
    periods = facts.timing.poll_periods_s
    target_s = facts.timing.poll_period_target_s
    p50, p99 = m.percentile(periods, 50), m.percentile(periods, 99)
    spread = None if p50 is None or p99 is None else abs(p99 - p50)
    return Judgement(
        kind=e.kind,
        measurements=(
            _seconds("plant_lag_p99", facts.timing.plant_lag_p99_s, high=e.max_plant_lag_s),
            Measurement(
                name="poll_period_p50_minus_configured",
                unit="s",
                value=None if p50 is None else abs(p50 - target_s),
                high=e.max_poll_period_error_s,
                values=(target_s,),
            ),
            Measurement(
                name="poll_period_p99_minus_p50",
                unit="s",
                value=spread,
                high=e.max_poll_period_error_s,
                values=(p50, p99),
            ),
        ),
        why=e.why,
        note=VIRTUAL_TIMING_NOTE if facts.timing.time_mode == "virtual" else "",
    )


def profile_error(e: ProfileError, facts: RunFacts) -> Judgement:
    """Fig. 4: DC-C within the sensor resolution, DC-A growing past DC-C, DC-B after the
    slip within ``dc_b_steady_m`` of the travel the slip lost."""
    prof = facts.profiles.get(e.object)
    a, b, c = ((prof.errors_m.get(k, ()) if prof else ()) for k in ("DC-A", "DC-B", "DC-C"))
    if prof is None or not (a and b and c):
        return Judgement(
            kind=e.kind,
            measurements=(count("lav_columns", 0, low=1),),
            why=e.why,
            note="the LAV saw no object",
        )
    slip_end = max((ev.end_s for ev in facts.slip_events if ev.object == e.object), default=None)
    after = [i for i, t in enumerate(prof.times_s) if slip_end is not None and t > slip_end]
    if not after:
        return Judgement(
            kind=e.kind,
            measurements=(count("columns_after_slip", 0, low=1),),
            why=e.why,
            note="no column imaged after the slip ended",
        )
    c_max = max(c)
    b_tail = [b[i] for i in after]
    return Judgement(
        kind=e.kind,
        measurements=(
            Measurement(name="dc_c_max", unit="m", value=c_max, high=e.dc_c_max_m, values=c),
            # DC-A's last error at least dc_a_growth times DC-C's worst
            Measurement(
                name="dc_a_last_minus_growth_times_dc_c_max",
                unit="m",
                value=a[-1] - e.dc_a_growth * c_max,
                low=0.0,
                values=a,
            ),
            Measurement(
                name="dc_a_growth_after_slip", unit="m", value=a[-1] - a[after[0]], above=0.0
            ),
            Measurement(
                name="dc_b_after_slip_minus_lost_travel_max",
                unit="m",
                value=max(abs(x - prof.lost_travel_m) for x in b_tail),
                high=e.dc_b_steady_m,
                values=tuple(b_tail),
            ),
        ),
        why=e.why,
    )


def platform_identified(e: PlatformIdentified, facts: RunFacts) -> Judgement:
    """m_p and c by log decrement within ``tolerance`` (relative) of the truth."""
    found = facts.platforms.get(e.spring_N_m)
    ident = found.identification if found else None
    if ident is None:
        return Judgement(
            kind=e.kind,
            measurements=(Measurement(name="mass_rel_error", unit="1", value=None),),
            why=e.why,
            note=found.error if found else "no identification",
        )
    dm = ident.mass_kg / e.mass_kg - 1
    dc = ident.damping_N_s_m / e.damping_N_s_m - 1
    return Judgement(
        kind=e.kind,
        measurements=(
            Measurement(
                name="mass_rel_error",
                unit="1",
                value=abs(dm),
                high=e.tolerance,
                values=(ident.mass_kg,),
            ),
            Measurement(
                name="damping_rel_error",
                unit="1",
                value=abs(dc),
                high=e.tolerance,
                values=(ident.damping_N_s_m,),
            ),
        ),
        why=e.why,
    )


def _absolute_statistics(
    name: str,
    unit: str,
    errors: tuple[float | None, ...],
    *,
    mean_max: float | None,
    std_max: float | None,
) -> tuple[Measurement, ...]:
    """Table IV's four figures of |error|: mean and (sample) standard deviation, judged
    against their limits where given, max and min reported. A reading without an error
    (None) leaves every figure unmeasured."""
    if not errors or any(x is None for x in errors) or len(errors) < 2:
        return (Measurement(name=f"{name}_mean", unit=unit, value=None, values=errors),)
    magnitudes = np.abs(np.asarray(errors, dtype=float))
    return (
        Measurement(
            name=f"{name}_mean",
            unit=unit,
            value=float(np.mean(magnitudes)),
            high=mean_max,
            values=errors,
        ),
        Measurement(
            name=f"{name}_std", unit=unit, value=float(np.std(magnitudes, ddof=1)), high=std_max
        ),
        Measurement(name=f"{name}_max", unit=unit, value=float(np.max(magnitudes))),
        Measurement(name=f"{name}_min", unit=unit, value=float(np.min(magnitudes))),
    )


def sensor_accuracy(e: SensorAccuracy, facts: RunFacts) -> Judgement:
    """Table IV: the readings' absolute errors against the truth. The position's constant
    offset (the mean signed error) is judged on its own and removed before its
    statistics; velocity and acceleration are taken as they are."""
    errors = facts.accuracy.get(e.object)
    if errors is None or not errors.position_m:
        return Judgement(
            kind=e.kind,
            measurements=(count("readings", 0, low=e.readings),),
            why=e.why,
            note=f"object {e.object}: no LAH1 reading of it",
        )
    offset = float(np.mean(errors.position_m))
    centred = tuple(x - offset for x in errors.position_m)
    return Judgement(
        kind=e.kind,
        measurements=(
            count("readings", len(errors.position_m), low=e.readings),
            Measurement(
                name="position_offset", unit="m", value=abs(offset), high=e.position_offset_max_m
            ),
            *_absolute_statistics(
                "position",
                "m",
                centred,
                mean_max=e.position_mean_max_m,
                std_max=e.position_std_max_m,
            ),
            *_absolute_statistics(
                "velocity",
                "m/s",
                errors.velocity_m_s,
                mean_max=e.velocity_mean_max_m_s,
                std_max=e.velocity_std_max_m_s,
            ),
            *_absolute_statistics(
                "acceleration",
                "m/s2",
                errors.acceleration_m_s2,
                mean_max=e.acceleration_mean_max_m_s2,
                std_max=e.acceleration_std_max_m_s2,
            ),
        ),
        why=e.why,
    )


JUDGES: dict[str, Callable[[Any, RunFacts], Judgement]] = {
    "slip_detected": slip_detected,
    "no_false_slip_alarm": no_false_slip_alarm,
    "trigger_error": trigger_error,
    "cycle_time": cycle_time,
    "all_presented": all_presented,
    "safe_state": safe_state,
    "sensor_fault": sensor_fault,
    "recovery": recovery,
    "real_time": real_time,
    "profile_error": profile_error,
    "platform_identified": platform_identified,
    "sensor_accuracy": sensor_accuracy,
    "c2_pitch": c2_pitch,
    "stream": stream_judge,
}


VIRTUAL_TIMING_NOTE = (
    "virtual time: the rig kept every participant's time, so the plant lag is zero and the "
    "poll periods are the controller's own schedule; the host's real timing is not "
    "measured (a real-time run is, docs/virtual-time.md)"
)


def judge(expectation: Expectation, facts: RunFacts) -> Judgement:
    return JUDGES[expectation.kind](expectation, facts)


def rig_judgements(facts: RunFacts) -> list[Judgement]:
    """What every run must show before any of its figures count: the rig kept real time
    and the run ran to its end."""
    return [
        Judgement(
            kind="rig_real_time",
            measurements=(
                _seconds("plant_lag_p99", facts.timing.plant_lag_p99_s, high=RIG_LAG_P99_BOUND_S),
                _seconds("plant_lag_max", facts.timing.plant_lag_max_s, high=RIG_LAG_MAX_BOUND_S),
            ),
            why="beyond this bound the rig cannot stand behind the run's numbers",
            note=VIRTUAL_TIMING_NOTE if facts.timing.time_mode == "virtual" else "",
        ),
        Judgement(
            kind="run_complete",
            measurements=(count("complete", int(facts.complete), low=1),),
            note=facts.cut_short_reason,
        ),
    ]


def set_up_failed(error: str) -> Judgement:
    """The run could not be set up, or the rig cut it short: never a pass."""
    return Judgement(kind="run_set_up", measurements=(count("errors", 1, high=0),), note=error)
