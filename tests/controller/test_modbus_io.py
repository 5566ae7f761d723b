"""GatewayClient against a real pymodbus server on 127.0.0.1: reads, writes, timeouts,
back-off and reconnect."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Iterator

import pytest

from controller.clock import MonotonicClock, Traffic, socket_key
from controller.config import GatewayConfig
from controller.errors import GatewayError, GatewayUnavailableError
from controller.modbus_io import GatewayClient
from tests.controller.fakes import GatewayServer
from tests.controller.helpers import plant_config, wait_for


@pytest.fixture
def server() -> Iterator[GatewayServer]:
    srv = GatewayServer()
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()


def client_for(server: GatewayServer, **gateway: object) -> GatewayClient:
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {
            **cfg.gateway.model_dump(),
            "host": "127.0.0.1",
            "port": server.port,
            "request_timeout_s": 0.2,
            **gateway,
        }
    )
    return GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())


def test_reads_the_image_and_writes_the_output_word(server: GatewayServer) -> None:
    server.inputs = list(range(100, 110))
    client = client_for(server)
    try:
        assert client.read_inputs(now_s=0.0) == list(range(100, 110))
        client.write_outputs(now_s=0.0, word=0b0101)
        assert server.writes == [0b0101]
    finally:
        client.close()


def test_input_registers_function_reads_the_same_image(server: GatewayServer) -> None:
    server.inputs = [7] * 10
    client = client_for(server, read_function="input")
    try:
        assert client.read_inputs(now_s=0.0) == [7] * 10
    finally:
        client.close()


def test_backoff_then_reconnect_after_the_gateway_returns(server: GatewayServer) -> None:
    client = client_for(server, reconnect_initial_s=0.1, reconnect_max_s=0.4)
    try:
        assert client.read_inputs(now_s=0.0) == [0] * 10
        server.stop()
        with pytest.raises(GatewayError):
            client.read_inputs(now_s=1.0)  # the connection was closed by the server
        requests = server.requests
        # inside the back-off nothing is sent (the server is down anyway; what matters
        # is that the adapter does not even try: it raises the "unavailable" kind)
        with pytest.raises(GatewayUnavailableError):
            client.read_inputs(now_s=1.05)
        # back-off doubles: 0.1, 0.2, 0.4, 0.4 (capped)
        now = 1.1
        expected_backoffs = [0.2, 0.4, 0.4]
        for backoff in expected_backoffs:
            with pytest.raises(GatewayError) as info:
                client.read_inputs(now_s=now)
            assert not isinstance(info.value, GatewayUnavailableError)
            assert f"next attempt in {backoff:.2f} s" in str(info.value)
            with pytest.raises(GatewayUnavailableError):
                client.read_inputs(now_s=now + backoff - 0.01)
            now += backoff
        server.start()  # same port
        server.inputs = [1] * 10
        assert client.read_inputs(now_s=now) == [1] * 10
        assert server.requests > requests
        assert client.connects == 2
    finally:
        client.close()


def test_timeout_closes_the_connection_and_the_next_read_is_clean(server: GatewayServer) -> None:
    client = client_for(server, request_timeout_s=0.1, reconnect_initial_s=0.05)
    try:
        client.read_inputs(now_s=0.0)
        server.hang = True
        started = time.monotonic()
        with pytest.raises(GatewayError):
            client.read_inputs(now_s=1.0)
        # 0.1 s timeout; 2 s bound is generous for the noisy 2-core machine
        assert time.monotonic() - started < 2.0
        assert not client.connected
        server.hang = False
        server.inputs = [5] * 10
        # a fresh connection: no late answer of the hung request can be mistaken for this one
        assert client.read_inputs(now_s=1.2) == [5] * 10
    finally:
        client.close()


def test_connection_refused_is_a_gateway_error() -> None:
    srv = GatewayServer()
    srv.start()
    port = srv.port
    srv.stop()  # nothing listens on this loopback port now
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {**cfg.gateway.model_dump(), "host": "127.0.0.1", "port": port}
    )
    client = GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())
    try:
        with pytest.raises(GatewayError, match="connect failed"):
            client.read_inputs(now_s=0.0)
    finally:
        client.close()


def test_watchdog_preset_is_written_at_every_connect(server: GatewayServer) -> None:
    client = client_for(
        server, watchdog_preset_ms=200, reconnect_initial_s=0.01, claim_write_permission=False
    )
    try:
        client.read_inputs(now_s=0.0)
        assert server.other_writes == [(0x1120, 200)]
        server.stop()
        with pytest.raises(GatewayError):
            client.read_inputs(now_s=1.0)
        server.start()
        client.read_inputs(now_s=2.0)
        assert server.other_writes == [(0x1120, 200), (0x1120, 200)]
    finally:
        client.close()


def test_no_watchdog_write_by_default(server: GatewayServer) -> None:
    client = client_for(server, claim_write_permission=False)
    try:
        client.read_inputs(now_s=0.0)
        assert server.other_writes == []
    finally:
        client.close()


def test_connection_reset_during_a_read_is_a_gateway_error() -> None:
    # A peer that answers a request with a TCP reset (a rebooting gateway): pymodbus
    # lets the ConnectionResetError out of its recv; the adapter must not.
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]

    def serve_once() -> None:
        conn, _ = listener.accept()
        with conn:
            conn.recv(256)
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))

    thread = threading.Thread(target=serve_once, name="rst-server")
    thread.start()
    cfg = plant_config()
    gw = GatewayConfig.model_validate(
        {**cfg.gateway.model_dump(), "host": "127.0.0.1", "port": port, "request_timeout_s": 1.0}
    )
    client = GatewayClient(gateway=gw, station=cfg.station, clock=MonotonicClock())
    try:
        with pytest.raises(GatewayError):
            client.read_inputs(now_s=0.0)
        assert not client.connected
    finally:
        client.close()
        thread.join(5.0)
        listener.close()


def test_a_late_gateway_is_retried_at_once_and_gets_unconfirmed_outputs(
    server: GatewayServer,
) -> None:
    # no claim: this fake hangs each connection at its first unanswered request, so an
    # unconfirmed claim would hold back the write behind it (the BL20 emulator does not:
    # test_gateway_client_bl20.py sends both to a late emulator)
    client = client_for(
        server, request_timeout_s=0.1, reconnect_initial_s=1.0, claim_write_permission=False
    )
    try:
        client.read_inputs(now_s=0.0)
        server.hang = True  # answers never come (a late gateway)
        with pytest.raises(GatewayError) as info:
            client.read_inputs(now_s=1.0)
        assert "next attempt in 0.00 s" in str(info.value)  # no back-off: it is reachable
        started = time.monotonic()
        client.send_outputs_unconfirmed(now_s=1.04, word=0b1000)
        # fire and forget: far below the 0.1 s timeout (1 s is generous for a loaded box)
        assert time.monotonic() - started < 1.0
        assert wait_for(lambda: server.writes == [0b1000])
        assert not client.connected  # dropped so that the late answer is never read
    finally:
        client.close()


class NeverReadableClock:
    """A clock standing still at 100 s whose socket wait always ends at its deadline:
    every request times out on this clock, whatever the wall clock and the server do."""

    def __init__(self) -> None:
        self.traffic = Traffic()
        self.waits: list[tuple[str, float]] = []

    def now_s(self) -> float:
        return 100.0

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        return not stop.is_set()

    def wait_readable(self, sock: socket.socket, deadline_s: float, stop: threading.Event) -> bool:
        self.waits.append((socket_key(sock), deadline_s))
        return False


def silent_gateway(connections: int) -> tuple[socket.socket, threading.Thread, list[bytes]]:
    """A listener that takes ``connections`` connections one after the other, reads
    each until the client closes it and never answers; what each sent."""
    listener = socket.create_server(("127.0.0.1", 0))
    received: list[bytes] = []

    def serve() -> None:
        for _ in range(connections):
            conn, _ = listener.accept()
            with conn:
                data = b""
                while chunk := conn.recv(256):
                    data += chunk
                received.append(data)

    thread = threading.Thread(target=serve, name="silent-gateway")
    thread.start()
    return listener, thread, received


def test_the_request_timeout_runs_on_the_clock() -> None:
    listener, thread, received = silent_gateway(2)
    cfg = plant_config()

    def gateway(timeout_s: float) -> GatewayConfig:
        return GatewayConfig.model_validate(
            {
                **cfg.gateway.model_dump(),
                "host": "127.0.0.1",
                "port": listener.getsockname()[1],
                "request_timeout_s": timeout_s,
            }
        )

    try:
        # Today's timeout, on the monotonic clock
        wall = GatewayClient(gateway=gateway(0.1), station=cfg.station, clock=MonotonicClock())
        try:
            with pytest.raises(GatewayError) as on_wall:
                wall.read_inputs(now_s=1.0)
        finally:
            wall.close()
        # The same request on a clock whose wait ends at the deadline: a 5 s timeout
        # costs no wall time (the wait is the clock's)
        clock = NeverReadableClock()
        client = GatewayClient(gateway=gateway(5.0), station=cfg.station, clock=clock)
        started = time.monotonic()
        try:
            with pytest.raises(GatewayError) as on_clock:
                client.read_inputs(now_s=1.0)
        finally:
            client.close()
        assert time.monotonic() - started < 2.0  # far below the 5 s timeout
    finally:
        thread.join(5.0)
        listener.close()
    assert str(on_clock.value) == str(on_wall.value)  # the same "no answer" error
    assert "No response received" in str(on_clock.value)
    assert not client.connected
    # one wait, until the request's deadline: the clock's now at the send + the timeout
    [(key, deadline_s)] = clock.waits
    assert deadline_s == 105.0
    # FC 3 request of 10 registers: MBAP header (transaction id 2, protocol id 2,
    # length 2, unit id 1) + PDU (function 1, address 2, count 2) = 12 bytes; nothing read
    assert [len(data) for data in received] == [12, 12]
    assert clock.traffic.counts()["tcp"] == {key: {"sent": 12, "read": 0}}
