"""The hub's limits: a connection that never completes the socketcand handshake is
closed after ``handshake_timeout_s``; many protocol errors keep the error list at
``max_error_records`` (the count of disconnections still counts them all); a client
whose connection is lost is written to no more."""

from __future__ import annotations

import logging
import socket
import struct
import time

import can
import pytest

from emulators.canbus.hub import HubConfig
from tests.canbus.conftest import start_hub, stop_hub
from tests.canbus.helpers import RawClient, recv_all, stock_bus


def test_a_client_that_says_nothing_is_closed_after_the_handshake_timeout() -> None:
    handle = start_hub(config=HubConfig(handshake_timeout_s=0.5))
    try:
        with stock_bus(handle.port) as a, stock_bus(handle.port) as b:  # handshaken in time
            silent = socket.create_connection(("127.0.0.1", handle.port), timeout=5.0)
            half = RawClient(handle.port)
            try:
                opened_at = time.monotonic()
                assert silent.recv(64).strip() == b"< hi >"
                half.send(b"< open can0 >")  # opened, never asked for raw mode
                silent.settimeout(5.0)  # closed after 0.5 s; 5 s for a loaded machine
                assert silent.recv(64) == b""
                assert half.closed_by_hub(timeout_s=5.0)
                assert time.monotonic() - opened_at >= 0.5 - 0.05
            finally:
                silent.close()
                half.close()
            time.sleep(0.6)  # past the timeout: the clients that completed it stay
            a.send(can.Message(arbitration_id=0x7, data=[7], is_extended_id=False))
            assert [bytes(m.data) for m in recv_all(b, count=1, timeout_s=5.0)] == [b"\x07"]
        stats = handle.call(lambda: handle.hub.stats)
        assert stats.clients_disconnected_for_errors == 2
        assert all("no handshake within 0.5 s" in e for e in stats.protocol_errors)
    finally:
        stop_hub(handle)


def test_many_protocol_errors_keep_the_list_at_its_bound() -> None:
    handle = start_hub(config=HubConfig(max_error_records=5))
    try:
        deadline_s = time.monotonic() + 30.0  # bounded in time as well as in count
        for k in range(20):
            raw = RawClient(handle.port)
            try:
                assert raw.read_until(b"< hi >").strip() == b"< hi >"
                raw.send(f"< bogus{k} >".encode("ascii"))
                assert raw.closed_by_hub(timeout_s=5.0)
            finally:
                raw.close()
            assert time.monotonic() < deadline_s
        end_s = time.monotonic() + 5.0
        while handle.call(lambda: handle.hub.stats.clients_disconnected_for_errors) < 20:
            assert time.monotonic() < end_s
            time.sleep(0.02)
        stats = handle.call(lambda: handle.hub.stats)
        assert stats.clients_disconnected_for_errors == 20
        assert len(stats.protocol_errors) == 5
        assert ["bogus" + e.split("bogus")[1][:2].strip("'") for e in stats.protocol_errors] == [
            f"bogus{k}" for k in range(15, 20)
        ]  # the latest five, in order
    finally:
        stop_hub(handle)


def test_a_client_whose_connection_is_lost_is_written_to_no_more(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # A controller stops while the drives go on sending: its connection is reset, and
    # frames for it come before the hub's read side has seen that.  asyncio counts each
    # write to a lost connection and logs "socket.send() raised exception." from the
    # fifth on (the line a real-time run printed at its end); the hub writes no more.
    handle = start_hub()
    try:
        gone = RawClient(handle.port)
        gone.handshake()
        bus = handle.call(lambda: handle.hub.attach_local(name="drives", on_message=lambda m: None))
        time.sleep(0.3)  # past join_settle_s: the in-process client's frames go out
        gone.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))

        def reset_then_frames() -> None:
            gone.sock.close()  # closed with a reset, from the hub's loop: it cannot read it
            time.sleep(0.05)
            for _ in range(20):
                bus.send_data(0x181, b"\x01\x02")

        with caplog.at_level(logging.WARNING, logger="asyncio"):
            handle.call(reset_then_frames)
            time.sleep(0.2)
        assert not [r for r in caplog.records if "socket.send() raised" in r.getMessage()]
        handle.call(bus.shutdown)
    finally:
        stop_hub(handle)
