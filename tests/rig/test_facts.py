"""Facts from hand-made records and truth, every figure known by construction: the
fault reaction from the lamps and the conveyor commands, slips and alarms, trigger
errors, polls and presentations. Records are on the rig clock (plant time + 100 s);
times are binary fractions where a test compares them exactly."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from rig.evaluate.facts import (
    SlipEvent,
    fault_reaction,
    output_bit,
    poll_instants,
    presentations,
    run_facts,
    slip_facts,
    timing,
    trigger_errors,
    true_slips,
)
from rig.evaluate.judges import judge, rig_judgements
from rig.evaluate.loaded import RunData
from rig.plan.plan import PLANT_X_ORIGIN_M, RunPlan
from rig.plan.scenario import NoFalseSlipAlarm, SlipDetected, TriggerError
from rig.records.schema import (
    STOP_REQUESTED,
    CanRecord,
    FaultEvent,
    ModbusRecord,
    OutputChange,
    RunEvent,
)
from tests.rig import handmade

ONE = {"objects": [{"x0_m": 0.9}]}
TWO = {"objects": [{"x0_m": 0.9}, {"gap_m": 0.1}]}


def lamp(the_plan: RunPlan, at_s: float, value: bool) -> OutputChange:
    """The safe-state lamp (station.safe_state_bit; the default station's DO slot carries
    bits 0..3 as its channels 0..3)."""
    bit = the_plan.controller.station.safe_state_bit
    assert bit is not None
    return handmade.output(at_s, bit, value)


def conveyors(
    the_plan: RunPlan, at_s: float, c1_mm_s: int | None, c2_mm_s: int | None
) -> list[CanRecord]:
    """Target velocities to C1 and C2 (None: no frame to that one), in the plan's layout."""
    cfg = the_plan.controller.can
    frames = []
    for node, v in ((cfg.c1_node_id, c1_mm_s), (cfg.c2_node_id, c2_mm_s)):
        if v is not None:
            frames.append(handmade.velocity(at_s, node, v, configure_pdos=cfg.configure_pdos))
    return frames


def fault_on_2_off_4() -> list[FaultEvent]:
    return [handmade.fault(2.0, "on"), handmade.fault(4.0, "off")]


# ---------------------------------------------------------------- fault_reaction


def test_a_safe_state_lamp_rising_after_the_fault_gives_the_latency() -> None:
    p = handmade.plan()
    outputs = [lamp(p, 1.0, True), lamp(p, 1.5, False), lamp(p, 2.125, True)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=outputs))
    assert f.first_fault_s == 2.0
    assert f.last_fault_off_s == 4.0
    assert f.safe_state_at_s == 2.125
    assert f.since_first_fault(f.safe_state_at_s) == 0.125


def test_a_lamp_on_before_the_fault_that_never_rose_after_it_is_no_reaction() -> None:
    p = handmade.plan()
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=[lamp(p, 1.0, True)]))
    assert f.first_fault_s == 2.0
    assert f.safe_state_at_s is None
    assert f.safe_state_before_fault_at_s == (1.0,)


def test_a_reaction_shown_before_the_fault_is_kept_apart() -> None:
    """An output that blinks meets any latency: its rises before the first fault are
    what tells it from a reaction."""
    p = handmade.plan()
    bit = p.controller.station.sensor_fault_bit
    blinks = [handmade.output(t / 2, bit, k % 2 == 0) for k, t in enumerate(range(1, 12))]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=blinks))
    assert f.sensor_fault_at_s == 2.5
    assert f.sensor_fault_before_fault_at_s == (0.5, 1.5)
    # before plant time 0 the controller may be starting up in its safe state
    start_up = [lamp(p, -0.5, True), lamp(p, -0.25, False)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=start_up))
    assert f.safe_state_before_fault_at_s == ()


def test_other_channels_are_not_the_safe_state_lamp() -> None:
    p = handmade.plan()
    s = p.controller.station
    others = [handmade.output(2.125, bit, True) for bit in (s.slip_alarm_bit, s.running_bit)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=others))
    assert f.safe_state_at_s is None


@pytest.mark.parametrize("configure_pdos", [True, False], ids=["controller_pdos", "eds_pdos"])
def test_both_conveyors_commanded_to_zero_on_the_bus_count_as_safe_state(
    configure_pdos: bool,
) -> None:
    p = handmade.plan(configure_pdos=configure_pdos)
    frames = [
        *conveyors(p, 0.5, 300, 460),
        *conveyors(p, 2.25, 0, None),
        *conveyors(p, 2.5, None, 0),  # both at 0 from here
    ]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), can=frames))
    assert f.safe_state_at_s == 2.5


def test_one_conveyor_stopped_is_not_the_safe_state() -> None:
    p = handmade.plan()
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.25, 0, None)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), can=frames))
    assert f.safe_state_at_s is None


def test_conveyor_stops_are_read_in_the_plans_pdo_layout_only() -> None:
    # EDS-layout frames (RPDO2) on a run whose controller mapped its own PDOs carry no
    # target velocity: no stop
    p = handmade.plan(configure_pdos=True)
    cfg = p.controller.can
    frames = [
        handmade.velocity(at, node, v, configure_pdos=False)
        for at, v in ((0.5, 300), (2.25, 0))
        for node in (cfg.c1_node_id, cfg.c2_node_id)
    ]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), can=frames))
    assert f.safe_state_at_s is None


def test_conveyors_stopped_before_the_fault_are_no_reaction_to_it() -> None:
    p = handmade.plan()
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 1.0, 0, 0)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), can=frames))
    assert f.safe_state_at_s is None


def test_the_safe_state_is_the_earlier_of_the_lamp_and_the_stop() -> None:
    p = handmade.plan()
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.25, 0, 0)]
    data = handmade.run(p, faults=fault_on_2_off_4(), can=frames, outputs=[lamp(p, 2.375, True)])
    assert fault_reaction(data).safe_state_at_s == 2.25
    data = handmade.run(p, faults=fault_on_2_off_4(), can=frames, outputs=[lamp(p, 2.125, True)])
    assert fault_reaction(data).safe_state_at_s == 2.125


def safe_then(p: RunPlan, *after: OutputChange | list[CanRecord]) -> RunData:
    """Running, a fault 2..4 s, the lamp on and both conveyors stopped at 2.125 s, then
    ``after`` (lamp changes, conveyor frames)."""
    outputs = [lamp(p, 2.125, True)]
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.125, 0, 0)]
    for x in after:
        if isinstance(x, OutputChange):
            outputs.append(x)
        else:
            frames.extend(x)
    return handmade.run(p, faults=fault_on_2_off_4(), outputs=outputs, can=frames)


def test_recovery_is_the_lamp_falling_and_the_line_restarting_whichever_is_later() -> None:
    p = handmade.plan()
    restart_last = fault_reaction(safe_then(p, lamp(p, 4.5, False), conveyors(p, 4.75, 300, 460)))
    assert restart_last.safe_state_at_s == 2.125
    assert restart_last.recovered_at_s == 4.75
    assert restart_last.recovery_s == 0.75
    lamp_last = fault_reaction(safe_then(p, conveyors(p, 4.25, 300, 460), lamp(p, 4.5, False)))
    assert lamp_last.recovered_at_s == 4.5
    assert lamp_last.recovery_s == 0.5


def test_recovery_never_when_nothing_changes_after_the_fault_ends() -> None:
    p = handmade.plan()
    assert fault_reaction(safe_then(p)).recovered_at_s is None
    # the lamp off and the conveyors going while the fault is still on: not a recovery
    early = fault_reaction(safe_then(p, lamp(p, 3.0, False), conveyors(p, 3.0, 300, 460)))
    assert early.recovered_at_s is None
    assert early.recovery_s is None


def test_recovery_without_a_conveyor_restart_is_no_recovery() -> None:
    """Once a bug (rig/evaluate/facts.py fault_reaction, _latest): recovery takes the latest of
    the signs *found*, so the lamp falling after the fault's end is a recovery even when
    both conveyors stay commanded to 0 for the rest of the run."""
    p = handmade.plan()
    f = fault_reaction(safe_then(p, lamp(p, 4.5, False)))
    assert f.recovered_at_s is None, "the conveyors never restarted, yet the line 'recovered'"


def test_one_conveyor_started_alone_is_no_recovery() -> None:
    """Once a hole (tests/rig/mutant_controller.py restarts_c1_only): a restart of
    either conveyor was the line restarting, so a controller that brought C1 back and
    left C2 standing recovered in every fault scenario."""
    p = handmade.plan()
    c1_only = fault_reaction(safe_then(p, lamp(p, 4.5, False), conveyors(p, 4.5, 300, None)))
    assert c1_only.recovered_at_s is None
    both = fault_reaction(
        safe_then(
            p, lamp(p, 4.5, False), conveyors(p, 4.5, 300, None), conveyors(p, 4.625, None, 460)
        )
    )
    assert both.recovered_at_s == 4.625


def test_recovery_with_the_safe_state_lamp_still_on_is_no_recovery() -> None:
    """Once a bug (rig/evaluate/facts.py fault_reaction, _latest): a conveyor restarting after
    the fault's end is a recovery even when the safe-state lamp stays on."""
    p = handmade.plan()
    f = fault_reaction(safe_then(p, conveyors(p, 4.5, 300, 460)))
    assert f.recovered_at_s is None, "the safe-state lamp stayed on, yet the line 'recovered'"


def test_a_fault_without_an_end_recovers_after_the_safe_state() -> None:
    p = handmade.plan()
    outputs = [lamp(p, 2.125, True), lamp(p, 3.0, False)]
    frames = [
        *conveyors(p, 0.5, 300, 460),
        *conveyors(p, 2.25, 0, 0),
        *conveyors(p, 3.25, 300, 460),
    ]
    f = fault_reaction(
        handmade.run(p, faults=[handmade.fault(2.0, "on")], outputs=outputs, can=frames)
    )
    assert f.safe_state_at_s == 2.125
    assert f.last_fault_off_s == 2.125  # the fault ended by itself: from the safe state on
    assert f.recovered_at_s == 3.25


# ---------------------------------------------------------------- the line stopped under the lamp
# The lamp rises at 2.125 s and falls at 4.5 s; the check runs two poll periods (80 ms)
# inside both ends: 2.205 .. 4.42 s.


def lamp_episode(p: RunPlan, *frames: list[CanRecord], bus_off: bool = False) -> RunData:
    """Running at 300/460 mm/s, a fault 2..4 s, the lamp on 2.125..4.5 s, and ``frames``."""
    outputs = [lamp(p, 2.125, True), lamp(p, 4.5, False)]
    can = [*conveyors(p, 0.5, 300, 460)]
    for f in frames:
        can.extend(f)
    return handmade.run(p, faults=fault_on_2_off_4(), outputs=outputs, can=can)


def test_the_line_stopped_under_the_lamp_is_the_safe_state() -> None:
    p = handmade.plan()
    f = fault_reaction(lamp_episode(p, conveyors(p, 2.125, 0, 0), conveyors(p, 4.5, 300, 460)))
    assert f.safe_state_at_s == 2.125
    assert f.moving_in_safe_state_at_s == ()


def test_a_lamp_over_a_running_line_is_no_safe_state() -> None:
    """A controller that lights the lamp and leaves both conveyors at their line speeds
    (tests/rig/mutant_controller.py lamp_only): the lamp alone used to pass."""
    p = handmade.plan()
    f = fault_reaction(lamp_episode(p, conveyors(p, 2.125, 300, 460), conveyors(p, 3.0, 300, 460)))
    assert f.safe_state_at_s == 2.125  # the lamp is the first sign, as before
    assert f.moving_in_safe_state_at_s == (2.205, 3.0)


def test_one_conveyor_left_running_is_no_safe_state() -> None:
    p = handmade.plan()
    f = fault_reaction(lamp_episode(p, conveyors(p, 2.125, 0, 460)))
    assert f.moving_in_safe_state_at_s == (2.205,)


def test_a_conveyor_restarted_while_the_lamp_is_on_is_no_safe_state() -> None:
    p = handmade.plan()
    f = fault_reaction(lamp_episode(p, conveyors(p, 2.125, 0, 0), conveyors(p, 3.5, None, 100)))
    assert f.moving_in_safe_state_at_s == (3.5,)


def test_a_controller_that_falls_silent_under_the_lamp_leaves_the_line_running() -> None:
    """No frame after the lamp: the drives go on at the last target they were sent."""
    p = handmade.plan()
    assert fault_reaction(lamp_episode(p)).moving_in_safe_state_at_s == (2.205,)


def test_the_stop_may_come_within_two_polls_of_the_lamp_and_the_restart_as_it_falls() -> None:
    p = handmade.plan()
    f = fault_reaction(lamp_episode(p, conveyors(p, 2.1875, 0, 0), conveyors(p, 4.4375, 300, 460)))
    assert f.moving_in_safe_state_at_s == ()
    late = fault_reaction(lamp_episode(p, conveyors(p, 2.25, 0, 0)))
    assert late.moving_in_safe_state_at_s == (2.205,)


def test_a_conveyor_taken_out_of_operation_enabled_stands_whatever_its_target() -> None:
    import struct

    p = handmade.plan()
    cfg = p.controller.can
    for word in (0x0007, 0x0006, 0x000B, 0x010F):  # disable operation, shutdown, quick stop, halt
        frames = [
            handmade.can(2.125, 0x200 + node, struct.pack("<Hi", word, 300))
            for node in (cfg.c1_node_id, cfg.c2_node_id)
        ]
        assert fault_reaction(lamp_episode(p, frames)).moving_in_safe_state_at_s == (), hex(word)


def test_while_the_bus_is_off_the_stop_is_owed_from_its_return() -> None:
    """bus_off 2.0 .. 3.0 s: no frame can reach the drives; the stop sent once the bus is
    back (3.0 s) is in time, and a controller that then sends its line speeds is not."""
    p = handmade.plan(faults=[{"kind": "bus_off", "off_s": 1.0, "at_s": 2.0}])
    stopped = fault_reaction(lamp_episode(p, conveyors(p, 3.0, 0, 0)))
    assert stopped.moving_in_safe_state_at_s == ()
    running = fault_reaction(lamp_episode(p, conveyors(p, 3.0, 300, 460)))
    assert running.moving_in_safe_state_at_s == (3.08,)
    # without the bus-off the same stop at 3.0 s is late
    p_up = handmade.plan()
    late = fault_reaction(lamp_episode(p_up, conveyors(p_up, 3.0, 0, 0)))
    assert late.moving_in_safe_state_at_s == (2.205,)


def test_a_line_run_again_before_the_fault_ends_is_no_safe_state() -> None:
    """Once a hole (tests/rig/mutant_controller.py early_release): lamp and stop for
    a moment, then the lamp off and the line running again while the fault (2..4 s)
    still acts; the lamp check alone passed it."""
    p = handmade.plan(
        faults=[{"kind": "wire_break", "signal": "lah1_leading", "at_s": 2.0, "duration_s": 2.0}]
    )
    outputs = [lamp(p, 2.125, True), lamp(p, 2.5, False)]
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.125, 0, 0), *conveyors(p, 2.5, 300, 0)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=outputs, can=frames))
    assert f.moving_in_safe_state_at_s == ()
    assert f.released_before_cause_ended_at_s == (2.5,)
    # the same restart after the fault's end is the recovery
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.125, 0, 0), *conveyors(p, 4.0, 300, 0)]
    outputs = [lamp(p, 2.125, True), lamp(p, 4.0, False)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=outputs, can=frames))
    assert f.released_before_cause_ended_at_s == ()


def test_a_fault_that_stays_holds_the_safe_state_to_the_end_of_the_run() -> None:
    p = handmade.plan(faults=[{"kind": "wire_break", "signal": "lah1_leading", "at_s": 2.0}])
    outputs = [lamp(p, 2.125, True), lamp(p, 6.0, False)]
    frames = [
        *conveyors(p, 0.5, 300, 460),
        *conveyors(p, 2.125, 0, 0),
        *conveyors(p, 6.0, 300, 460),
    ]
    f = fault_reaction(
        handmade.run(p, faults=[handmade.fault(2.0, "on")], outputs=outputs, can=frames)
    )
    assert f.released_before_cause_ended_at_s == (6.0,)


def test_the_line_stands_while_a_conveyor_reports_fault() -> None:
    """A trip has no end in the schedule: it lasts until the controller resets the
    drive, which its statusword (FAULT, bit 3) shows on the bus."""
    import struct

    p = handmade.plan(faults=[{"kind": "drive_trip", "node": 1, "at_s": 2.0}])
    c1 = p.controller.can.c1_node_id
    fault_on = handmade.can(2.0, 0x180 + c1, struct.pack("<Hi", 0x0008, 0))
    fault_off = handmade.can(3.5, 0x180 + c1, struct.pack("<Hi", 0x0040, 0))
    early = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.04, 0, 0), *conveyors(p, 3.0, 0, 460)]
    f = fault_reaction(
        handmade.run(
            p,
            faults=[handmade.fault(2.0, "on")],
            outputs=[lamp(p, 2.04, True), lamp(p, 3.0, False)],
            can=[fault_on, fault_off, *early],
        )
    )
    assert f.released_before_cause_ended_at_s == (3.0,)
    after_reset = [*early[:-2], *conveyors(p, 3.6, 300, 460)]
    f = fault_reaction(
        handmade.run(
            p,
            faults=[handmade.fault(2.0, "on")],
            outputs=[lamp(p, 2.04, True), lamp(p, 3.6, False)],
            can=[fault_on, fault_off, *after_reset],
        )
    )
    assert f.released_before_cause_ended_at_s == ()


def test_several_faults_run_from_the_first_start_to_the_last_end() -> None:
    p = handmade.plan()
    events = [
        handmade.fault(2.0, "on", index=0),
        handmade.fault(3.0, "off", index=0),
        handmade.fault(5.0, "on", index=1),
        handmade.fault(6.0, "off", index=1),
    ]
    f = fault_reaction(handmade.run(p, faults=events))
    assert (f.first_fault_s, f.last_fault_off_s) == (2.0, 6.0)


def test_a_sensor_fault_lamp_rising_after_the_fault() -> None:
    p = handmade.plan()
    bit = p.controller.station.sensor_fault_bit
    rises = [handmade.output(2.0625, bit, True)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=rises))
    assert f.sensor_fault_at_s == 2.0625
    already = [handmade.output(1.0, bit, True)]
    f = fault_reaction(handmade.run(p, faults=fault_on_2_off_4(), outputs=already))
    assert f.sensor_fault_at_s is None


def test_a_run_without_fault_events_has_no_fault_reaction() -> None:
    p = handmade.plan()
    s = p.controller.station
    outputs = [lamp(p, 2.125, True), handmade.output(2.125, s.sensor_fault_bit, True)]
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 2.25, 0, 0), *conveyors(p, 4, 300, 460)]
    f = fault_reaction(handmade.run(p, outputs=outputs, can=frames))
    assert f.first_fault_s is None
    assert f.last_fault_off_s is None
    assert f.safe_state_at_s is None
    assert f.sensor_fault_at_s is None
    assert f.recovered_at_s is None
    assert f.recovery_s is None


def test_output_bit_follows_one_channel() -> None:
    p = handmade.plan()
    s = p.controller.station
    outputs = [
        handmade.output(1.0, s.slip_alarm_bit, True),
        handmade.output(1.0, s.running_bit, True),
        handmade.output(1.5, s.slip_alarm_bit, False),
    ]
    data = handmade.run(p, outputs=outputs)
    assert output_bit(data, s.slip_alarm_bit) == [(1.0, True), (1.5, False)]
    assert output_bit(data, None) == []


def test_an_output_bit_is_its_do_slots_channel_and_one_beyond_them_never_changes() -> None:
    """Once a bug (rig/evaluate/facts.py output_bit): the channel is ``bit % 4`` and the slot is
    ignored. A controller configured with ``station.safe_state_bit: 4`` (valid: 0..15) has
    no safe-state lamp on the default station (one 4DO slot, bits 0..3), yet the slip
    alarm (bit 0, channel 0) rising after the fault is taken for its safe state."""
    p = handmade.plan_with_controller({"station": {"safe_state_bit": 4}})
    assert p.controller.station.safe_state_bit == 4
    alarm = handmade.output(2.25, p.controller.station.slip_alarm_bit, True)
    data = handmade.run(p, faults=fault_on_2_off_4(), outputs=[alarm])
    assert output_bit(data, 4) == [], "the slip alarm's channel read as output bit 4"
    assert fault_reaction(data).safe_state_at_s is None


# ---------------------------------------------------------------- slips and alarms

T = np.arange(1001) / 100.0  # 0 .. 10 s every 10 ms


def during(*spans: tuple[float, float]) -> np.ndarray:
    """1 at the samples of T inside any [start, end] (inclusive), else 0."""
    flags = np.zeros(len(T))
    for start, end in spans:
        flags[(start <= T) & (end >= T)] = 1
    return flags


def alarm(p: RunPlan, *changes: tuple[float, bool]) -> list[OutputChange]:
    return [handmade.output(at, p.controller.station.slip_alarm_bit, v) for at, v in changes]


def slips_of(
    p: RunPlan, outputs: Sequence[OutputChange] = (), **columns: np.ndarray
) -> tuple[tuple[SlipEvent, ...], tuple[float, ...]]:
    return slip_facts(handmade.run(p, outputs=outputs, trace=handmade.truth(p, T, **columns)))


def test_a_slip_answered_by_the_alarm_is_a_detection() -> None:
    p = handmade.plan(plant=TWO)
    events, false = slips_of(
        p, alarm(p, (2.125, True), (3.5, False)), obj1_slipping=during((2.0, 2.5))
    )
    assert events == (SlipEvent(object=1, onset_s=2.0, end_s=2.5, alarm_at_s=2.125),)
    assert events[0].latency_s == 0.125
    assert false == ()


def test_an_alarm_already_on_at_the_onset_detects_it_at_once() -> None:
    p = handmade.plan(plant=TWO)
    events, false = slips_of(
        p,
        alarm(p, (2.125, True), (3.5, False)),
        obj1_slipping=during((2.0, 2.5)),
        obj2_slipping=during((2.75, 3.0)),  # the alarm is still on for object 1's slip
    )
    assert events == (
        SlipEvent(object=1, onset_s=2.0, end_s=2.5, alarm_at_s=2.125),
        SlipEvent(object=2, onset_s=2.75, end_s=3.0, alarm_at_s=2.75),
    )
    assert events[1].latency_s == 0.0
    assert false == ()


def test_a_slip_no_alarm_answered_is_missed() -> None:
    p = handmade.plan(plant=TWO)
    events, false = slips_of(
        p,
        alarm(p, (2.125, True), (3.5, False)),
        obj1_slipping=during((2.0, 2.5), (6.0, 6.5)),
    )
    assert [(e.onset_s, e.alarm_at_s) for e in events] == [(2.0, 2.125), (6.0, None)]
    assert events[1].latency_s is None
    assert false == ()


def test_an_alarm_no_slip_explains_is_false() -> None:
    p = handmade.plan(plant=TWO)
    events, false = slips_of(
        p,
        alarm(p, (2.125, True), (3.5, False), (8.0, True), (8.5, False)),
        obj1_slipping=during((2.0, 2.5)),
    )
    assert [e.alarm_at_s for e in events] == [2.125]
    assert false == (8.0,)
    # an alarm the whole run long, from before any slip: false too
    _, false = slips_of(p, alarm(p, (0.0, True)), obj1_slipping=during((2.0, 2.5)))
    assert false == (0.0,)


def test_an_alarm_within_hold_s_after_the_slip_ends_is_that_slips() -> None:
    p = handmade.plan(plant=TWO)
    assert p.alarm_hold_s == 0.5  # the default: the slip 2.0..2.5 s is answered until 3.0 s
    events, false = slips_of(
        p, alarm(p, (2.875, True), (3.5, False)), obj1_slipping=during((2.0, 2.5))
    )
    assert [e.alarm_at_s for e in events] == [2.875]
    assert false == ()
    # beyond the hold: missed, and the alarm false
    events, false = slips_of(
        p, alarm(p, (3.125, True), (3.5, False)), obj1_slipping=during((2.0, 2.5))
    )
    assert [e.alarm_at_s for e in events] == [None]
    assert false == (3.125,)


def test_the_hold_is_the_scenarios() -> None:
    p = handmade.plan(plant=TWO, expect=[{"kind": "no_false_slip_alarm", "hold_s": 0.25}])
    events, false = slips_of(
        p, alarm(p, (2.875, True), (3.5, False)), obj1_slipping=during((2.0, 2.5))
    )
    assert [e.alarm_at_s for e in events] == [None]
    assert false == (2.875,)


def test_a_slip_shorter_than_a_poll_is_not_an_event() -> None:
    p = handmade.plan(plant=TWO)
    short, _ = slips_of(p, obj1_slipping=during((2.0, 2.03)))  # 30 ms
    assert short == ()
    long, _ = slips_of(p, obj1_slipping=during((2.0, 2.05)))  # 50 ms
    assert [(e.onset_s, e.end_s) for e in long] == [(2.0, 2.05)]


def test_a_slip_while_held_against_the_drum_is_not_an_event() -> None:
    p = handmade.plan(plant=TWO)
    held, false = slips_of(
        p,
        alarm(p, (2.125, True), (2.5, False)),
        obj1_slipping=during((2.0, 2.5)),
        obj1_held=during((1.5, 3.0)),
    )
    assert held == ()
    assert false == (2.125,)  # the belt slides under a held object by design: no alarm
    # held for the first part only: the slip counts from the sample after the hold
    part, _ = slips_of(p, obj1_slipping=during((2.0, 2.5)), obj1_held=during((1.5, 2.2)))
    assert [(e.onset_s, e.end_s) for e in part] == [(2.21, 2.5)]


def test_a_slip_on_c2_is_not_an_event() -> None:
    p = handmade.plan(plant=TWO)
    on_c2, _ = slips_of(p, obj2_slipping=during((2.0, 2.5)), obj2_on_c2=during((1.0, 10.0)))
    assert on_c2 == ()
    assert true_slips(handmade.run(p, trace=handmade.truth(p, T))) == []


def test_a_latched_slip_alarm_cannot_pass_a_later_slip() -> None:
    """Once a bug (rig/evaluate/metrics.py slip_detections via facts.slip_facts): an alarm that
    is on at a slip's onset detects it at once, however long ago it rose. A controller
    whose alarm latches at the first slip and never clears (its own alarm_hold_s is 1 s)
    detects nothing afterwards, yet passes slip_detected for a slip 3.5 s later, and
    no_false_slip_alarm too (a latched alarm has no second rising edge)."""
    p = handmade.plan(plant=TWO)
    trace = handmade.truth(p, T, obj1_slipping=during((2.0, 2.5), (6.0, 6.5)))
    data = handmade.run(p, outputs=alarm(p, (2.125, True)), trace=trace)  # never falls
    f = run_facts(data)
    detected = judge(SlipDetected(kind="slip_detected", within_s=0.25), f)
    no_false = judge(NoFalseSlipAlarm(kind="no_false_slip_alarm"), f)
    assert not (detected.passed and no_false.passed), (
        f"a latched alarm passed both: slips {f.slip_events}, false {f.false_alarms_at_s}"
    )


# ---------------------------------------------------------------- trigger errors

# 1 s samples; object 1's front: 1.0, 1.25, 1.5 m, then it is on C2 from 3 s on
COARSE = (0.0, 1.0, 2.0, 3.0, 4.0)
OBJ1_FRONT = (1.0, 1.25, 1.5, 1.75, 2.0)
OBJ2_FRONT = (0.5, 0.75, 1.0, 1.25, 1.5)
OBJ1_ON_C2 = (0, 0, 0, 1, 1)


def coarse_truth(p: RunPlan) -> dict[str, np.ndarray]:
    return handmade.truth(
        p, COARSE, obj1_front_m=OBJ1_FRONT, obj2_front_m=OBJ2_FRONT, obj1_on_c2=OBJ1_ON_C2
    )


def test_the_trigger_target_is_the_controllers_e_d_on_the_plant_axis() -> None:
    p = handmade.plan(plant=TWO)
    cfg = p.controller
    e_d = PLANT_X_ORIGIN_M + cfg.sensors.lah1.first_beam_m + cfg.singulation.e_d_m
    assert p.geometry.trigger_target_m == e_d == 1.5


def test_trigger_error_is_the_downstream_front_on_c1_minus_e_d_interpolated() -> None:
    p = handmade.plan(plant=TWO)
    data = handmade.run(p, trace=coarse_truth(p))
    errors = trigger_errors(data, [1.25, 2.0, 3.0, 3.5])
    assert errors == [
        1.3125 - 1.5,  # object 1, a quarter of the way from 1.25 to 1.5 m
        0.0,  # object 1 at E_D
        1.25 - 1.5,  # object 1 on C2 (further downstream): object 2 is measured
        1.375 - 1.5,  # object 2 half-way from 1.25 to 1.5 m
    ]


def test_the_object_furthest_downstream_on_c1_is_measured() -> None:
    p = handmade.plan(plant=TWO)
    # object 2 ahead of object 1 (a walk): its front is measured
    trace = handmade.truth(
        p, COARSE, obj1_front_m=OBJ2_FRONT, obj2_front_m=OBJ1_FRONT, obj1_on_c2=(0,) * 5
    )
    assert trigger_errors(handmade.run(p, trace=trace), [2.0]) == [0.0]


def drum_run(p: RunPlan, trigger_times: Sequence[float], **kw: Any) -> RunData:
    """A run whose drum got a new set-point (one finger further) at each of the times."""
    node = p.controller.can.singulator_node_id
    pitch = p.controller.singulation.finger_pitch_counts
    frames = [
        f
        for i, at in enumerate(trigger_times)
        for f in handmade.drum_trigger(at, node, (i + 1) * pitch)
    ]
    return handmade.run(p, can=frames, **kw)


def test_trigger_errors_of_a_run_from_the_drum_frames() -> None:
    p = handmade.plan(plant=TWO)
    f = run_facts(drum_run(p, [1.25, 2.0], trace=coarse_truth(p)))
    assert f.triggers_at_s == (1.25, 2.0)
    assert f.trigger_errors_m == (1.3125 - 1.5, 0.0)
    assert f.trigger_target_m == 1.5


def test_a_trigger_with_nothing_on_c1_fails() -> None:
    """Once a bug (rig/evaluate/facts.py trigger_errors): a trigger while no object is on C1
    gives no error at all, so a spurious trigger (the drum turned with nothing to
    present) is not counted and trigger_error passes."""
    p = handmade.plan(plant=ONE)
    trace = handmade.truth(p, COARSE, obj1_front_m=OBJ1_FRONT, obj1_on_c2=OBJ1_ON_C2)
    f = run_facts(drum_run(p, [2.0, 3.5], trace=trace))  # at 3.5 s C1 is empty
    assert f.triggers_at_s == (2.0, 3.5)
    j = judge(TriggerError(kind="trigger_error", max_m=0.02), f)
    assert not j.passed, f"a trigger with C1 empty passed: errors {f.trigger_errors_m}"


def test_a_cut_short_run_with_a_trigger_and_no_truth_rows_is_judged() -> None:
    """Once a bug (rig/evaluate/facts.py trigger_errors): a run cut short whose trace stream
    holds its columns but no row yet (read_stream of a stream with no batch) and whose bus
    record has a trigger: ``data.trace[...][idx]`` with idx = -1 raises IndexError instead
    of the run being judged (run_complete failing)."""
    p = handmade.plan(plant=ONE)
    empty = {name: np.zeros(0) for name in ("plant_time_s", *p.truth_columns)}
    f = run_facts(drum_run(p, [0.5], trace=empty, complete=False, reason="killed"))
    _, complete = rig_judgements(f)
    assert not complete.passed


# ---------------------------------------------------------------- polls and presentations


def test_polls_are_the_register_reads_at_the_input_images_start() -> None:
    p = handmade.plan()
    s = p.controller.station
    start = s.input_start_register
    records = [
        handmade.request(0.0, 3, start),
        handmade.request(0.03125, 6, s.output_register),  # the controller's output write
        handmade.request(0.046875, 3, s.output_register, client="hmi"),  # reads elsewhere
        handmade.request(0.0625, 4, start),  # FC 4 reads the same image
        handmade.request(0.078125, 16, start),  # a write at the start: not a poll
        handmade.request(0.09375, 3, start + 1),  # a read from elsewhere in the image
        handmade.request(0.109375, 1, start),  # coils: not a register read
        ModbusRecord(clock_s=handmade.ORIGIN_CLOCK_S + 0.1171875, kind="connect", client="x"),
        handmade.request(0.125, 3, start),
    ]
    data = handmade.run(p, modbus=records)
    assert poll_instants(data) == [0.0, 0.0625, 0.125]
    tm = timing(data)
    assert tm.poll_periods_s == (0.0625, 0.0625)
    assert len(tm.gateway_response_s) == 8  # every request, answered 1 ms later
    assert tm.gateway_response_s == pytest.approx((0.001,) * 8)


def test_presentations_are_the_steps_of_the_transfer_count() -> None:
    p = handmade.plan(plant=TWO)
    t = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)
    trace = handmade.truth(p, t, singulator_transfers=(0, 0, 1, 1, 2, 3))
    assert presentations(handmade.run(p, trace=trace)) == [1.0, 2.0, 2.5]
    assert run_facts(handmade.run(p, trace=trace)).cycle_times_s == [1.0, 0.5]
    no_column = {"plant_time_s": np.asarray(t)}
    assert presentations(handmade.run(p, trace=no_column)) == []


# ---------------------------------------------------------------- the controller's own


def stop_requested(at_s: float) -> RunEvent:
    return RunEvent(clock_s=handmade.ORIGIN_CLOCK_S + at_s, event=STOP_REQUESTED)


def test_what_the_controller_does_once_asked_to_stop_is_no_reaction() -> None:
    """A controller that ignored the fault and only stopped the line (lamp on, conveyors
    to 0) in its shutdown, after the rig asked it to stop at 9 s, reached no safe state."""
    p = handmade.plan()
    frames = [*conveyors(p, 0.5, 300, 460), *conveyors(p, 9.01, 0, 0)]
    data = handmade.run(
        p,
        faults=[handmade.fault(2.0, "on")],
        outputs=[lamp(p, 9.02, True)],
        can=frames,
        events=[handmade.CONTROLLER_IS_CONTROLLER, stop_requested(9.0)],
    )
    f = fault_reaction(data)
    assert f.safe_state_at_s is None
    # the same records without the stop request: the shutdown would have passed for it
    unstopped = handmade.run(
        p, faults=[handmade.fault(2.0, "on")], outputs=[lamp(p, 9.02, True)], can=frames
    )
    assert fault_reaction(unstopped).safe_state_at_s == pytest.approx(9.01)


def test_another_clients_reads_of_the_input_image_are_not_the_controllers_polls() -> None:
    p = handmade.plan()
    start = p.controller.station.input_start_register
    records = [handmade.request(0.04 * i, 3, start) for i in range(5)]
    records += [handmade.request(0.001 + 0.0005 * i, 3, start, client="hmi") for i in range(50)]
    data = handmade.run(p, modbus=records)
    assert poll_instants(data) == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])
    # a run in which the rig could not find the controller's connection has no polls
    assert poll_instants(handmade.run(p, modbus=records, events=[])) == []
