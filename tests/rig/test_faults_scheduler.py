"""The fault scheduler's edges: t = 0, polls that jump, boundaries, runs cut short,
overlapping faults, and ``on_switch`` seeing every switch as it happens."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pytest
from pydantic import TypeAdapter

from common.clock import ManualClock
from common.signals import BY_NAME
from emulators.bl20.gateway import Bl20Gateway
from emulators.bl20.modbus_faults import ProtocolFaults
from emulators.bl20.station import DEFAULT_STATION_PATH, load_station
from emulators.canbus.cia402_drive import DriveFault
from rig.faults.kinds import Fault
from rig.faults.scheduler import FaultLogEntry, FaultScheduler
from rig.faults.targets import FaultError, FaultTargets, Group
from rig.run.host_load import BusyProcesses

ADAPTER: TypeAdapter[Fault] = TypeAdapter(Fault)
STEADY = {
    "lah1_leading_mA": 12.0,
    "lah1_trailing_mA": 12.0,
    "lah2_leading_mA": 12.0,
    "lah2_trailing_mA": 12.0,
    "lav_leading_V": 5.0,
    "lav_trailing_V": 5.0,
}


def faults(*entries: dict[str, Any]) -> list[Fault]:
    return [ADAPTER.validate_python(entry) for entry in entries]


def beam(at_s: float, duration_s: float | None = None, *, beam: int = 40) -> dict[str, Any]:
    entry: dict[str, Any] = {"kind": "beam_stuck_blocked", "array": "lah1", "beam": beam}
    return {**entry, "at_s": at_s, **({} if duration_s is None else {"duration_s": duration_s})}


class Inputs:
    """A recording plant-inputs callable."""

    def __init__(self) -> None:
        self.calls: list[dict[str, float | int | bool]] = []

    def __call__(self, values: Mapping[str, float | int | bool]) -> None:
        self.calls.append(dict(values))


def on_inputs(*entries: dict[str, Any]) -> tuple[FaultScheduler, Inputs]:
    """A scheduler of ``entries`` on a recording plant-inputs port."""
    inputs = Inputs()
    return FaultScheduler(faults(*entries), targets=FaultTargets(set_plant_inputs=inputs)), inputs


def switches(log: list[FaultLogEntry]) -> list[tuple[int, str, float]]:
    return [(e.index, e.action, e.plant_time_s) for e in log]


def test_a_fault_at_zero_is_on_at_the_first_poll() -> None:
    scheduler, inputs = on_inputs(beam(0.0, 0.5))
    assert inputs.calls == []  # nothing before the first poll
    scheduler.poll(0.0)
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}]
    assert switches(scheduler.log) == [(0, "on", 0.0)]
    assert scheduler.log[0].kind == "beam_stuck_blocked"
    assert scheduler.log[0].detail == {
        "at_s": 0.0,
        "duration_s": 0.5,
        "array": "lah1",
        "beam": 40,
    }


def test_a_poll_past_both_instants_switches_on_then_off() -> None:
    scheduler, inputs = on_inputs(beam(1.0, 0.5))
    scheduler.poll(0.0)
    scheduler.poll(2.0)
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}, {"lah1_stuck_blocked_beam": 0}]
    assert switches(scheduler.log) == [(0, "on", 2.0), (0, "off", 2.0)]
    assert scheduler.log[1].detail == {}
    scheduler.poll(3.0)
    assert len(scheduler.log) == 2  # once off, for good


def test_a_fault_without_duration_stays_on_to_the_end() -> None:
    scheduler, inputs = on_inputs(beam(1.0))
    for t_s in (0.0, 1.0, 10.0, 1e6):
        scheduler.poll(t_s)
    assert switches(scheduler.log) == [(0, "on", 1.0)]
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}]


def test_polls_exactly_at_the_boundaries_switch() -> None:
    scheduler, inputs = on_inputs(beam(1.0, 0.5))
    scheduler.poll(0.999)
    assert scheduler.log == []
    scheduler.poll(1.0)  # at at_s: on
    assert switches(scheduler.log) == [(0, "on", 1.0)]
    scheduler.poll(1.499)
    assert len(scheduler.log) == 1
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}]
    scheduler.poll(1.5)  # at at_s + duration_s: off
    assert switches(scheduler.log) == [(0, "on", 1.0), (0, "off", 1.5)]
    assert inputs.calls[-1] == {"lah1_stuck_blocked_beam": 0}


def test_a_run_cut_short_leaves_no_off_entry() -> None:
    scheduler, inputs = on_inputs(beam(1.0, 2.0))
    for t_s in (0.0, 0.5, 1.2, 2.9):  # the run stops before 3.0 s
        scheduler.poll(t_s)
    assert switches(scheduler.log) == [(0, "on", 1.2)]
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}]


def test_a_fault_that_ends_by_itself_is_logged_off_at_its_end() -> None:
    protocol = ProtocolFaults()
    offline: list[float] = []
    protocol.bind(
        reset_connections=lambda: None, go_offline=offline.append, freeze_inputs=lambda _: None
    )
    reboot = faults({"kind": "gateway_reboot", "offline_s": 2.0, "at_s": 1.0})
    scheduler = FaultScheduler(reboot, targets=FaultTargets(protocol=protocol))
    for t_s in (1.0, 2.0, 2.999, 3.0):
        scheduler.poll(t_s)
    assert offline == [2.0]  # the server comes back by itself: nothing is called at 3 s
    assert switches(scheduler.log) == [(0, "on", 1.0), (0, "off", 3.0)]


class _Station:
    """A real gateway of the default station, fed on a manual clock (plant time 0 at
    clock 100 s)."""

    def __init__(self) -> None:
        self.clock = ManualClock(start_s=100.0)
        self.gateway = Bl20Gateway(
            station=load_station(DEFAULT_STATION_PATH), start_at_s=self.clock.now_s()
        )
        self.gateway.feed(values=STEADY, at_s=self.clock.now_s())
        self.targets = FaultTargets(gateway=self.gateway, clock=self.clock)

    def run_to(self, t_s: float, scheduler: FaultScheduler) -> float:
        """Feed every 1 ms and poll up to plant time ``t_s``; lah1_leading's measured mA."""
        while self.clock.now_s() - 100.0 < t_s - 1e-9:
            self.clock.advance(by_s=1e-3)
            scheduler.poll(self.clock.now_s() - 100.0)
            self.gateway.feed(values=STEADY, at_s=self.clock.now_s())
        s = BY_NAME["lah1_leading"]
        return self.gateway.measured_values(s.slot)[s.channel]


def test_two_faults_of_one_kind_on_one_signal_both_hold() -> None:
    station = _Station()
    offsets = faults(
        {"kind": "offset", "signal": "lah1_leading", "offset": 1.0, "at_s": 1.0, "duration_s": 2.0},
        {"kind": "offset", "signal": "lah1_leading", "offset": 2.0, "at_s": 2.0, "duration_s": 2.0},
    )
    scheduler = FaultScheduler(offsets, targets=station.targets)
    # each reading 0.5 s after a change: the 20 Hz filter has long settled
    readings = [station.run_to(t_s, scheduler) for t_s in (0.5, 1.5, 2.5, 3.5, 4.5)]
    assert readings == pytest.approx([12.0, 13.0, 15.0, 14.0, 12.0], abs=1e-6)
    assert switches(scheduler.log) == [
        (0, "on", pytest.approx(1.0)),
        (1, "on", pytest.approx(2.0)),
        (0, "off", pytest.approx(3.0)),
        (1, "off", pytest.approx(4.0)),
    ]


def test_the_first_of_two_wire_breaks_ending_leaves_the_wire_broken() -> None:
    station = _Station()
    breaks = faults(
        {"kind": "wire_break", "signal": "lah1_leading", "at_s": 1.0, "duration_s": 2.0},
        {"kind": "wire_break", "signal": "lah1_leading", "at_s": 2.0, "duration_s": 2.0},
    )
    scheduler = FaultScheduler(breaks, targets=station.targets)
    readings = [station.run_to(t_s, scheduler) for t_s in (1.5, 3.5, 4.5)]
    assert readings == pytest.approx([0.0, 0.0, 12.0], abs=1e-6)


def test_a_fault_ending_goes_before_one_starting_at_the_same_instant() -> None:
    protocol = ProtocolFaults()
    delays = faults(
        {"kind": "modbus_delay", "delay_s": 0.1, "at_s": 2.0, "duration_s": 1.0},
        {"kind": "modbus_delay", "delay_s": 0.05, "at_s": 1.0, "duration_s": 1.0},
    )
    scheduler = FaultScheduler(delays, targets=FaultTargets(protocol=protocol))
    scheduler.poll(1.0)
    scheduler.poll(2.0)
    assert protocol.state.delay_s == 0.1  # not reset to 0 by the first delay's end
    assert switches(scheduler.log) == [(1, "on", 1.0), (1, "off", 2.0), (0, "on", 2.0)]


def test_on_switch_sees_each_entry_in_order_and_as_it_happens() -> None:
    inputs = Inputs()
    seen: list[tuple[FaultLogEntry, list[dict[str, float | int | bool]]]] = []
    plan = faults(
        beam(0.5, 0.5, beam=1),
        {"kind": "plant_inputs", "values": {"obj1_walk_speed_m_s": -0.05}, "at_s": 0.7},
        beam(0.2, 0.7, beam=3),
    )
    scheduler = FaultScheduler(
        plan,
        targets=FaultTargets(set_plant_inputs=inputs),
        on_switch=lambda entry: seen.append((entry, list(inputs.calls))),
    )
    for t_s in (0.0, 0.3, 0.8):
        scheduler.poll(t_s)
    assert [(e.index, e.action, e.plant_time_s) for e, _ in seen] == [
        (2, "on", 0.3),
        (0, "on", 0.8),
        (1, "on", 0.8),
    ]
    scheduler.poll(2.0)  # past both ends: 0.9 s (fault 2), then 1.0 s (fault 0)
    assert [(e.index, e.action, e.plant_time_s) for e, _ in seen][3:] == [
        (2, "off", 2.0),
        (0, "off", 2.0),
    ]
    assert [entry for entry, _ in seen] == scheduler.log
    # each entry came after its effect and before the next switch's
    assert [len(calls) for _, calls in seen] == [1, 2, 3, 4, 5]
    assert seen[0][1][-1] == {"lah1_stuck_blocked_beam": 3}
    assert seen[2][1][-1] == {"obj1_walk_speed_m_s": -0.05}


def test_finish_switches_off_what_is_on_and_drops_what_is_not_due() -> None:
    inputs = Inputs()
    plan = faults(beam(1.0), beam(5.0, 1.0, beam=7))
    scheduler = FaultScheduler(plan, targets=FaultTargets(set_plant_inputs=inputs))
    scheduler.poll(2.0)
    scheduler.finish(3.0)
    scheduler.poll(10.0)
    assert switches(scheduler.log) == [(0, "on", 2.0), (0, "off", 3.0)]
    assert inputs.calls == [{"lah1_stuck_blocked_beam": 40}, {"lah1_stuck_blocked_beam": 0}]


def test_an_emulator_refusing_a_fault_is_named_with_the_fault() -> None:
    unbound = ProtocolFaults()  # no server bound: the action faults cannot act
    scheduler = FaultScheduler(
        faults({"kind": "modbus_reset", "at_s": 1.0}), targets=FaultTargets(protocol=unbound)
    )
    with pytest.raises(
        FaultError, match=r"faults\[0\] \(modbus_reset\) could not be switched on at 1\.000 s: "
    ):
        scheduler.poll(1.0)
    assert scheduler.log == []  # not logged as on: it never was


def test_targets_are_built_as_the_runner_builds_them() -> None:
    station = _Station()
    drives: dict[int, Any] = {1: _NoDrive()}
    targets = FaultTargets(
        gateway=station.gateway,
        protocol=ProtocolFaults(),
        hub=_NoHub(),
        drives=drives,
        set_plant_inputs=Inputs(),
        override_drive_speed=lambda node, speed: None,
        clock=station.clock,
        host=BusyProcesses(),
        seed=7,
    )
    assert targets.groups == frozenset(Group)
    assert targets.seed == 7
    with pytest.raises(FaultError, match="give clock with gateway"):
        FaultTargets(gateway=station.gateway)
    with pytest.raises(FaultError, match="drives and override_drive_speed together"):
        FaultTargets(drives=drives)


class _NoDrive:
    def inject_fault(self, fault: DriveFault) -> None:
        raise AssertionError(fault)

    def clear_fault(self, fault: DriveFault) -> None:
        raise AssertionError(fault)


class _NoHub:
    @property
    def faults(self) -> Any:
        raise AssertionError("not used")

    def bus_off(self, *, duration_s: float) -> None:
        raise AssertionError(duration_s)
