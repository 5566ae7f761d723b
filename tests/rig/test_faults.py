"""Every fault kind of the registry, applied to real emulator objects: what it does, and
that its undo puts things back (or, for a kind without one, what its end means).

The emulators: a Bl20Gateway of the default station on a manual clock, a ProtocolFaults
bound as the Modbus server binds it (the server's socket-side actions recorded), an
unstarted CanHub with its BusFaults, the three rig drives on a FirstOrderPlant attached
to a python-can virtual bus (no sockets), and recording callables for the plant inputs
and the drive-speed override. Each kind is applied through targets that hold only its
group's port.
"""

from __future__ import annotations

import os
import statistics
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
import pytest
import yaml
from pydantic import TypeAdapter

from common.clock import ManualClock
from common.signals import BY_NAME
from emulators.bl20.bl20_4ai import DIAG_OUT_OF_RANGE, DIAG_WIRE_BREAK
from emulators.bl20.gateway import Bl20Gateway, Bl20ModbusError
from emulators.bl20.modbus_faults import ForeignWriter, ProtocolFaults
from emulators.bl20.station import DEFAULT_STATION_PATH, load_station, parse_station
from emulators.canbus.cia402_drive import Cia402Drive, build_rig_drives
from emulators.canbus.cia402_state_machine import State402
from emulators.canbus.drive_port import FirstOrderPlant
from emulators.canbus.hub import CanHub
from rig.faults.kinds import REGISTRY, Fault, FaultKind, HostLoadFault
from rig.faults.scheduler import FaultScheduler
from rig.faults.targets import FaultError, FaultTargets, Group
from rig.run.host_load import BusyProcesses

EXPECTED_KINDS: Mapping[str, Group] = {
    **dict.fromkeys(
        (
            "wire_break",
            "short_to_supply",
            "stuck_signal",
            "noise",
            "offset",
            "drift",
            "intermittent",
        ),
        Group.WIRING,
    ),
    **dict.fromkeys(
        (
            "modbus_delay",
            "modbus_drop",
            "modbus_exception",
            "modbus_reset",
            "gateway_reboot",
            "freeze_inputs",
            "foreign_writer",
        ),
        Group.MODBUS,
    ),
    **dict.fromkeys(("can_drop", "can_delay", "can_silence", "bus_off"), Group.CAN_BUS),
    **dict.fromkeys(
        ("drive_trip", "drive_frozen_velocity", "drive_heartbeat_stop", "drive_local_speed"),
        Group.DRIVE,
    ),
    **dict.fromkeys(("beam_stuck_blocked", "beam_stuck_made"), Group.SENSOR),
    "plant_inputs": Group.PLANT,
    "host_load": Group.HOST,
}
"""The 24 kinds of issue "The house" and foreign_writer (issue "Every fault with its safe
reaction"), by group, written out (not read from the code)."""

STEADY = {
    "lah1_leading_mA": 12.0,
    "lah1_trailing_mA": 12.0,
    "lah2_leading_mA": 12.0,
    "lah2_trailing_mA": 12.0,
    "lav_leading_V": 5.0,
    "lav_trailing_V": 5.0,
}
RAW_12_MA = 16384  # 16-bit standard format: round((12 - 4) / 16 * 32767)
FAULT_ADAPTER: TypeAdapter[Fault] = TypeAdapter(Fault)


@dataclass
class Rig:
    """The emulator objects the faults act on, and what the recording fakes saw."""

    clock: ManualClock
    gateway: Bl20Gateway
    protocol: ProtocolFaults
    hub: CanHub
    plant: FirstOrderPlant
    drives: dict[int, Cia402Drive]
    ear: can.BusABC  # a second node on the drives' virtual bus: what they transmit
    resets: list[str] = field(default_factory=list)
    reboots: list[float] = field(default_factory=list)
    plant_inputs: list[dict[str, float | int | bool]] = field(default_factory=list)
    overrides: list[tuple[int, float | None]] = field(default_factory=list)
    foreign: list[tuple[int, int | None]] = field(default_factory=list)  # (address, exc code)
    host: BusyProcesses = field(default_factory=BusyProcesses)  # real processes, ended by PID

    def targets(self, group: Group) -> FaultTargets:
        """Targets holding ``group``'s port and nothing else."""
        ports: dict[Group, Callable[[], FaultTargets]] = {
            Group.WIRING: lambda: FaultTargets(gateway=self.gateway, clock=self.clock),
            Group.MODBUS: lambda: FaultTargets(protocol=self.protocol),
            Group.CAN_BUS: lambda: FaultTargets(hub=self.hub),
            Group.DRIVE: lambda: FaultTargets(
                drives=self.drives,
                override_drive_speed=lambda node, speed: self.overrides.append((node, speed)),
            ),
            Group.SENSOR: lambda: FaultTargets(set_plant_inputs=self._record_inputs),
            Group.PLANT: lambda: FaultTargets(
                set_plant_inputs=self._record_inputs, get_plant_inputs=self._read_inputs
            ),
            Group.HOST: lambda: FaultTargets(host=self.host),
        }
        return ports[group]()

    def _record_inputs(self, values: Mapping[str, float | int | bool]) -> None:
        self.plant_inputs.append(dict(values))

    def _read_inputs(self, names: Sequence[str]) -> dict[str, float | int | bool]:
        """The inputs as last set (0 before any)."""
        now: dict[str, float | int | bool] = {}
        for values in self.plant_inputs:
            now.update(values)
        return {name: now.get(name, 0.0) for name in names}

    # ---- the gateway side
    def feed_for(self, duration_s: float, **values: float) -> list[dict[str, float]]:
        """Feed the station every 1 ms for ``duration_s`` (steady values, some replaced);
        returns each signal's measured (filtered, mA or V) value after each feed."""
        samples = []
        for _ in range(round(duration_s / 1e-3)):
            self.clock.advance(by_s=1e-3)
            self.gateway.feed(values={**STEADY, **values}, at_s=self.clock.now_s())
            samples.append({name: self.measured(name) for name in BY_NAME})
        return samples

    def measured(self, signal: str) -> float:
        s = BY_NAME[signal]
        return self.gateway.measured_values(s.slot)[s.channel]

    def raw(self, signal: str) -> int:
        """The channel's word in the packed input image (0x0000 + 4 (slot - 1) + channel)."""
        s = BY_NAME[signal]
        return self.gateway.read_registers(address=4 * (s.slot - 1) + s.channel, count=1)[0]

    def diagnostics(self, signal: str) -> int:
        """The channel's diagnostic word at 0xA000 + 32 (slot - 1) + channel."""
        s = BY_NAME[signal]
        address = 0xA000 + 32 * (s.slot - 1) + s.channel
        return self.gateway.read_registers(address=address, count=1)[0]

    # ---- the drive side
    def tick(self, *, by_s: float, node: int) -> None:
        self.clock.advance(by_s=by_s)
        self.drives[node].tick()

    def heard(self) -> list[can.Message]:
        frames = []
        while (frame := self.ear.recv(timeout=0.0)) is not None:
            frames.append(frame)
        return frames

    def velocity_actual(self, node: int) -> int:
        """0x606C as the drive's object dictionary answers it (mm/s)."""
        data = self.drives[node].node.get_data(0x606C, 0)
        return int.from_bytes(data, "little", signed=True)


@pytest.fixture
def rig() -> Iterator[Rig]:
    clock = ManualClock(start_s=100.0)
    gateway = Bl20Gateway(station=load_station(DEFAULT_STATION_PATH), start_at_s=clock.now_s())
    gateway.feed(values=STEADY, at_s=clock.now_s())
    protocol = ProtocolFaults()
    plant = FirstOrderPlant(start_s=clock.now_s())
    channel = f"test-faults-{uuid.uuid4().hex}"
    bus = can.Bus(interface="virtual", channel=channel)
    ear = can.Bus(interface="virtual", channel=channel)
    network = canopen.Network(bus)
    drives = {d.config.node_id: d for d in build_rig_drives(plant=plant, clock=clock)}
    rig = Rig(
        clock=clock,
        gateway=gateway,
        protocol=protocol,
        hub=CanHub(clock=clock),
        plant=plant,
        drives=drives,
        ear=ear,
    )

    def go_offline(duration_s: float) -> None:  # as Bl20ModbusServer.go_offline, no sockets
        rig.reboots.append(duration_s)
        gateway.reboot(at_s=clock.now_s())

    protocol.bind(
        reset_connections=lambda: rig.resets.append("reset"),
        go_offline=go_offline,
        freeze_inputs=lambda frozen: gateway.freeze_inputs(frozen=frozen),
        foreign_writer=lambda writer: _foreign_master(rig, writer),
    )
    try:
        for drive in drives.values():
            drive.attach(network)
            drive.start()
        rig.heard()  # the boot-up frames
        yield rig
    finally:
        rig.host.close()
        for drive in drives.values():
            drive.detach()
        bus.shutdown()
        ear.shutdown()


FOREIGN_ID = 99


def _foreign_master(rig: Rig, spec: ForeignWriter) -> Callable[[], None]:
    """As Bl20ModbusServer.start_foreign_writer, without sockets: connection 99 writes
    the mode, then the output word once (the server repeats it every rewrite_s)."""
    rig.gateway.connect(connection_id=FOREIGN_ID)
    writes = [(0x1130, spec.connection_mode)]
    if spec.output_word is not None:
        writes.append((spec.output_register, spec.output_word))
    for address, value in writes:
        try:
            rig.gateway.write_registers(address=address, values=[value], connection_id=FOREIGN_ID)
            rig.foreign.append((address, None))
        except Bl20ModbusError as exc:
            rig.foreign.append((address, int(exc.code)))
    return lambda: rig.gateway.disconnect(connection_id=FOREIGN_ID)


@dataclass(frozen=True)
class Case:
    """One kind: the entry (as a scenario file writes it), set-up before it is switched
    on, what is true while it is on, and what is true once undone, or (``undo`` False)
    what the kind's end means, checked without any undo."""

    entry: dict[str, Any]
    on: Callable[[Rig, FaultKind], None]
    off: Callable[[Rig, FaultKind], None]
    undo: bool = True
    before: Callable[[Rig], None] = lambda rig: None


def _wire_break_on(rig: Rig, _fault: FaultKind) -> None:
    rig.feed_for(0.2)
    assert rig.measured("lah1_leading") == pytest.approx(0.0, abs=1e-6)
    assert rig.raw("lah1_leading") == 0x8000  # the station's wire_break_raw
    assert rig.diagnostics("lah1_leading") & DIAG_WIRE_BREAK
    assert rig.raw("lah1_trailing") == RAW_12_MA  # the neighbour is untouched


def _healthy(signal: str, value: float) -> Callable[[Rig, FaultKind], None]:
    def check(rig: Rig, _fault: FaultKind) -> None:
        rig.feed_for(0.2)
        assert rig.measured(signal) == pytest.approx(value, abs=1e-6)
        assert rig.diagnostics(signal) == 0

    return check


def _short_on(rig: Rig, _fault: FaultKind) -> None:
    rig.feed_for(0.2)
    assert rig.measured("lah2_trailing") == pytest.approx(24.0, abs=1e-6)  # > 21 mA, NE 43
    assert rig.raw("lah2_trailing") == 0x7FFF
    assert rig.diagnostics("lah2_trailing") & DIAG_OUT_OF_RANGE


def _stuck_on(rig: Rig, _fault: FaultKind) -> None:
    samples = rig.feed_for(0.2, lah1_trailing_mA=20.0)
    assert samples[-1]["lah1_trailing"] == pytest.approx(12.0, abs=1e-6)  # held at 12 mA


def _stuck_off(rig: Rig, _fault: FaultKind) -> None:
    samples = rig.feed_for(0.2, lah1_trailing_mA=20.0)
    assert samples[-1]["lah1_trailing"] == pytest.approx(20.0, abs=1e-6)


def _spread(samples: list[dict[str, float]], signal: str) -> float:
    return statistics.pstdev(s[signal] for s in samples[100:])  # after 100 ms of settling


def _noise_on(rig: Rig, _fault: FaultKind) -> None:
    samples = rig.feed_for(0.6)
    # rms 0.5 through the 20 Hz filter at 1 kHz: about 0.5 sqrt(1 ms / 16 ms) = 0.125
    for signal in ("lah2_leading", "lav_trailing"):
        assert 0.05 < _spread(samples, signal) < 0.3, signal
    assert _spread(samples, "lah2_trailing") == 0.0


def _noise_off(rig: Rig, _fault: FaultKind) -> None:
    rig.feed_for(0.2)
    samples = rig.feed_for(0.3)
    for signal in ("lah2_leading", "lav_trailing"):
        assert _spread(samples, signal) < 1e-9, signal


def _offset_on(rig: Rig, _fault: FaultKind) -> None:
    rig.feed_for(0.2)
    assert rig.measured("lav_leading") == pytest.approx(6.5, abs=1e-6)
    assert rig.raw("lav_leading") == round(6.5 / 10.0 * 32767)


def _drift_on(rig: Rig, _fault: FaultKind) -> None:
    samples = rig.feed_for(2.0)
    # 0.5 mA/s for 2 s, less the lag of the 20 Hz filter (tau 7.96 ms), at most one
    # conversion period (4.5 ms) and one feed (1 ms) later, at 0.5 mA/s
    lag_mA = (0.5 * 7.96e-3, 0.5 * (7.96e-3 + 4.5e-3 + 1e-3))
    assert 13.0 - lag_mA[1] <= samples[-1]["lah2_trailing"] <= 13.0 - lag_mA[0]


def _intermittent_on(rig: Rig, _fault: FaultKind) -> None:
    values = [s["lah1_leading"] for s in rig.feed_for(3.0)]
    # open 20 ms on average every ~220 ms: the contact opens (reads towards 0) and closes
    assert min(values) < 3.0
    assert max(values) == pytest.approx(12.0, abs=1e-3)


def _intermittent_off(rig: Rig, _fault: FaultKind) -> None:
    rig.feed_for(0.3)
    values = [s["lah1_leading"] for s in rig.feed_for(1.0)]
    assert min(values) == pytest.approx(12.0, abs=1e-6)


def _protocol_state(**expected: Any) -> Callable[[Rig, FaultKind], None]:
    def check(rig: Rig, _fault: FaultKind) -> None:
        state = rig.protocol.state
        assert {name: getattr(state, name) for name in expected} == expected

    return check


def _drop_on(rig: Rig, _fault: FaultKind) -> None:
    assert rig.protocol.state.drop_fraction == 1.0
    assert all(rig.protocol.should_drop() for _ in range(20))


def _drop_off(rig: Rig, _fault: FaultKind) -> None:
    assert rig.protocol.state.drop_fraction == 0.0
    assert not any(rig.protocol.should_drop() for _ in range(20))


def _reset_on(rig: Rig, _fault: FaultKind) -> None:
    assert rig.resets == ["reset"]
    assert rig.reboots == []


def _reset_after(rig: Rig, fault: FaultKind) -> None:
    assert fault.end_s is None  # an action: nothing lasts, nothing to remove
    assert rig.resets == ["reset"]


def _outputs_on(rig: Rig) -> None:
    rig.gateway.connect(connection_id=1)
    rig.gateway.write_registers(address=0x0800, values=[0b0101], connection_id=1)
    assert rig.gateway.outputs(3) == (True, False, True, False)


def _reboot_on(rig: Rig, _fault: FaultKind) -> None:
    assert rig.reboots == [2.0]  # offline for offline_s
    assert rig.gateway.outputs(3) == (False, False, False, False)  # a reboot drops them


def _reboot_after(rig: Rig, fault: FaultKind) -> None:
    # it ends by itself (the server's timer): the schedule's end is the reboot's
    assert fault.end_s == fault.at_s + 2.0
    assert rig.reboots == [2.0]


def _freeze_on(rig: Rig, _fault: FaultKind) -> None:
    assert rig.gateway.inputs_frozen
    rig.feed_for(0.2, lah1_leading_mA=20.0)
    assert rig.measured("lah1_leading") == pytest.approx(20.0, abs=1e-6)  # still converting
    assert rig.raw("lah1_leading") == RAW_12_MA  # but the image answers stale


def _freeze_off(rig: Rig, _fault: FaultKind) -> None:
    assert not rig.gateway.inputs_frozen
    rig.feed_for(0.2, lah1_leading_mA=20.0)
    assert rig.raw("lah1_leading") == 0x7FFF


def _controller_connected(rig: Rig) -> None:
    rig.gateway.connect(connection_id=1)  # connected, not written yet: nobody holds it


def _controller_write(rig: Rig, word: int) -> int | None:
    try:
        rig.gateway.write_registers(address=0x0800, values=[word], connection_id=1)
    except Bl20ModbusError as exc:
        return int(exc.code)
    return None


def _foreign_on(rig: Rig, _fault: FaultKind) -> None:
    assert rig.foreign == [(0x1130, None), (0x0800, None)]  # it took the permission
    assert rig.gateway.outputs(3) == (False, False, False, False)  # and wrote 0
    assert _controller_write(rig, 0b0100) == 0x01  # the controller is refused


def _foreign_off(rig: Rig, _fault: FaultKind) -> None:
    assert _controller_write(rig, 0b0100) is None  # it left: the next writer holds it
    assert rig.gateway.outputs(3) == (False, False, True, False)


def _verdict(rig: Rig, can_id: int) -> tuple[bool, float]:
    verdict = rig.hub.faults.verdict(can_id=can_id, now_s=rig.clock.now_s())
    return verdict.drop, verdict.delay_s


def _can_drop_on(rig: Rig, _fault: FaultKind) -> None:
    assert [_verdict(rig, 0x181) for _ in range(10)] == [(True, 0.0)] * 10
    assert _verdict(rig, 0x182) == (False, 0.0)  # only the ids named


def _delivered(*can_ids: int) -> Callable[[Rig, FaultKind], None]:
    def check(rig: Rig, _fault: FaultKind) -> None:
        assert [_verdict(rig, can_id) for can_id in can_ids] == [(False, 0.0)] * len(can_ids)
        assert not rig.hub.faults.active

    return check


def _can_delay_on(rig: Rig, _fault: FaultKind) -> None:
    assert _verdict(rig, 0x181) == (False, 0.02)
    assert _verdict(rig, 0x702) == (False, 0.02)  # every id


def _silence_on(rig: Rig, _fault: FaultKind) -> None:
    # node 2's TPDO1, SDO reply and heartbeat are lost; node 1 and the master are heard
    assert [_verdict(rig, i)[0] for i in (0x182, 0x582, 0x702)] == [True, True, True]
    assert [_verdict(rig, i)[0] for i in (0x181, 0x701, 0x602)] == [False, False, False]


def _bus_off_on(rig: Rig, _fault: FaultKind) -> None:
    assert _verdict(rig, 0x181) == (True, 0.0)
    assert rig.hub.faults.is_bus_off(now_s=rig.clock.now_s() + 0.499)


def _bus_off_after(rig: Rig, fault: FaultKind) -> None:
    assert fault.end_s == fault.at_s + 0.5
    rig.clock.advance(by_s=0.5)  # the bus comes back by itself at off_s
    assert _verdict(rig, 0x181) == (False, 0.0)


def _trip_on(rig: Rig, _fault: FaultKind) -> None:
    rig.tick(by_s=0.01, node=1)
    assert rig.drives[1].state is State402.FAULT
    emcy = [f for f in rig.heard() if f.arbitration_id == 0x81]
    assert [bytes(f.data[:2]) for f in emcy] == [bytes.fromhex("1186")]  # 0x8611 LE
    assert rig.drives[2].state is not State402.FAULT


def _trip_after(rig: Rig, fault: FaultKind) -> None:
    assert fault.end_s is None
    for _ in range(5):  # nothing clears a trip but the controller's fault reset
        rig.tick(by_s=0.1, node=1)
    assert rig.drives[1].state is State402.FAULT


def _spin_c2(rig: Rig) -> None:
    rig.plant.set_input(name="c2_speed_cmd_m_s", value=1.0)
    rig.plant.advance_to(t_s=rig.clock.now_s() + 1.0)
    rig.tick(by_s=1.0, node=2)  # reads about 1000 mm/s, then commands 0 (not enabled)
    assert rig.velocity_actual(2) == pytest.approx(1000, abs=1)


def _frozen_on(rig: Rig, _fault: FaultKind) -> None:
    held = rig.velocity_actual(2)
    rig.tick(by_s=1.0, node=2)
    rig.tick(by_s=1.0, node=2)
    assert rig.plant.get_output(name="c2_speed_m_s") < 0.01  # the axis has stopped
    assert rig.velocity_actual(2) == held


def _frozen_off(rig: Rig, _fault: FaultKind) -> None:
    rig.tick(by_s=0.01, node=2)
    assert rig.velocity_actual(2) == round(rig.plant.get_output(name="c2_speed_m_s") * 1000)


def _heartbeats(rig: Rig, node: int, ticks: int) -> int:
    rig.heard()
    for _ in range(ticks):
        rig.tick(by_s=0.1, node=node)  # 0x1017 = 100 ms
    return sum(1 for f in rig.heard() if f.arbitration_id == 0x700 + node)


def _heartbeat_on(rig: Rig, _fault: FaultKind) -> None:
    assert _heartbeats(rig, 3, ticks=5) == 0


def _heartbeat_off(rig: Rig, _fault: FaultKind) -> None:
    assert _heartbeats(rig, 3, ticks=5) == 5


def _busy_on(rig: Rig, fault: FaultKind) -> None:
    assert isinstance(fault, HostLoadFault)
    assert len(rig.host.pids) == fault.processes
    for pid in rig.host.pids:
        os.kill(pid, 0)  # alive (raises ProcessLookupError if not)


def _busy_off(rig: Rig, _fault: FaultKind) -> None:
    assert rig.host.pids == ()


def _recorded(attribute: str, expected: list[Any]) -> Callable[[Rig, FaultKind], None]:
    def check(rig: Rig, _fault: FaultKind) -> None:
        assert getattr(rig, attribute) == expected

    return check


CASES: Mapping[str, Case] = {
    "wire_break": Case(
        {"kind": "wire_break", "signal": "lah1_leading", "at_s": 0.0},
        _wire_break_on,
        _healthy("lah1_leading", 12.0),
    ),
    "short_to_supply": Case(
        {"kind": "short_to_supply", "signal": "lah2_trailing", "at_s": 0.0},
        _short_on,
        _healthy("lah2_trailing", 12.0),
    ),
    "stuck_signal": Case(
        {"kind": "stuck_signal", "signal": "lah1_trailing", "at_s": 0.0}, _stuck_on, _stuck_off
    ),
    "noise": Case(
        {"kind": "noise", "signals": ["lah2_leading", "lav_trailing"], "rms": 0.5, "at_s": 0.0},
        _noise_on,
        _noise_off,
    ),
    "offset": Case(
        {"kind": "offset", "signal": "lav_leading", "offset": 1.5, "at_s": 0.0},
        _offset_on,
        _healthy("lav_leading", 5.0),
    ),
    "drift": Case(
        {"kind": "drift", "signal": "lah2_trailing", "rate_per_s": 0.5, "at_s": 0.0},
        _drift_on,
        _healthy("lah2_trailing", 12.0),
    ),
    "intermittent": Case(
        {"kind": "intermittent", "signal": "lah1_leading", "at_s": 0.0},
        _intermittent_on,
        _intermittent_off,
    ),
    "modbus_delay": Case(
        {"kind": "modbus_delay", "delay_s": 0.05, "at_s": 0.0},
        _protocol_state(delay_s=0.05),
        _protocol_state(delay_s=0.0),
    ),
    "modbus_drop": Case({"kind": "modbus_drop", "at_s": 0.0}, _drop_on, _drop_off),
    "modbus_exception": Case(
        {"kind": "modbus_exception", "code": 4, "at_s": 0.0},
        _protocol_state(exception_code=4),
        _protocol_state(exception_code=None),
    ),
    "modbus_reset": Case(
        {"kind": "modbus_reset", "at_s": 0.0}, _reset_on, _reset_after, undo=False
    ),
    "gateway_reboot": Case(
        {"kind": "gateway_reboot", "offline_s": 2.0, "at_s": 1.0},
        _reboot_on,
        _reboot_after,
        undo=False,
        before=_outputs_on,
    ),
    "freeze_inputs": Case({"kind": "freeze_inputs", "at_s": 0.0}, _freeze_on, _freeze_off),
    "foreign_writer": Case(
        {"kind": "foreign_writer", "at_s": 0.0, "duration_s": 1.0},
        _foreign_on,
        _foreign_off,
        before=_controller_connected,
    ),
    "can_drop": Case(
        {"kind": "can_drop", "rate": 1.0, "can_ids": [0x181], "at_s": 0.0},
        _can_drop_on,
        _delivered(0x181, 0x182),
    ),
    "can_delay": Case(
        {"kind": "can_delay", "delay_s": 0.02, "at_s": 0.0}, _can_delay_on, _delivered(0x181)
    ),
    "can_silence": Case(
        {"kind": "can_silence", "node": 2, "at_s": 0.0}, _silence_on, _delivered(0x182, 0x702)
    ),
    "bus_off": Case(
        {"kind": "bus_off", "off_s": 0.5, "at_s": 0.0}, _bus_off_on, _bus_off_after, undo=False
    ),
    "drive_trip": Case(
        {"kind": "drive_trip", "node": 1, "cause": "following_error", "at_s": 0.0},
        _trip_on,
        _trip_after,
        undo=False,
    ),
    "drive_frozen_velocity": Case(
        {"kind": "drive_frozen_velocity", "node": 2, "at_s": 0.0},
        _frozen_on,
        _frozen_off,
        before=_spin_c2,
    ),
    "drive_heartbeat_stop": Case(
        {"kind": "drive_heartbeat_stop", "node": 3, "at_s": 0.0}, _heartbeat_on, _heartbeat_off
    ),
    "drive_local_speed": Case(
        {"kind": "drive_local_speed", "node": 1, "speed_m_s": 0.3, "at_s": 0.0},
        _recorded("overrides", [(1, 0.3)]),
        _recorded("overrides", [(1, 0.3), (1, None)]),
    ),
    "beam_stuck_blocked": Case(
        {"kind": "beam_stuck_blocked", "array": "lah1", "beam": 40, "at_s": 0.0},
        _recorded("plant_inputs", [{"lah1_stuck_blocked_beam": 40}]),
        _recorded(
            "plant_inputs", [{"lah1_stuck_blocked_beam": 40}, {"lah1_stuck_blocked_beam": 0}]
        ),
    ),
    "beam_stuck_made": Case(
        {"kind": "beam_stuck_made", "array": "lav", "beam": 7, "at_s": 0.0},
        _recorded("plant_inputs", [{"lav_stuck_made_beam": 7}]),
        _recorded("plant_inputs", [{"lav_stuck_made_beam": 7}, {"lav_stuck_made_beam": 0}]),
    ),
    "host_load": Case(
        {"kind": "host_load", "processes": 2, "duty": 0.5, "at_s": 0.0, "duration_s": 1.0},
        _busy_on,
        _busy_off,
    ),
    "plant_inputs": Case(
        {
            "kind": "plant_inputs",
            "values": {"obj1_walk_speed_m_s": -0.05},
            "at_s": 0.0,
            "duration_s": 1.0,
        },
        _recorded("plant_inputs", [{"obj1_walk_speed_m_s": -0.05}]),
        # put back to the value it had when the fault began
        _recorded("plant_inputs", [{"obj1_walk_speed_m_s": -0.05}, {"obj1_walk_speed_m_s": 0.0}]),
    ),
}


def test_the_registry_holds_exactly_the_kinds_of_the_issue() -> None:
    assert {name: entry.group for name, entry in REGISTRY.items()} == EXPECTED_KINDS
    assert all(entry.name == name for name, entry in REGISTRY.items())
    assert set(CASES) == set(REGISTRY)  # every kind has its test case below


@pytest.mark.parametrize("name", list(REGISTRY))
def test_each_kind_acts_on_its_emulator_and_undoes(rig: Rig, name: str) -> None:
    case = CASES[name]
    fault = FAULT_ADAPTER.validate_python(case.entry)
    assert type(fault) is REGISTRY[name].model
    targets = rig.targets(REGISTRY[name].group)  # its group's port only
    fault.check(targets)
    case.before(rig)
    undo = fault.apply(targets, seed=3)
    case.on(rig, fault)
    if case.undo:
        assert undo is not None
        undo()
    else:
        assert undo is None
    case.off(rig, fault)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_a_kind_is_refused_where_its_group_has_no_port(rig: Rig, name: str) -> None:
    fault = FAULT_ADAPTER.validate_python(CASES[name].entry)
    others = [g for g in Group if g not in (REGISTRY[name].group, Group.SENSOR, Group.PLANT)]
    targets = rig.targets(others[0])
    with pytest.raises(FaultError, match=rf"faults\[0\] \({name}\): it acts on "):
        FaultScheduler([fault], targets=targets)


def test_a_foreign_writer_is_refused_where_the_controller_holds_the_permission(
    rig: Rig,
) -> None:
    rig.gateway.connect(connection_id=1)
    assert _controller_write(rig, 0b0100) is None  # the default station: the first writer holds
    fault = FAULT_ADAPTER.validate_python({"kind": "foreign_writer", "at_s": 0.0})
    undo = fault.apply(rig.targets(Group.MODBUS), seed=0)
    assert rig.foreign == [(0x1130, 0x01), (0x0800, 0x01)]
    assert rig.gateway.outputs(3) == (False, False, True, False)  # untouched
    assert undo is not None
    undo()


def test_a_drive_trip_by_default_is_an_overcurrent(rig: Rig) -> None:
    fault = FAULT_ADAPTER.validate_python({"kind": "drive_trip", "node": 2, "at_s": 0.0})
    assert fault.apply(rig.targets(Group.DRIVE), seed=0) is None
    rig.tick(by_s=0.01, node=2)
    assert rig.drives[2].state is State402.FAULT
    emcy = [f for f in rig.heard() if f.arbitration_id == 0x82]
    assert [bytes(f.data[:2]) for f in emcy] == [bytes.fromhex("1023")]  # 0x2310 LE


def test_faults_on_what_the_rig_does_not_have_are_refused_before_the_run(rig: Rig) -> None:
    trip = FAULT_ADAPTER.validate_python({"kind": "drive_trip", "node": 9, "at_s": 1.0})
    with pytest.raises(FaultError, match=r"faults\[0\] \(drive_trip\): no drive with node id 9"):
        FaultScheduler([trip], targets=rig.targets(Group.DRIVE))
    # a station without the lav trailing edge wired
    text = DEFAULT_STATION_PATH.read_text(encoding="utf-8")
    text = text.replace("signal: lav_trailing_V", 'signal: "off"')
    station = parse_station(yaml.safe_load(text), source="test")
    gateway = Bl20Gateway(station=station, start_at_s=rig.clock.now_s())
    broken = FAULT_ADAPTER.validate_python(
        {"kind": "noise", "signals": ["lav_leading", "lav_trailing"], "rms": 0.1, "at_s": 1.0}
    )
    with pytest.raises(FaultError, match="signal lav_trailing feeds no channel"):
        FaultScheduler([broken], targets=FaultTargets(gateway=gateway, clock=rig.clock))


# ---------------------------------------------------------------- frames held off the bus


RPDO_C1 = frozenset({0x201})


@pytest.mark.parametrize(
    ("fields", "held_s"),
    [
        ({"kind": "bus_off", "off_s": 1.0}, 0.0),
        ({"kind": "can_drop", "rate": 0.5}, 0.0),
        ({"kind": "can_drop", "rate": 1.0, "can_ids": [0x201, 0x181]}, 0.0),
        ({"kind": "can_drop", "rate": 1.0, "can_ids": [0x181]}, None),
        ({"kind": "can_delay", "delay_s": 0.3}, 0.3),
        ({"kind": "can_delay", "delay_s": 0.3, "can_ids": [0x181, 0x281]}, None),
        ({"kind": "can_silence", "node": 1}, None),  # the node's own frames, not the master's
        ({"kind": "drive_trip", "node": 1, "cause": "overcurrent"}, None),
        ({"kind": "wire_break", "signal": "lah1_leading"}, None),
    ],
)
def test_which_faults_can_keep_the_controllers_frames_from_a_drive(
    fields: dict[str, Any], held_s: float | None
) -> None:
    """rig.evaluate.facts.standing_owed owes no stop over frames a fault holds."""
    fault = FAULT_ADAPTER.validate_python({"at_s": 1.0, **fields})
    assert fault.holds_frames_s(RPDO_C1) == held_s


@pytest.mark.parametrize(
    ("fields", "owed_until_s"),
    [
        ({"kind": "drive_heartbeat_stop", "node": 2, "duration_s": 2.0}, 3.0),
        ({"kind": "wire_break", "signal": "lah1_leading"}, 9.0),  # stays: the run's end
        ({"kind": "bus_off", "off_s": 0.5}, 1.5),  # ends by itself
        ({"kind": "gateway_reboot", "offline_s": 2.0}, 3.0),
        ({"kind": "drive_trip", "node": 1}, 1.0),  # until the reset: FAULT on the bus tells
    ],
)
def test_how_long_a_safe_state_is_owed_by_the_schedule(
    fields: dict[str, Any], owed_until_s: float
) -> None:
    fault = FAULT_ADAPTER.validate_python({"at_s": 1.0, **fields})
    assert fault.safe_owed_until_s(9.0) == owed_until_s
