"""GatewayClient against the BL20 emulator (tests/gateway's threaded server): write
permission (0x1130), refused writes, the claim at connect, the read-back check."""

from __future__ import annotations

import socket
import struct
from collections.abc import Iterator

import pytest

from controller.clock import MonotonicClock
from controller.config import GatewayConfig, StationConfig
from controller.errors import OutputsRefusedError
from controller.modbus_io import GatewayClient
from emulators.bl20.gateway import Bl20Gateway
from emulators.bl20.station import StationSpec
from tests.conformance.mbap import adu
from tests.controller.helpers import plant_config, wait_for
from tests.gateway.helpers import ThreadedServer, station_with, steady_gateway

OUTPUT = 0x0800


class Peer:
    """A second, blocking Modbus TCP client of the station (another master)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.tid = 0

    def write(self, address: int, value: int) -> int | None:
        """FC 6; the exception code, or None when it was taken."""
        self.tid += 1
        self.sock.sendall(adu(transaction_id=self.tid, pdu=struct.pack(">BHH", 6, address, value)))
        reply = self.sock.recv(260)
        function = reply[7]
        return reply[8] if function & 0x80 else None

    def close(self) -> None:
        self.sock.close()


def served(station: StationSpec | None = None) -> ThreadedServer:
    import time

    gateway: Bl20Gateway = steady_gateway(station=station, at_s=time.monotonic())
    return ThreadedServer(gateway=gateway)


@pytest.fixture
def bl20() -> Iterator[ThreadedServer]:
    with served() as srv:  # the default station: one writer, taken with the first write
        yield srv


def client_for(srv: ThreadedServer, **gateway: object) -> GatewayClient:
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {
            **cfg.gateway.model_dump(),
            "host": "127.0.0.1",
            "port": srv.port,
            "request_timeout_s": 0.5,
            **gateway,
        }
    )
    return GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())


def outputs(srv: ThreadedServer) -> int:
    return srv.call(lambda: srv.gateway.read_registers(address=OUTPUT, count=1)[0])


def test_a_refused_write_keeps_the_connection_and_is_tried_again(bl20: ThreadedServer) -> None:
    other = Peer(bl20.port)
    client = client_for(bl20, claim_write_permission=False, reconnect_max_s=10.0)
    try:
        assert other.write(OUTPUT, 0b0001) is None  # the other master writes first: it holds
        for k in range(5):
            assert len(client.read_inputs(now_s=0.04 * k)) == 10  # reads are allowed
            with pytest.raises(OutputsRefusedError, match="exception 01"):
                client.write_outputs(now_s=0.04 * k, word=0b0100)
        assert client.connects == 1  # not a reconnect every poll
        assert client.connected
        assert client.refusals == 5
        assert outputs(bl20) == 0b0001
        other.close()  # the holder leaves: the next write takes the permission
        assert wait_for(
            lambda: bl20.call(lambda: bl20.server is not None and bl20.server.connection_count == 1)
        )
        client.read_inputs(now_s=0.3)
        client.write_outputs(now_s=0.3, word=0b0100)
        assert outputs(bl20) == 0b0100
        assert client.connects == 1
    finally:
        client.close()
        other.close()


def test_refusals_renew_the_connection_once_every_reconnect_max(bl20: ThreadedServer) -> None:
    other = Peer(bl20.port)
    client = client_for(bl20, claim_write_permission=False, reconnect_max_s=0.5)
    try:
        assert other.write(OUTPUT, 0b0001) is None
        definite = []
        for k in range(26):  # 0 .. 1.0 s at 40 ms
            now_s = 0.04 * k
            client.read_inputs(now_s=now_s)
            with pytest.raises(OutputsRefusedError) as info:
                client.write_outputs(now_s=now_s, word=0b0100)
            definite.append(info.value.definite)
        # first refusal at 0: renewed at 0.52 (the first poll past 0.5), next due 1.02
        assert client.connects == 2
        # on the first connection every refusal is definite; on the renewed one, which
        # has not had a write taken, not (our old one might still hold the permission)
        assert definite == [True] * 13 + [False] * 13
    finally:
        client.close()
        other.close()


def test_a_station_granting_at_connect_hands_over_through_the_renewal() -> None:
    with served(station_with(connection_mode=3)) as srv:
        other = Peer(srv.port)  # connected first: it holds the permission
        client = client_for(srv, claim_write_permission=False, reconnect_max_s=0.2)
        try:
            client.read_inputs(now_s=0.0)
            with pytest.raises(OutputsRefusedError):
                client.write_outputs(now_s=0.0, word=0b0100)
            other.close()
            assert wait_for(
                lambda: srv.call(
                    lambda: srv.server is not None and srv.server.connection_count == 1
                )
            )
            # still refused on the old connection (granted at connect only) ...
            with pytest.raises(OutputsRefusedError):
                client.write_outputs(now_s=0.1, word=0b0100)
            # ... until it is renewed, 0.2 s after the first refusal
            client.write_outputs(now_s=0.2, word=0b0100)
            assert outputs(srv) == 0b0100
            assert client.connects == 2
        finally:
            client.close()
            other.close()


def test_the_claim_makes_an_open_station_one_writer() -> None:
    with served(station_with(connection_mode=0)) as srv:  # every connection may write
        client = client_for(srv, claim_write_permission=True)
        other = None
        try:
            client.read_inputs(now_s=0.0)
            # the claim goes with the connection's first output write, after the read
            assert srv.call(lambda: srv.gateway.read_registers(address=0x1130, count=1)) == [0]
            client.write_outputs(now_s=0.0, word=0b0100)
            assert srv.call(lambda: srv.gateway.read_registers(address=0x1130, count=1)) == [1]
            other = Peer(srv.port)
            assert other.write(0x1130, 0x0001) == 0x01  # cannot take it: refused
            assert other.write(OUTPUT, 0) == 0x01
            assert outputs(srv) == 0b0100
            assert not client.claim_refused
        finally:
            client.close()
            if other is not None:
                other.close()


def test_a_refused_claim_keeps_the_connection_and_says_so(bl20: ThreadedServer) -> None:
    other = Peer(bl20.port)
    client = client_for(bl20, claim_write_permission=True)
    try:
        assert other.write(OUTPUT, 0) is None
        assert len(client.read_inputs(now_s=0.0)) == 10
        with pytest.raises(OutputsRefusedError, match="claim at connect was refused"):
            client.write_outputs(now_s=0.0, word=0b0100)
        assert client.claim_refused
        assert client.connected  # kept
        assert len(client.read_inputs(now_s=0.04)) == 10  # reads go on
    finally:
        client.close()
        other.close()


def test_verify_outputs_catches_a_write_the_station_does_not_keep(bl20: ThreadedServer) -> None:
    # 0x0801 is an unused word of the output image: the station acknowledges the write
    # and ignores it (docs/gateway.md), so it reads back 0
    cfg = plant_config()
    station = StationConfig.model_validate({**cfg.station.model_dump(), "output_register": 0x0801})
    gw = GatewayConfig.model_validate(
        {**cfg.gateway.model_dump(), "host": "127.0.0.1", "port": bl20.port}
    )
    trusting = GatewayClient(gateway=gw, station=station, clock=MonotonicClock())
    checking = GatewayClient(
        gateway=gw.model_copy(update={"verify_outputs": True}),
        station=station,
        clock=MonotonicClock(),
    )
    try:
        trusting.write_outputs(now_s=0.0, word=0b0100)  # acknowledged: no error
        trusting.close()
        with pytest.raises(OutputsRefusedError, match="reads 0x0000 after writing 0x0004"):
            checking.write_outputs(now_s=0.0, word=0b0100)
        assert checking.connected
    finally:
        trusting.close()
        checking.close()


def test_unconfirmed_outputs_to_a_late_station_carry_the_claim(bl20: ThreadedServer) -> None:
    client = client_for(bl20, claim_write_permission=True, request_timeout_s=0.05)
    try:
        bl20.call(lambda: bl20.server.faults.set_delay(delay_s=0.5) if bl20.server else None)
        client.send_outputs_unconfirmed(now_s=0.0, word=0b1000)
        assert wait_for(lambda: outputs(bl20) == 0b1000)  # taken at once, answered late
        assert not client.connected
    finally:
        client.close()
