"""The hub speaks socketcand as python-can's stock client uses it; bad clients are cut off."""

from __future__ import annotations

import threading
import time

import can
import pytest
from can.interfaces.socketcand.socketcand import convert_ascii_message_to_can_message

from common.clock import ManualClock
from emulators.canbus.hub import (
    BusUrl,
    CanHubError,
    HubConfig,
    SocketcandProtocolError,
    format_frame,
    parse_bus_url,
    parse_send,
)
from tests.canbus.conftest import HubHandle, start_hub, stop_hub
from tests.canbus.helpers import RawClient, recv_all, stock_bus


def test_stock_clients_exchange_frames_and_the_sender_gets_no_echo(hub: HubHandle) -> None:
    with stock_bus(hub.port) as a, stock_bus(hub.port) as b, stock_bus(hub.port) as c:
        sent = [
            can.Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False),
            can.Message(arbitration_id=0x701, data=[], is_extended_id=False),
            can.Message(arbitration_id=0x1ABCDE12, data=[0xFF] * 8, is_extended_id=True),
            can.Message(arbitration_id=0x000, data=[0x01, 0x00], is_extended_id=False),
        ]
        for message in sent:
            a.send(message)
        for receiver in (b, c):
            got = recv_all(receiver, count=len(sent), timeout_s=5.0)
            assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == [
                (0x123, False, b"\x01\x02\x03"),
                (0x701, False, b""),
                (0x1ABCDE12, True, b"\xff" * 8),
                (0x000, False, b"\x01\x00"),
            ]
        # The sender must not see its own frames (BaseNode402 is confused by an echo).
        assert a.recv(timeout=0.3) is None
        b.send(can.Message(arbitration_id=0x181, data=[7], is_extended_id=False))
        assert [bytes(m.data) for m in recv_all(a, count=1, timeout_s=5.0)] == [b"\x07"]
        assert [bytes(m.data) for m in recv_all(c, count=1, timeout_s=5.0)] == [b"\x07"]
    assert hub.call(lambda: hub.hub.stats.frames_delivered) == 5


def test_frames_are_stamped_with_the_hubs_clock() -> None:
    clock = ManualClock(start_s=1234.5)
    handle = start_hub(clock=clock)
    try:
        with stock_bus(handle.port) as a, stock_bus(handle.port) as b:
            a.send(can.Message(arbitration_id=0x10, data=[1], is_extended_id=False))
            (first,) = recv_all(b, count=1, timeout_s=5.0)
            handle.call(lambda: clock.advance(by_s=0.25))
            a.send(can.Message(arbitration_id=0x10, data=[2], is_extended_id=False))
            (second,) = recv_all(b, count=1, timeout_s=5.0)
        assert first.timestamp == pytest.approx(1234.5, abs=1e-6)
        assert second.timestamp == pytest.approx(1234.75, abs=1e-6)
    finally:
        stop_hub(handle)


def test_frames_sent_during_the_join_settle_time_are_delivered_late_not_lost(
    hub: HubHandle,
) -> None:
    with stock_bus(hub.port) as a, stock_bus(hub.port, settle=False) as late:
        # ``late`` has just finished its handshake: these frames reach it after the settle.
        for seq in range(20):
            a.send(can.Message(arbitration_id=0x200, data=[seq], is_extended_id=False))
        got = recv_all(late, count=20, timeout_s=5.0)
    assert [m.data[0] for m in got] == list(range(20))


def test_a_batched_watched_client_gets_its_frames_at_the_flush_in_order(hub: HubHandle) -> None:
    # virtual time: the controller's frames are gathered and written at the next grant
    with stock_bus(hub.port) as a:
        hub.call(lambda: hub.hub.watch(lambda name: True))
        hub.call(hub.hub.batch_watched)
        with stock_bus(hub.port) as watched:
            for seq in range(12):
                a.send(can.Message(arbitration_id=0x181, data=[seq], is_extended_id=False))
            deadline_s = time.monotonic() + 5.0
            while hub.call(lambda: hub.hub.stats.frames_delivered) < 12:
                assert time.monotonic() < deadline_s
                time.sleep(0.01)
            assert watched.recv(timeout=0.3) is None  # on the bus, not yet written
            assert hub.call(hub.hub.watched_frames_written) == 0
            hub.call(hub.hub.flush_watched)
            assert hub.call(hub.hub.watched_frames_written) == 12
            got = recv_all(watched, count=12, timeout_s=5.0)
    assert [m.data[0] for m in got] == list(range(12))


def test_echo_command_is_answered(hub: HubHandle) -> None:
    raw = RawClient(hub.port)
    try:
        raw.handshake()
        raw.send(b"< echo >")
        assert raw.read_until(b"< echo >").strip() == b"< echo >"
    finally:
        raw.close()


BAD_INPUT = {
    "unknown command": (True, b"< bogus 1 2 >"),
    "bcm mode is not offered": (False, b"< bcmmode >"),
    "send before rawmode": (False, b"< send 123 1 1 >"),
    "CAN id not hex": (True, b"< send 12G 1 1 >"),
    "11-bit id out of range": (True, b"< send 800 0 >"),
    "dlc does not match the bytes": (True, b"< send 123 2 1 >"),
    "dlc above 8 (no CAN FD)": (True, b"< send 123 9 1 2 3 4 5 6 7 8 9 >"),
    "data byte above ff": (True, b"< send 123 1 100 >"),
    "text outside < >": (True, b"hello < send 123 0 >"),
    "non-ASCII bytes": (True, b"< send 123 1 \xff >"),
    "command never closed": (True, b"< send 123 8 " + b"1 " * 100),
    "empty command": (True, b"< >"),
    "nested <": (True, b"< send 123 < send 123 0 >"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_a_bad_command_disconnects_that_client_only(hub: HubHandle, case: str) -> None:
    raw_mode, payload = BAD_INPUT[case]
    with stock_bus(hub.port) as a, stock_bus(hub.port) as b:
        raw = RawClient(hub.port)
        try:
            raw.handshake(raw=raw_mode)
            raw.send(payload)
            assert raw.closed_by_hub(timeout_s=5.0), f"{case}: the hub kept the client"
        finally:
            raw.close()
        a.send(can.Message(arbitration_id=0x321, data=[9, 9], is_extended_id=False))
        assert [bytes(m.data) for m in recv_all(b, count=1, timeout_s=5.0)] == [b"\x09\x09"]
    stats = hub.call(lambda: hub.hub.stats)
    assert stats.clients_disconnected_for_errors == 1
    assert len(stats.protocol_errors) == 1


def test_open_of_another_channel_is_refused(hub: HubHandle) -> None:
    raw = RawClient(hub.port)
    try:
        assert raw.read_until(b"< hi >").strip() == b"< hi >"
        raw.send(b"< open vcan7 >")
        assert raw.closed_by_hub(timeout_s=5.0)
    finally:
        raw.close()
    assert "vcan7" in hub.call(lambda: hub.hub.stats.protocol_errors[0])


def test_a_client_vanishing_mid_frame_is_logged_and_the_bus_goes_on(hub: HubHandle) -> None:
    with stock_bus(hub.port) as a, stock_bus(hub.port) as b:
        raw = RawClient(hub.port)
        raw.handshake()
        raw.send(b"< send 123 8 1 2 3")
        time.sleep(0.1)  # let the hub read the half frame before the socket goes
        raw.close()
        deadline_s = time.monotonic() + 5.0
        while not hub.call(lambda: hub.hub.stats.protocol_errors) and (
            time.monotonic() < deadline_s
        ):
            time.sleep(0.02)
        a.send(can.Message(arbitration_id=0x5, data=[5], is_extended_id=False))
        assert [bytes(m.data) for m in recv_all(b, count=1, timeout_s=5.0)] == [b"\x05"]
    errors = hub.call(lambda: list(hub.hub.stats.protocol_errors))
    assert len(errors) == 1
    assert "middle of a command" in errors[0]
    # The half frame never reached the bus.
    assert hub.call(lambda: hub.hub.stats.frames_received) == 1


# b must keep reading 200 kB/s on a thread for 4 s of wall time: it failed once under
# -n 2 at load 6, so ci/check runs it with the other wall-clock tests, one at a time
@pytest.mark.realtime
def test_a_client_that_stops_reading_is_cut_off_not_waited_for() -> None:
    handle = start_hub(config=HubConfig(max_backlog_bytes=64 * 1024, send_buffer_bytes=16 * 1024))
    try:
        with stock_bus(handle.port) as a, stock_bus(handle.port) as b:
            slow = RawClient(handle.port, rcvbuf_bytes=4096)
            try:
                slow.handshake()
                got: list[can.Message] = []
                # b keeps reading (on a thread) while a floods; only ``slow`` falls behind.
                reader = threading.Thread(
                    target=lambda: got.extend(recv_all(b, count=20_000, timeout_s=60.0))
                )
                reader.start()
                # 20,000 frames of ~40 bytes is 800 kB: far beyond the 4 kB receive and
                # 16 kB send buffers plus the 64 kB backlog allowed; bounded in count.
                # Paced at the bus's design rate (5,000 frames/s, 4 s) so that b keeps up.
                start_s = time.perf_counter()
                for seq in range(20_000):
                    while time.perf_counter() < start_s + seq / 5000.0:
                        time.sleep(0.0005)
                    a.send(
                        can.Message(
                            arbitration_id=0x100,
                            data=seq.to_bytes(4, "little"),
                            is_extended_id=False,
                        )
                    )
                reader.join(timeout=90.0)
            finally:
                slow.close()
        assert [int.from_bytes(m.data, "little") for m in got] == list(range(20_000))
        stats = handle.call(lambda: handle.hub.stats)
        assert stats.clients_disconnected_for_errors == 1
        assert "stopped reading" in stats.protocol_errors[0]
    finally:
        stop_hub(handle)


def test_format_frame_is_what_python_cans_client_parses() -> None:
    cases = [
        (0x123, False, b"\x01\x02\x03"),
        (0x7FF, False, b""),
        (0x000, False, b"\x00"),
        (0x1FFFFFFF, True, bytes(range(8))),
    ]
    for can_id, extended, data in cases:
        text = format_frame(can_id=can_id, extended=extended, data=data, at_s=12.5).decode()
        message = convert_ascii_message_to_can_message(text)
        assert message is not None
        assert (message.arbitration_id, message.is_extended_id, bytes(message.data)) == (
            can_id,
            extended,
            data,
        )
        assert message.timestamp == 12.5


def test_parse_send_reads_python_cans_send_format() -> None:
    # The stock client writes "< send {id} {dlc:X} {b:x} ... >".
    assert parse_send(["601", "8", "40", "0", "10", "0", "0", "0", "0", "0"]) == (
        0x601,
        False,
        bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]),
    )
    assert parse_send(["1ABCDE12", "0"]) == (0x1ABCDE12, True, b"")
    for bad in (["601"], ["601", "x"], ["2000000000", "0"], ["1234", "0"], ["601", "1", "-1"]):
        with pytest.raises(SocketcandProtocolError):
            parse_send(bad)


def test_bus_urls() -> None:
    assert parse_bus_url("socketcand://127.0.0.1:29536/can0") == BusUrl(
        host="127.0.0.1", port=29536, channel="can0"
    )
    assert parse_bus_url("socketcand://localhost:1").channel == "can0"
    assert str(BusUrl(host="127.0.0.1", port=5, channel="can1")) == "socketcand://127.0.0.1:5/can1"
    for bad in ("tcp://127.0.0.1:5/can0", "socketcand://127.0.0.1/can0", "socketcand://:5"):
        with pytest.raises(CanHubError):
            parse_bus_url(bad)
    with pytest.raises(CanHubError):
        parse_bus_url("socketcand://127.0.0.1:99999/can0")
