"""The drives on another python-can interface (emulators/canbus/bus_attachment.py):
python-can's in-process ``virtual`` bus stands in for a real adapter. The production
controller's CAN side (controller/drives.py, its config's ``can.interface: virtual``)
enables them, runs the belts and triggers the drum; the record and the bus faults act
in the drives' send and receive path, where no hub sees the frames."""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from common.clock import MonotonicClock
from controller import clock as controller_clock
from controller.config import CanConfig
from controller.drives import DriveBus, DriveRole
from emulators.canbus.asc_recorder import CanRecorder
from emulators.canbus.bus_attachment import (
    DRIVES_SENDER,
    AttachedBus,
    CanSpecError,
    parse_can_spec,
)
from emulators.canbus.cia402_drive import Cia402Drive, build_rig_drives
from emulators.canbus.cia402_state_machine import State402
from emulators.canbus.drive_host import DriveHost
from emulators.canbus.drive_port import FirstOrderPlant
from emulators.canbus.hub import CanFrame
from tests.canbus.conftest import LoopThread
from tests.controller.helpers import plant_config

# Across threads on a loaded 2-core machine: 3 s against the 10 ms TPDO event timer and
# the 100 ms heartbeat (the controller's heartbeat timeout is 0.5 s here).
WAIT_S = 3.0


def wait_for(predicate: Callable[[], bool], *, what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        time.sleep(0.01)


@dataclass
class Bench:
    loop: LoopThread
    attached: AttachedBus
    drives: list[Cia402Drive]
    controller: DriveBus
    frames: list[CanFrame]
    recorder: CanRecorder
    asc: Path


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    channel = f"att-{uuid.uuid4().hex}"
    clock = MonotonicClock()
    loop = LoopThread()
    attached = AttachedBus(spec=parse_can_spec(f"virtual:{channel}"), clock=clock, bitrate=500_000)
    frames: list[CanFrame] = []
    attached.add_tap(frames.append)
    recorder = CanRecorder(path=tmp_path / "can.asc")

    def record(frame: CanFrame) -> None:
        if not recorder._file.closed:
            recorder(frame)

    attached.add_tap(record)
    drives = build_rig_drives(plant=FirstOrderPlant(start_s=clock.now_s()), clock=clock)
    host = DriveHost(bus_url=attached, drives=drives, clock=clock, path=attached)
    config = plant_config()
    can_config = CanConfig.model_validate(
        {**config.can.model_dump(), "interface": "virtual", "channel": channel}
    )
    controller = DriveBus(
        config=can_config, singulation=config.singulation, clock=controller_clock.MonotonicClock()
    )
    try:
        loop.run(host.start())
        controller.open()
        yield Bench(
            loop=loop,
            attached=attached,
            drives=drives,
            controller=controller,
            frames=frames,
            recorder=recorder,
            asc=tmp_path / "can.asc",
        )
    finally:
        controller.close()
        loop.run(host.close())
        loop.call(attached.close)
        recorder.close()
        loop.close()


def _speed(bench: Bench, role: DriveRole) -> float:
    return bench.controller.actuals(role, now_s=time.monotonic()).velocity_m_s


def test_a_controller_on_the_virtual_bus_enables_runs_and_triggers_the_drives(
    bench: Bench,
) -> None:
    bench.controller.start()  # SDO configuration and the CiA 402 walk, on that bus
    states = bench.loop.call(lambda: [d.state for d in bench.drives])
    assert states == [State402.OPERATION_ENABLED] * 3
    bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    wait_for(lambda: math.isclose(_speed(bench, DriveRole.C1), 0.3, abs_tol=0.002), what="C1")
    wait_for(lambda: math.isclose(_speed(bench, DriveRole.C2), 0.46, abs_tol=0.002), what="C2")
    bench.controller.trigger()
    bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    wait_for(
        lambda: bench.loop.call(lambda: bench.drives[2].set_points_accepted) == 1, what="set-point"
    )
    # the record is that path's view of the bus: the controller's frames and the drives'
    frames = bench.loop.call(lambda: list(bench.frames))
    senders = {f.sender for f in frames}
    assert senders == {DRIVES_SENDER, str(bench.attached.spec)}
    received = [f for f in frames if f.sender != DRIVES_SENDER]
    assert any(f.can_id == 0x203 and f.data[0] & 0x10 for f in received)  # the trigger frame
    assert any(f.can_id == 0x181 for f in frames if f.sender == DRIVES_SENDER)  # C1's TPDO1


def test_faults_act_in_the_drives_send_and_receive_path(bench: Bench) -> None:
    bench.controller.start()
    bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    wait_for(lambda: math.isclose(_speed(bench, DriveRole.C2), 0.46, abs_tol=0.002), what="C2")
    # receive path: the controller's RPDO1 to C2 lost, so C2 keeps its old target
    rule = bench.loop.call(lambda: bench.attached.faults.drop_frames(rate=1.0, can_ids=[0x202]))
    dropped_from = bench.loop.call(lambda: len(bench.frames))
    for _ in range(10):
        bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.2)
        time.sleep(0.04)
    assert math.isclose(_speed(bench, DriveRole.C2), 0.46, abs_tol=0.002)
    assert bench.loop.call(lambda: bench.attached.stats.frames_dropped) >= 10
    after = bench.loop.call(lambda: bench.frames[dropped_from:])
    assert not any(f.can_id == 0x202 for f in after)  # lost: not on the record either
    bench.loop.call(lambda: bench.attached.faults.remove(rule))
    bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.2)
    wait_for(lambda: math.isclose(_speed(bench, DriveRole.C2), 0.2, abs_tol=0.002), what="C2 0.2")
    # send path: node 1 silenced, so the controller loses its heartbeat and its TPDOs
    bench.loop.call(lambda: bench.attached.faults.silence_node(node_id=1))
    wait_for(
        lambda: not bench.controller.actuals(DriveRole.C1, now_s=time.monotonic()).heartbeat_ok,
        what="C1's heartbeat lost",
    )
    assert bench.controller.actuals(DriveRole.C2, now_s=time.monotonic()).heartbeat_ok
    bench.loop.call(lambda: bench.attached.faults.unsilence_node(node_id=1))
    wait_for(
        lambda: bench.controller.actuals(DriveRole.C1, now_s=time.monotonic()).heartbeat_ok,
        what="C1's heartbeat back",
    )
    # bus-off: the drives neither send nor receive for that long
    bench.loop.call(lambda: bench.attached.bus_off(duration_s=1.0))
    wait_for(
        lambda: not bench.controller.actuals(DriveRole.C2, now_s=time.monotonic()).heartbeat_ok,
        what="every heartbeat lost in the bus-off",
    )


def test_the_record_reads_back_as_asc(bench: Bench) -> None:
    bench.controller.start()
    bench.controller.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    time.sleep(0.2)

    def stop_recording() -> list[tuple[int, bytes]]:
        bench.recorder.close()  # in the loop: no frame is recorded while it closes
        return [(f.can_id, bytes(f.data)) for f in bench.frames]

    recorded = bench.loop.call(stop_recording)
    assert len(recorded) > 50
    with can.ASCReader(str(bench.asc)) as reader:
        read = [(m.arbitration_id, bytes(m.data)) for m in reader]
    assert read[: len(recorded)] == recorded
    assert {0x201, 0x181, 0x701}.issubset({can_id for can_id, _ in read})


def test_can_specs_parse_into_python_can_interfaces() -> None:
    spec = parse_can_spec("socketcan:can0")
    assert (spec.interface, spec.channel, spec.options) == ("socketcan", "can0", {})
    spec = parse_can_spec("pcan:PCAN_USBBUS1")
    assert (spec.interface, spec.channel) == ("pcan", "PCAN_USBBUS1")
    spec = parse_can_spec("socketcand:10.0.0.5:29536")
    assert (spec.interface, spec.channel) == ("socketcand", "can0")
    assert spec.options == {"host": "10.0.0.5", "port": 29536}
    assert str(spec) == "socketcand:10.0.0.5:29536"
    for bad in ("can0", "socketcan:", ":can0", "socketcand:host", "socketcand:h:0"):
        with pytest.raises(CanSpecError):
            parse_can_spec(bad)
