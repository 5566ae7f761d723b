"""The controller's DriveBus against the rig's real CiA 402 drive emulators
(emulators/canbus/cia402_drive.py, run by ``hilrig drives`` in another process) through the
socketcand hub (emulators/canbus/hub.py) on 127.0.0.1: the architecture's CAN path."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import canopen
import pytest
import yaml
from pymodbus.client import ModbusTcpClient

from controller.clock import MonotonicClock
from controller.config import CanConfig, with_endpoints
from controller.drives import DriveBus, DriveRole
from emulators.canbus.hub import CanFrame
from tests.canbus.conftest import HubHandle, Peer, python_peer, start_hub, stop_hub
from tests.controller import helpers
from tests.controller.fakes import REPO, EmulatedGateway
from tests.controller.helpers import plant_config

# The drives run in another process with a first-order plant; on a loaded 2-core
# machine start-up and frames can stall: 10 s is a generous bound for each wait.
WAIT_S = 10.0


def wait_for(predicate: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
    return helpers.wait_for(predicate, timeout_s, interval_s=0.02)


def hub_can_config(can: CanConfig, *, port: int, **over: float) -> CanConfig:
    """``can`` pointed at the test hub on 127.0.0.1:``port`` (socketcand), ``over`` set."""
    return CanConfig.model_validate(
        {
            **can.model_dump(),
            "interface": "socketcand",
            "channel": "can0",
            "bitrate": None,
            "options": {"host": "127.0.0.1", "port": port},
            **over,
        }
    )


@pytest.fixture
def emulated() -> Iterator[tuple[DriveBus, HubHandle]]:
    hub = start_hub()
    peer = Peer(python_peer("rig.cli", "drives", "--bus", hub.url))
    cfg = plant_config()
    can_cfg = hub_can_config(cfg.can, port=hub.port, sdo_timeout_s=1.0, enable_timeout_s=5.0)
    bus = DriveBus(config=can_cfg, singulation=cfg.singulation, clock=MonotonicClock())
    try:
        bus.open()
        yield bus, hub
    finally:
        bus.close()
        peer.stop()
        stop_hub(hub)


def inject(hub: HubHandle, *, node_id: int, value: int) -> None:
    """Write the emulator's fault-injection object 0x2100 from a separate SDO client."""
    network = canopen.Network()
    network.connect(interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0")
    try:
        node = network.add_node(node_id, canopen.ObjectDictionary())
        node.sdo.RESPONSE_TIMEOUT = 2.0
        node.sdo.download(0x2100, 0, bytes([value]))
    finally:
        network.disconnect()


def test_enable_speed_trigger_fault_and_reset_against_the_emulators(
    emulated: tuple[DriveBus, HubHandle],
) -> None:
    bus, hub = emulated
    bus.start()
    bus.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    assert wait_for(
        lambda: abs(bus.actuals(DriveRole.C1, now_s=time.monotonic()).velocity_m_s - 0.3) < 0.01
    )
    assert wait_for(
        lambda: abs(bus.actuals(DriveRole.C2, now_s=time.monotonic()).velocity_m_s - 0.46) < 0.01
    )
    c1 = bus.actuals(DriveRole.C1, now_s=time.monotonic())
    assert c1.fault is None
    assert c1.heartbeat_ok
    start = bus.singulator_position_counts()
    bus.trigger()
    target = bus.singulator_target_counts()
    assert target == start + 1571
    # the drum moves one finger pitch (its position actual reaches the new set-point)
    assert wait_for(lambda: abs(bus.singulator_position_counts() - target) <= 5)

    inject(hub, node_id=2, value=1)  # overcurrent trip: FAULT + EMCY 0x2310
    assert wait_for(lambda: bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault is not None)
    bus.reset_faults()
    assert wait_for(lambda: bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault is None)

    inject(hub, node_id=1, value=4)  # the C1 drive stops its heartbeat
    assert wait_for(lambda: not bus.actuals(DriveRole.C1, now_s=time.monotonic()).heartbeat_ok)


def test_unchanged_controller_process_runs_against_the_emulated_station(tmp_path: Path) -> None:
    # The whole field interface emulated: hub + `hilrig drives` + `hilrig gateway`, and the
    # controller as its own process with plant.yaml re-pointed by with_endpoints only.
    hub = start_hub()
    drives = Peer(python_peer("rig.cli", "drives", "--bus", hub.url))
    gateway = EmulatedGateway(
        {
            "lah1_leading_mA": 4.0,
            "lah1_trailing_mA": 4.0,
            "lah2_leading_mA": 4.0,
            "lah2_trailing_mA": 4.0,
            "lav_leading_V": 0.0,
            "lav_trailing_V": 0.0,
        }
    )
    log_path = tmp_path / "events.jsonl"
    cfg = with_endpoints(
        plant_config(),
        gateway_host="127.0.0.1",
        gateway_port=gateway.port,
        can_interface="socketcand",
        can_channel="can0",
        can_options={"host": "127.0.0.1", "port": hub.port},
    )
    data = cfg.model_dump(mode="json")
    data["log"]["path"] = str(log_path)
    config_path = tmp_path / "rig-controller.yaml"
    config_path.write_text(yaml.safe_dump(data))
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.main", "--config", str(config_path)],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:

        def events() -> list[dict[str, object]]:
            if not log_path.exists():
                return []
            return [json.loads(x) for x in log_path.read_text().splitlines() if x]

        assert wait_for(lambda: any(e["event"] == "drives_enabled" for e in events()), 20.0)
        # running: no safe state after enabling, the lamp toggles on the emulated do2
        check = ModbusTcpClient("127.0.0.1", port=gateway.port, timeout=1.0)
        try:
            assert check.connect()
            seen: set[int] = set()

            def lamp_toggled() -> bool:
                seen.add(check.read_holding_registers(0x0800, count=1).registers[0] & 0b100)
                return seen == {0, 0b100}

            assert wait_for(lamp_toggled, 10.0)
        finally:
            check.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15.0) == 0
        names = [e["event"] for e in events()]
        assert names[-1] == "controller_stopped"
        assert "safe_state_entered" not in names[names.index("drives_enabled") :]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
        gateway.stop()
        drives.stop()
        stop_hub(hub)


def test_the_402_walk_matches_the_emulated_drives(emulated: tuple[DriveBus, HubHandle]) -> None:
    bus, hub = emulated
    frames: list[CanFrame] = []
    hub.call(lambda: hub.hub.add_tap(frames.append))

    def controlwords(node_id: int) -> list[int]:
        return [
            int.from_bytes(f.data[:2], "little")
            for f in list(frames)
            if f.can_id == 0x200 + node_id
        ]

    bus.start()
    for role in DriveRole:
        assert bus.statusword(role) & 0x6F == 0x27, role  # OPERATION ENABLED
    # from SWITCH ON DISABLED (after NMT start): one controlword per transition, none refused
    assert wait_for(lambda: all(controlwords(n) == [0x0006, 0x0007, 0x000F] for n in (1, 2, 3)))
    inject(hub, node_id=2, value=1)  # overcurrent trip: fault reaction, then FAULT
    assert wait_for(lambda: bus.statusword(DriveRole.C2) & 0x4F == 0x08)
    bus.reset_faults()
    assert bus.statusword(DriveRole.C2) & 0x6F == 0x27
    assert wait_for(
        lambda: controlwords(2)[3:] == [0x0000, 0x0080, 0x0006, 0x0007, 0x000F]
    )  # the rising bit 7 (transition 15), then 2, 3, 4
    assert controlwords(1) == controlwords(3) == [0x0006, 0x0007, 0x000F]


def test_conveyor_tpdos_keep_their_inhibit_time_and_the_drum_tpdo2_is_off(
    emulated: tuple[DriveBus, HubHandle],
) -> None:
    # The controller writes an 8 ms inhibit time into the conveyors' TPDOs and declares
    # the drum's TPDO2 not valid: with both belts running, each conveyor TPDO goes out
    # every 8 ms (not every 2 ms drive tick), and 0x283 never.
    bus, hub = emulated
    frames: list[CanFrame] = []
    bus.start()
    bus.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    assert wait_for(
        lambda: abs(bus.actuals(DriveRole.C2, now_s=time.monotonic()).velocity_m_s - 0.46) < 0.01
    )
    hub.call(lambda: hub.hub.add_tap(frames.append))
    time.sleep(1.0)
    window = list(frames)
    span_s = window[-1].received_at_s - window[0].received_at_s
    assert span_s >= 0.9
    for cob_id in (0x181, 0x281, 0x182, 0x282):
        stamps = [f.received_at_s for f in window if f.can_id == cob_id]
        # at most one per 8 ms; 500/s without it
        assert len(stamps) <= span_s / 0.008 + 3, hex(cob_id)
        assert len(stamps) >= span_s / 0.010 * 0.5, hex(cob_id)  # the event timer's pace
    assert not [f for f in window if f.can_id == 0x283]


def test_every_frame_is_counted_sent_and_taken_in() -> None:
    # The hub delivers each frame to every client but its sender: what the controller
    # takes in is what the other client sent; what it sends, the hub receives from it.
    hub = start_hub()
    frames: list[CanFrame] = []
    hub.call(lambda: hub.hub.add_tap(frames.append))
    cfg = plant_config()
    can_cfg = hub_can_config(cfg.can, port=hub.port)
    clock = MonotonicClock()
    bus = DriveBus(config=can_cfg, singulation=cfg.singulation, clock=clock)
    other: can.BusABC | None = None
    try:
        bus.open()
        bus.command_speeds(c1_speed_m_s=0.1, c2_speed_m_s=0.2)  # RPDO1 of C1 and C2
        assert wait_for(lambda: any(f.can_id == 0x202 for f in list(frames)))
        controller = next(f.sender for f in frames if f.can_id == 0x201)
        other = can.Bus(
            interface="socketcand", host="127.0.0.1", port=hub.port, channel="can0", tcp_tune=True
        )
        for k in range(40):  # frames nobody subscribes to, and heartbeats canopen handles
            other.send(can.Message(arbitration_id=0x123, data=[k], is_extended_id=False))
            other.send(can.Message(arbitration_id=0x701, data=[0x05], is_extended_id=False))

        def delivered_to_controller() -> int:
            return sum(1 for f in list(frames) if f.sender != controller)

        assert wait_for(lambda: delivered_to_controller() == 80)
        assert wait_for(lambda: clock.traffic.counts()["can_taken"] == 80)
        counts = clock.traffic.counts()
        assert counts["can_taken"] == delivered_to_controller() == 80
        assert counts["can_sent"] == sum(1 for f in frames if f.sender == controller) == 2
    finally:
        if other is not None:
            other.shutdown()
        bus.close()
        stop_hub(hub)
