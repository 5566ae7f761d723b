"""The controller's gateway side against the rig's BL20-PG-EN emulator (``hilrig
gateway``, another process on 127.0.0.1): the station map, scaling and diagnostics of
plant.yaml must read the emulated default station correctly."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from pymodbus.client import ModbusTcpClient

from controller.clock import MonotonicClock
from controller.config import GatewayConfig
from controller.errors import GatewayError
from controller.modbus_io import GatewayClient
from controller.scaling import ChannelStatus
from controller.station import StationReading, decode_image
from tests.controller.fakes import EmulatedGateway
from tests.controller.helpers import lah_mA, plant_config

# Process start-up and the module's 20 Hz input filter settling on a loaded machine.
SETTLE_S = 15.0


@pytest.fixture
def gateway(request: pytest.FixtureRequest) -> Iterator[EmulatedGateway]:
    emulated = EmulatedGateway(request.param)
    try:
        yield emulated
    finally:
        emulated.stop()


def settled_reading(port: int, predicate: object) -> StationReading:
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {**cfg.gateway.model_dump(), "host": "127.0.0.1", "port": port, "request_timeout_s": 1.0}
    )
    client = GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())
    reading = None
    try:
        deadline = time.monotonic() + SETTLE_S
        while time.monotonic() < deadline:
            try:
                image = client.read_inputs(now_s=time.monotonic())
            except GatewayError:
                time.sleep(0.1)
                continue
            reading = decode_image(image=image, station=cfg.station, sensors=cfg.sensors)
            if callable(predicate) and predicate(reading):
                return reading
            time.sleep(0.05)
    finally:
        client.close()
    raise AssertionError(f"reading did not settle: {reading}")


@pytest.mark.parametrize(
    "gateway",
    [
        {
            "lah1_leading_mA": lah_mA(60),
            "lah1_trailing_mA": lah_mA(11),
            "lah2_leading_mA": 4.0,
            "lah2_trailing_mA": 4.0,
            "lav_leading_V": 5.0,
            "lav_trailing_V": 10.0 / 128,
        }
    ],
    indirect=True,
)
def test_default_station_reads_as_the_plant_config_expects(gateway: EmulatedGateway) -> None:
    reading = settled_reading(
        gateway.port,
        lambda r: (
            r.lah1 is not None
            and r.channels["lah1_leading"].beam == 60
            and r.channels["lah1_trailing"].beam == 11
            and r.lav_last_beam == 64
        ),
    )
    assert reading.faults == ()
    assert reading.status_word == 0
    assert reading.lah1 is not None
    assert reading.lah1.leading_m == pytest.approx(59 * 0.005)
    assert reading.lah1.trailing_m == pytest.approx(10 * 0.005)
    assert reading.lah2 is not None
    assert not reading.lah2.occupied
    assert (reading.lav_first_beam, reading.lav_last_beam) == (1, 64)
    # the output word lands in the output image at 0x0800
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {
            **cfg.gateway.model_dump(),
            "host": "127.0.0.1",
            "port": gateway.port,
            "request_timeout_s": 1.0,
        }
    )
    client = GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())
    try:
        client.write_outputs(now_s=0.0, word=0b0101)
    finally:
        client.close()
    check = ModbusTcpClient("127.0.0.1", port=gateway.port, timeout=1.0)
    try:
        assert check.connect()
        assert check.read_holding_registers(0x0800, count=1).registers == [0b0101]
    finally:
        check.close()


@pytest.mark.parametrize("gateway", [{"lah2_leading_mA": 1.0}], indirect=True)
def test_wire_break_on_the_emulator_is_a_sensor_fault(gateway: EmulatedGateway) -> None:
    reading = settled_reading(
        gateway.port,
        lambda r: r.channels["lah2_leading"].status is ChannelStatus.WIRE_BREAK,
    )
    assert any(f.startswith("lah2_leading: wire-break") for f in reading.faults)
    assert reading.lah2 is None


def test_the_bytes_on_the_wire_are_counted_exactly() -> None:
    emulated = EmulatedGateway({"lah1_leading_mA": 4.0})
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {
            **cfg.gateway.model_dump(),
            "host": "127.0.0.1",
            "port": emulated.port,
            "request_timeout_s": 1.0,
            "claim_write_permission": False,
            "watchdog_preset_ms": None,
            "verify_outputs": False,
        }
    )
    clock = MonotonicClock()
    client = GatewayClient(gateway=gw, station=cfg.station, clock=clock)
    try:
        deadline = time.monotonic() + SETTLE_S
        reads = 0
        while reads == 0 and time.monotonic() < deadline:  # the emulator starting up
            try:
                client.read_inputs(now_s=time.monotonic())
                reads = 1
            except GatewayError:
                time.sleep(0.1)
        assert reads == 1
        tcp = clock.traffic.counts()["tcp"]
        # The connection that answered is the newest entry (earlier attempts, if any,
        # were refused before a byte went out).
        key = list(tcp)[-1]
        assert key.startswith("127.0.0.1:")
        # FC 3, 10 registers. Request: MBAP (transaction 2, protocol 2, length 2, unit 1)
        # + function 1 + address 2 + count 2 = 12 bytes. Answer: MBAP 7 + function 1 +
        # byte count 1 + 10 x 2 data = 29 bytes.
        assert tcp[key] == {"sent": 12, "read": 29}
        client.write_outputs(now_s=time.monotonic(), word=0b0100)
        # FC 6: MBAP 7 + function 1 + address 2 + value 2 = 12 bytes, echoed in full
        assert clock.traffic.counts()["tcp"][key] == {"sent": 24, "read": 41}
    finally:
        client.close()
        emulated.stop()
