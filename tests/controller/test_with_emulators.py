"""The controller's DriveBus against the rig's real CiA 402 drive emulators
(emulators/cia402_drive.py, run by ``hilrig drives`` in another process) through the
socketcand hub (emulators/can_hub.py) on 127.0.0.1: the architecture's CAN path."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import canopen
import pytest

from controller.config import CanConfig
from controller.drives import DriveBus, DriveRole
from tests.canbus.conftest import HubHandle, Peer, python_peer, start_hub, stop_hub
from tests.controller.helpers import plant_config

# The drives run in another process with a first-order plant; on a loaded 2-core
# machine start-up and frames can stall: 10 s is a generous bound for each wait.
WAIT_S = 10.0


def wait_for(predicate: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


@pytest.fixture
def emulated() -> Iterator[tuple[DriveBus, HubHandle]]:
    hub = start_hub()
    peer = Peer(python_peer("rig.cli", "drives", "--bus", hub.url))
    cfg = plant_config()
    can_cfg = CanConfig.model_validate(
        {
            **cfg.can.model_dump(),
            "interface": "socketcand",
            "channel": "can0",
            "bitrate": None,
            "options": {"host": "127.0.0.1", "port": hub.port},
            "sdo_timeout_s": 1.0,
            "enable_timeout_s": 5.0,
        }
    )
    bus = DriveBus(config=can_cfg, singulation=cfg.singulation, clock=time.monotonic)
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
