"""The default station guards its outputs (emulators/bl20/stations/default.yaml): one
connection holds the write permission, others are refused with exception 01, and idle
or half-open connections are closed after the connection timeout (0x1131), so that
they cannot hold the 8 connections or the permission for ever."""

from __future__ import annotations

import socket
import struct
import time

from controller.clock import MonotonicClock
from controller.config import GatewayConfig
from controller.modbus_io import GatewayClient
from tests.conformance.mbap import adu
from tests.controller.helpers import plant_config
from tests.gateway.helpers import ThreadedServer, default_station

OUTPUT = 0x0800
TIMEOUT_S = 5  # the default station's 0x1131


def write(sock: socket.socket, address: int, value: int, tid: int = 1) -> int | None:
    """FC 6 on a blocking socket: the exception code, or None when it was taken."""
    sock.sendall(adu(transaction_id=tid, pdu=struct.pack(">BHH", 6, address, value)))
    reply = sock.recv(260)
    return reply[8] if reply[7] & 0x80 else None


def closed_by_peer(sock: socket.socket, timeout_s: float) -> bool:
    sock.settimeout(timeout_s)
    try:
        return sock.recv(1) == b""
    except ConnectionError:
        return True
    except TimeoutError:
        return False


def test_the_default_station_is_one_writer_with_a_timeout() -> None:
    gw = default_station().gateway
    assert (gw.connection_mode, gw.connection_timeout_s) == (1, TIMEOUT_S)


def test_a_second_client_is_refused_while_the_first_holds_the_permission() -> None:
    with (
        ThreadedServer() as srv,
        socket.create_connection(("127.0.0.1", srv.port), timeout=2.0) as first,
        socket.create_connection(("127.0.0.1", srv.port), timeout=2.0) as second,
    ):
        assert write(first, OUTPUT, 0b0001) is None  # its first write takes the permission
        assert write(second, OUTPUT, 0b0010) == 0x01
        assert write(second, 0x1130, 0x0000) == 0x01  # nor can it open the station up
        assert srv.call(lambda: srv.gateway.read_registers(address=OUTPUT, count=1)) == [1]
        assert srv.call(lambda: srv.gateway.read_registers(address=0x1130, count=1)) == [1]
        first.close()
        time.sleep(0.2)  # the server sees the close
        assert write(second, OUTPUT, 0b0010) is None  # free again: the next writer holds it
        assert srv.call(lambda: srv.gateway.outputs(3)) == (False, True, False, False)


def test_eight_idle_sockets_do_not_lock_the_controller_out() -> None:
    cfg = plant_config()
    with ThreadedServer() as srv:
        idle = [socket.create_connection(("127.0.0.1", srv.port), timeout=2.0) for _ in range(8)]
        try:
            assert write(idle[0], OUTPUT, 0b0001) is None  # one of them even holds the permission
            opened_at = time.monotonic()
            gateway = GatewayConfig.model_validate(
                {
                    **cfg.gateway.model_dump(),
                    "host": "127.0.0.1",
                    "port": srv.port,
                    "request_timeout_s": 0.5,
                }
            )
            client = GatewayClient(gateway=gateway, station=cfg.station, clock=MonotonicClock())
            try:
                # a ninth connection is reset at once
                ninth = socket.create_connection(("127.0.0.1", srv.port), timeout=2.0)
                assert closed_by_peer(ninth, timeout_s=2.0)
                ninth.close()
                # after the timeout every idle one is closed (allow 5 s more on a loaded box)
                for sock in idle:
                    assert closed_by_peer(sock, timeout_s=TIMEOUT_S + 5.0)
                assert time.monotonic() - opened_at >= TIMEOUT_S - 0.05
                # and the controller gets in, claims and writes
                assert len(client.read_inputs(now_s=0.0)) == 10
                client.write_outputs(now_s=0.0, word=0b0100)
                assert srv.call(lambda: srv.gateway.outputs(3)) == (False, False, True, False)
            finally:
                client.close()
        finally:
            for sock in idle:
                sock.close()
