"""controller/socketcand_rx.py: the faster socketcand receive gives python-can's messages.

Two real ``SocketCanDaemonBus`` clients of one small socketcand server on loopback, one
with python-can's receive and one with ours, are fed the same bytes in the same chunks;
every message (all of ``can.Message``'s fields), every warning python-can logs and
every failure must be the same.
"""

from __future__ import annotations

import logging
import random
import socket
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can
import pytest
from can.interfaces.socketcand.socketcand import SocketCanDaemonBus

from controller.socketcand_rx import RECV_BYTES, SocketcandReceive, install_fast_receive

LOGGER = "can.interfaces.socketcand.socketcand"
FIELDS = can.Message.__slots__


@dataclass
class Client:
    bus: SocketCanDaemonBus
    server_side: socket.socket


def _connect(listener: socket.socket) -> Client:
    """A python-can socketcand client connected to ``listener``, through the handshake."""
    box: list[socket.socket] = []

    def serve() -> None:
        conn, _ = listener.accept()
        box.append(conn)
        conn.sendall(b"< hi >")
        conn.recv(100)  # < open can0 >
        conn.sendall(b"< ok >")
        conn.recv(100)  # < rawmode >
        conn.sendall(b"< ok >")

    thread = threading.Thread(target=serve)
    thread.start()
    port = listener.getsockname()[1]
    bus = SocketCanDaemonBus(channel="can0", host="127.0.0.1", port=port)  # type: ignore[no-untyped-call]
    thread.join(timeout=5.0)
    return Client(bus=bus, server_side=box[0])


@pytest.fixture
def pair() -> Iterator[tuple[Client, Client]]:
    """(python-can's receive, ours)."""
    listener = socket.create_server(("127.0.0.1", 0))
    theirs = _connect(listener)
    ours = _connect(listener)
    listener.close()
    assert install_fast_receive(ours.bus)
    try:
        yield theirs, ours
    finally:
        for client in (theirs, ours):
            client.bus.shutdown()  # type: ignore[no-untyped-call]
            client.server_side.close()


Fields = tuple[tuple[str, str, object], ...]


def _fields(message: can.Message | None) -> Fields | None:
    if message is None:
        return None
    # the type too: bytes and bytearray compare equal, but listeners may write to data
    values = [(name, getattr(message, name)) for name in FIELDS]
    return tuple((name, type(value).__name__, value) for name, value in values)


def _feed(client: Client, chunk: bytes) -> list[Fields | None]:
    """Send one chunk and take what one read of it gives, then the queued rest (the
    receive itself, one read per call, not BusABC.recv, which reads again until its
    timeout when a read gives no message)."""
    client.server_side.sendall(chunk)
    receive: Callable[..., tuple[can.Message | None, bool]] = client.bus._recv_internal
    first: can.Message | None = receive(timeout=1.0)[0]
    taken = [_fields(first)]
    while True:
        message: can.Message | None = receive(timeout=0.0)[0]
        if message is None:
            break
        taken.append(_fields(message))
    return taken


def _id(fields: Fields | None) -> object:
    """The arbitration id of :func:`_fields`' tuple."""
    assert fields is not None
    return next(value for name, _, value in fields if name == "arbitration_id")


def _frame_text(rng: random.Random) -> str:
    """One message as a socketcand server writes it, now and then a malformed one."""
    kind = rng.random()
    if kind < 0.75:
        extended = rng.random() < 0.2
        can_id = rng.getrandbits(29 if extended else 11)
        id_text = f"{can_id:08X}" if extended else f"{can_id:03X}"
        data = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 8)))
        stamp = f"{rng.uniform(0, 1e5):.6f}"
        hex_text = data.hex().upper() if rng.random() < 0.9 else data.hex()
        return f"< frame {id_text} {stamp} {hex_text} >"
    if kind < 0.85:
        return f"< error {rng.getrandbits(29):08X} {rng.uniform(0, 100):.6f} >"
    if kind < 0.92:
        return rng.choice(["< ok >", "< hi >", "< echo >", "<>", "< status x >"])
    return rng.choice(["  ", "\n", "garbage", ">", "x" * rng.randint(1, 300)])


def _stream(rng: random.Random, messages: int) -> bytes:
    return "".join(_frame_text(rng) for _ in range(messages)).encode("ascii")


def _chunks(rng: random.Random, data: bytes) -> list[bytes]:
    """Cut anywhere (inside messages too), no chunk over one read's size."""
    chunks = []
    pos = 0
    while pos < len(data):
        size = rng.choice([rng.randint(1, 60), rng.randint(1, RECV_BYTES)])
        chunks.append(data[pos : pos + size])
        pos += size
    return chunks


def test_the_same_messages_and_warnings_over_many_random_streams(
    pair: tuple[Client, Client], caplog: pytest.LogCaptureFixture
) -> None:
    theirs, ours = pair
    rng = random.Random(20261220)
    frames = 0
    for _ in range(40):
        for chunk in _chunks(rng, _stream(rng, rng.randint(1, 120))):
            caplog.clear()
            with caplog.at_level(logging.WARNING, logger=LOGGER):
                expected = _feed(theirs, chunk)
                their_log = [(r.levelno, r.getMessage()) for r in caplog.records]
                caplog.clear()
                got = _feed(ours, chunk)
                our_log = [(r.levelno, r.getMessage()) for r in caplog.records]
            assert got == expected, chunk
            assert our_log == their_log, chunk
            frames += sum(1 for m in got if m is not None)
    assert frames > 1000  # the streams were mostly frames, and they came through


def test_well_formed_frames_give_python_cans_values(pair: tuple[Client, Client]) -> None:
    theirs, ours = pair
    stream = (
        b"< frame 181 12.345678 2700E8030000 >< frame 701 0.000100  >"
        b"< frame 1ABCDEF0 3.5 0102 >< frame 7FF 99999.999999 0011223344556677 >"
    )
    expected = _feed(theirs, stream)
    got = _feed(ours, stream)
    assert got == expected
    assert [_id(m) for m in got if m is not None] == [
        0x181,
        0x701,
        0x1ABCDEF0,
        0x7FF,
    ]


@pytest.mark.parametrize(
    "bad",
    [
        b"< frame zz 1.0 00 >",
        b"< frame 181 >",
        b"< frame 181 1.0 0G >",
        b"< frame zz 1.0 0G >",
        b"< frame 181 x >",
        b"\xff< ok >",
    ],
)
def test_a_frame_python_can_cannot_parse_fails_the_same_way(
    pair: tuple[Client, Client], bad: bytes
) -> None:
    theirs, ours = pair
    errors = []
    for client in (theirs, ours):
        client.server_side.sendall(bad)
        with pytest.raises(can.CanError, match="Failed to receive") as caught:
            client.bus.recv(1.0)
        # the same underlying error (the tracebacks that follow it name other lines)
        errors.append(str(caught.value).split("  Traceback")[0])
    assert errors[0] == errors[1]


def test_a_closed_server_reads_as_no_message(pair: tuple[Client, Client]) -> None:
    theirs, ours = pair
    for client in (theirs, ours):
        client.server_side.close()
        assert client.bus.recv(0.2) is None


def test_installed_only_on_a_socketcand_bus(pair: tuple[Client, Client]) -> None:
    theirs, ours = pair
    # the pinned python-can has the attributes read: the fast receive is in place
    assert isinstance(ours.bus._recv_internal, SocketcandReceive)
    assert not isinstance(theirs.bus._recv_internal, SocketcandReceive)
    virtual = can.Bus(interface="virtual", channel="ctl-socketcand-rx")
    try:
        assert not install_fast_receive(virtual)
    finally:
        virtual.shutdown()


def test_an_incomplete_message_is_kept_then_dropped_past_200_characters(
    pair: tuple[Client, Client], caplog: pytest.LogCaptureFixture
) -> None:
    theirs, ours = pair
    logs = []
    for client in (theirs, ours):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            taken = _feed(client, b"< frame 181 1.000000 00")  # kept for the next read
            taken += _feed(client, b"11 >< frame 182 2.000000 " + b"0" * 250)  # dropped
            taken += _feed(client, b"22 >< frame 183 3.000000 33 >")
        assert [m if m is None else _id(m) for m in taken] == [None, 0x181, 0x183]
        logs.append([r.getMessage() for r in caplog.records])
    assert logs[0] == logs[1]
    assert "Incomplete message exceeds 200 chars => Discarding" in logs[1]


def test_a_timeout_with_nothing_sent_is_no_message(pair: tuple[Client, Client]) -> None:
    for client in pair:
        assert client.bus.recv(0.05) is None
