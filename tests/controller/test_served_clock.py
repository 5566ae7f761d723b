"""The served clock (virtual time, docs/virtual-time.md "The time protocol (rig <->
controller)") against a small fake time master written here: a thread with a listening
socket on 127.0.0.1 that records every message of the controller's clock and sends what
the test tells it. Also MonotonicClock's socket wait."""

from __future__ import annotations

import functools
import json
import os
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.clock import (
    MonotonicClock,
    ServedClock,
    Traffic,
    ack_line,
    make_clock,
    wait_line,
)
from controller.config import ClockConfig, ClockKind
from controller.errors import ControllerError

# Cross-thread answers on a noisy 2-core machine: generous bounds, never reached when
# the clock works.
ANSWER_S = 5.0


class FakeMaster:
    """The rig's side of the protocol, scripted by the test.

    Accepts one connection; answers ``hello`` with ``first`` (raw bytes, so a test can
    split it); puts every message the clock sends into :attr:`received`.
    """

    def __init__(self, *, first: bytes | None = None) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.first = first if first is not None else line({"op": "time", "t": 0.0, "expect_can": 0})
        self.received: queue.Queue[dict[str, Any]] = queue.Queue()
        self.raw_lines: list[bytes] = []  # every line as sent, newline and all
        self.conn: socket.socket | None = None
        self._connected = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="fake-time-master")
        self._thread.start()

    def _serve(self) -> None:
        try:
            conn, _ = self.listener.accept()
        except OSError:
            return  # closed before anyone connected
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conn = conn
        self._connected.set()
        buffer = b""
        while True:
            try:
                chunk = conn.recv(4096)
            except OSError:
                return
            if not chunk:
                return
            buffer += chunk
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                self.raw_lines.append(raw + b"\n")
                message = json.loads(raw)
                self.received.put(message)
                if message.get("op") == "hello":
                    self.send_raw(self.first)

    def send(self, message: dict[str, Any]) -> None:
        self.send_raw(line(message))

    def send_raw(self, data: bytes) -> None:
        assert self._connected.wait(ANSWER_S), "the clock did not connect"
        assert self.conn is not None
        self.conn.sendall(data)

    def expect(self, op: str) -> dict[str, Any]:
        """The next message from the clock, which must be ``op``."""
        message = self.received.get(timeout=ANSWER_S)
        assert message["op"] == op, message
        return message

    def nothing_more(self, within_s: float = 0.2) -> bool:
        """No message from the clock for ``within_s`` (a negative check)."""
        try:
            message = self.received.get(timeout=within_s)
        except queue.Empty:
            return True
        raise AssertionError(f"unexpected message {message}")

    def hang_up(self) -> None:
        """Close the connection (the clock then reads EOF)."""
        if self.conn is not None:
            self.conn.shutdown(socket.SHUT_RDWR)

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        else:
            # unblock accept(): connect once ourselves
            with socket.create_connection(("127.0.0.1", self.port), timeout=1.0):
                pass
        self._thread.join(ANSWER_S)
        if self.conn is not None:
            self.conn.close()
        self.listener.close()


def line(message: dict[str, Any]) -> bytes:
    return (json.dumps(message) + "\n").encode()


class Background:
    """Runs ``fn`` in a thread; :meth:`result` joins it and returns or re-raises."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        self._result: list[Any] = []
        self._error: list[BaseException] = []
        self.done_at_s: float | None = None

        def run() -> None:
            try:
                self._result.append(fn())
            except BaseException as exc:  # handed to the test thread
                self._error.append(exc)
            self.done_at_s = time.monotonic()

        self._thread = threading.Thread(target=run, name="clock-waiter")
        self._thread.start()

    def alive(self) -> bool:
        return self._thread.is_alive()

    def result(self) -> Any:
        self._thread.join(ANSWER_S)
        assert not self._thread.is_alive(), "the wait did not end"
        if self._error:
            raise self._error[0]
        return self._result[0]


@pytest.fixture
def master() -> Iterator[FakeMaster]:
    fake = FakeMaster()
    try:
        yield fake
    finally:
        fake.close()


@pytest.fixture
def clock(master: FakeMaster) -> Iterator[ServedClock]:
    served = ServedClock("127.0.0.1", master.port, connect_timeout_s=ANSWER_S)
    try:
        yield served
    finally:
        served.close()


def test_hello_time_ack_handshake() -> None:
    master = FakeMaster(first=line({"op": "time", "t": 12.5, "expect_can": 0}))
    try:
        clock = ServedClock("127.0.0.1", master.port, connect_timeout_s=ANSWER_S)
        try:
            assert master.expect("hello") == {"op": "hello", "pid": os.getpid()}
            ack = master.expect("ack")
            assert ack["counts"] == {"can_sent": 0, "can_taken": 0, "tcp": {}}
            assert clock.now_s() == 12.5
        finally:
            clock.close()
        assert master.expect("bye") == {"op": "bye"}
        clock.close()  # idempotent: nothing more is sent
        assert master.nothing_more()
    finally:
        master.close()


def handshake(master: FakeMaster) -> None:
    master.expect("hello")
    master.expect("ack")


def test_sleep_until_sends_wait_and_returns_at_its_grant(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    stop = threading.Event()
    assert clock.sleep_until(0.0, stop)  # not in the future: at once, nothing sent
    clock.traffic.note_can_sent()
    waiter = Background(lambda: clock.sleep_until(0.04, stop))
    wait = master.expect("wait")
    assert wait == {
        "op": "wait",
        "seq": 1,
        "until": 0.04,
        "sock": None,
        "counts": {"can_sent": 1, "can_taken": 0, "tcp": {}},
    }
    master.send({"op": "grant", "seq": 1, "t": 0.04, "expect_can": 0, "readable": False})
    assert waiter.result() is True
    assert clock.now_s() == 0.04
    waiter = Background(lambda: clock.sleep_until(0.08, stop))
    assert master.expect("wait")["seq"] == 2
    master.send({"op": "grant", "seq": 2, "t": 0.08, "expect_can": 0, "readable": False})
    assert waiter.result() is True
    assert clock.now_s() == 0.08


def test_a_stale_grant_is_ignored(master: FakeMaster, clock: ServedClock) -> None:
    handshake(master)
    stop = threading.Event()
    first = Background(lambda: clock.sleep_until(1.0, stop))
    master.expect("wait")
    master.send({"op": "grant", "seq": 1, "t": 1.0, "expect_can": 0, "readable": False})
    assert first.result()
    second = Background(lambda: clock.sleep_until(2.0, stop))
    assert master.expect("wait")["seq"] == 2
    master.send({"op": "grant", "seq": 1, "t": 7.0, "expect_can": 0, "readable": False})
    # a time message after the stale grant: its ack shows the grant was read and passed
    master.send({"op": "time", "t": 1.5, "expect_can": 0})
    master.expect("ack")
    assert second.alive()
    assert clock.now_s() == 1.5
    master.send({"op": "grant", "seq": 2, "t": 2.0, "expect_can": 0, "readable": False})
    assert second.result()
    assert clock.now_s() == 2.0


def test_time_messages_move_the_clock_and_are_acked_while_waiting(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    waiter = Background(lambda: clock.sleep_until(1.0, threading.Event()))
    master.expect("wait")
    for t_s in (0.25, 0.5):
        master.send({"op": "time", "t": t_s, "expect_can": 0})
        assert master.expect("ack")["counts"]["can_taken"] == 0
        assert clock.now_s() == t_s
        assert waiter.alive()
    master.send({"op": "grant", "seq": 1, "t": 1.0, "expect_can": 0, "readable": False})
    assert waiter.result()
    assert clock.now_s() == 1.0


def test_expect_can_holds_the_clock_until_the_frames_are_taken_in(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    waiter = Background(lambda: clock.sleep_until(1.0, threading.Event()))
    master.expect("wait")
    master.send({"op": "time", "t": 0.4, "expect_can": 3})
    assert master.nothing_more()  # no ack while the frames are missing
    seen_before: list[float] = []

    def frames_arrive() -> None:
        for _ in range(3):
            seen_before.append(clock.now_s())
            clock.traffic.note_can_taken()

    bumper = threading.Thread(target=frames_arrive, name="frames")
    bumper.start()
    bumper.join(ANSWER_S)
    ack = master.expect("ack")
    assert ack["counts"]["can_taken"] == 3
    assert seen_before == [0.0, 0.0, 0.0]  # the clock had not moved before the frames
    assert clock.now_s() == 0.4
    master.send({"op": "grant", "seq": 1, "t": 1.0, "expect_can": 5, "readable": False})
    assert waiter.alive()
    for _ in range(2):
        clock.traffic.note_can_taken()
    assert waiter.result()
    assert clock.now_s() == 1.0


def test_stop_during_a_wait_sends_run_and_returns_false(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    stop = threading.Event()
    waiter = Background(lambda: clock.sleep_until(10.0, stop))
    master.expect("wait")
    stopped_at_s = time.monotonic()
    stop.set()
    assert waiter.result() is False
    assert waiter.done_at_s is not None
    assert waiter.done_at_s - stopped_at_s < 0.2 + 0.3  # 50 ms polls; load margin
    assert master.expect("run") == {"op": "run", "seq": 1}
    assert clock.now_s() == 0.0
    assert clock.sleep_until(20.0, stop) is False  # still stopped: not even a wait
    assert master.nothing_more()


def test_wait_readable_names_the_socket_and_returns_the_grants_readable(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    with (
        socket.create_server(("127.0.0.1", 0)) as server,
        socket.create_connection(server.getsockname()[:2], timeout=ANSWER_S) as sock,
    ):
        local = f"127.0.0.1:{sock.getsockname()[1]}"
        stop = threading.Event()
        for seq, readable in ((1, True), (2, False)):
            waiter = Background(lambda: clock.wait_readable(sock, 0.03, stop))
            wait = master.expect("wait")
            assert (wait["seq"], wait["until"], wait["sock"]) == (seq, 0.03, local)
            t_s = 0.001 if readable else 0.03
            master.send(
                {"op": "grant", "seq": seq, "t": t_s, "expect_can": 0, "readable": readable}
            )
            assert waiter.result() is readable
            assert clock.now_s() == t_s
        server_side, _ = server.accept()
        server_side.close()


def test_eof_from_the_master_is_a_controller_error(master: FakeMaster, clock: ServedClock) -> None:
    handshake(master)
    waiter = Background(lambda: clock.sleep_until(1.0, threading.Event()))
    master.expect("wait")
    master.hang_up()
    with pytest.raises(ControllerError, match=r"closed the connection \(EOF\)"):
        waiter.result()


def test_messages_split_across_reads_and_several_in_one_are_parsed() -> None:
    first = line({"op": "time", "t": 3.0, "expect_can": 0})
    master = FakeMaster(first=first[:7])  # the rest follows in another segment
    try:
        started = Background(lambda: ServedClock("127.0.0.1", master.port))
        master.expect("hello")
        time.sleep(0.05)  # let the first piece be read on its own (sequencing only)
        master.send_raw(first[7:])
        clock = started.result()
        try:
            master.expect("ack")
            assert clock.now_s() == 3.0
            waiter = Background(lambda: clock.sleep_until(4.0, threading.Event()))
            master.expect("wait")
            both = line({"op": "time", "t": 3.5, "expect_can": 0}) + line(
                {"op": "grant", "seq": 1, "t": 4.0, "expect_can": 0, "readable": False}
            )
            master.send_raw(both[:-10])
            time.sleep(0.05)  # the grant's tail in a later segment (sequencing only)
            master.send_raw(both[-10:])
            assert waiter.result()
            master.expect("ack")
            assert clock.now_s() == 4.0
        finally:
            clock.close()
    finally:
        master.close()


def test_a_grant_for_a_wait_not_sent_breaks_the_protocol(
    master: FakeMaster, clock: ServedClock
) -> None:
    handshake(master)
    waiter = Background(lambda: clock.sleep_until(1.0, threading.Event()))
    master.expect("wait")
    master.send({"op": "grant", "seq": 5, "t": 1.0, "expect_can": 0, "readable": False})
    with pytest.raises(ControllerError, match="grant for wait 5"):
        waiter.result()


def test_an_unreachable_time_service_is_a_controller_error() -> None:
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]
    # nothing listens there now
    with pytest.raises(ControllerError, match="cannot connect"):
        make_clock(ClockConfig(kind=ClockKind.SERVED, port=port, connect_timeout_s=1.0))


def test_make_clock_builds_the_configured_kind(master: FakeMaster) -> None:
    assert isinstance(make_clock(ClockConfig()), MonotonicClock)
    served = make_clock(ClockConfig(kind=ClockKind.SERVED, port=master.port))
    try:
        assert isinstance(served, ServedClock)
        handshake(master)
    finally:
        served.close()


def test_monotonic_wait_readable_sees_data_the_deadline_and_the_stop() -> None:
    clock = MonotonicClock()
    stop = threading.Event()
    with (
        socket.create_server(("127.0.0.1", 0)) as server,
        socket.create_connection(server.getsockname()[:2], timeout=ANSWER_S) as sock,
    ):
        peer, _ = server.accept()
        with peer:
            started = clock.now_s()
            assert clock.wait_readable(sock, started + 0.05, stop) is False
            assert clock.now_s() - started >= 0.05
            peer.sendall(b"x")
            assert clock.wait_readable(sock, clock.now_s() + ANSWER_S, stop) is True
            sock.recv(1)
            stop.set()
            assert clock.wait_readable(sock, clock.now_s() + ANSWER_S, stop) is False
            stop.clear()
            peer.shutdown(socket.SHUT_WR)  # EOF is readable
            assert clock.wait_readable(sock, clock.now_s() + ANSWER_S, stop) is True


def _dumps_line(message: dict[str, Any]) -> bytes:
    """The protocol's line as json.dumps writes it (what the clock sent before it wrote
    its frequent messages itself)."""
    return (json.dumps(message, separators=(",", ":")) + "\n").encode("utf-8")


_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.booleans(),
)


@settings(max_examples=400, deadline=None)
@given(
    seq=st.one_of(st.integers(0, 2**64), st.booleans()),
    until=_NUMBERS,
    sock=st.one_of(st.none(), st.text(max_size=30), st.just("127.0.0.1:40123")),
    can_sent=st.integers(0, 2**40),
    can_taken=st.integers(0, 2**40),
    tcp=st.lists(
        st.tuples(st.text(max_size=25), st.integers(0, 2**40), st.integers(0, 2**40)),
        max_size=4,
    ),
)
def test_the_wait_and_ack_lines_are_json_dumps_bytes(  # noqa: PLR0917 - hypothesis' arguments
    seq: int,
    until: float,
    sock: str | None,
    can_sent: int,
    can_taken: int,
    tcp: list[tuple[str, int, int]],
) -> None:
    traffic = Traffic()
    traffic.can_sent, traffic.can_taken = can_sent, can_taken
    for key, sent, read in tcp:
        traffic.tcp_connected(key)
        traffic.note_tcp_sent(key, sent)
        traffic.note_tcp_read(key, read)
    counts = traffic.counts()
    wait = {"op": "wait", "seq": seq, "until": until, "sock": sock, "counts": counts}
    assert wait_line(
        seq=seq, until_s=until, sock=sock, counts_json=traffic.counts_json()
    ) == _dumps_line(wait)
    assert ack_line(traffic.counts_json()) == _dumps_line({"op": "ack", "counts": counts})


def test_every_line_on_the_wire_is_json_dumps_bytes(master: FakeMaster, clock: ServedClock) -> None:
    handshake(master)
    clock.traffic.tcp_connected("127.0.0.1:5020")
    clock.traffic.note_tcp_sent("127.0.0.1:5020", 12)
    clock.traffic.note_can_sent()
    with (
        socket.create_server(("127.0.0.1", 0)) as server,
        socket.create_connection(server.getsockname()[:2], timeout=ANSWER_S) as sock,
    ):
        stop = threading.Event()
        waiter = Background(lambda: clock.wait_readable(sock, 0.0125, stop))
        master.expect("wait")
        master.send({"op": "time", "t": 0.001, "expect_can": 0})
        master.expect("ack")
        master.send({"op": "grant", "seq": 1, "t": 0.002, "expect_can": 0, "readable": True})
        assert waiter.result() is True
        waiter = Background(lambda: clock.sleep_until(0.1, stop))
        master.expect("wait")
        master.send({"op": "grant", "seq": 2, "t": 0.1, "expect_can": 0, "readable": False})
        assert waiter.result() is True
        server_side, _ = server.accept()
        server_side.close()
    lines = list(master.raw_lines)
    assert len(lines) >= 5  # hello, ack, wait, ack, wait
    for raw in lines:
        assert raw == _dumps_line(json.loads(raw)), raw


def test_a_socket_wait_names_the_socket_it_is_given_each_time(
    master: FakeMaster, clock: ServedClock
) -> None:
    # the key is read once per socket: a second connection (a reconnect) is named by its
    # own address, and a closed socket fails as it did (its address cannot be read)
    handshake(master)
    stop = threading.Event()
    earlier: list[socket.socket] = []  # kept alive: a new one may get a closed one's fd
    with socket.create_server(("127.0.0.1", 0)) as server:
        for seq in (1, 2, 3):
            with socket.create_connection(server.getsockname()[:2], timeout=ANSWER_S) as sock:
                earlier.append(sock)
                local = f"127.0.0.1:{sock.getsockname()[1]}"
                for again in range(2):
                    waiter = Background(lambda: clock.wait_readable(sock, 1.0, stop))
                    wait = master.expect("wait")
                    assert wait["sock"] == local
                    number = 2 * (seq - 1) + again + 1
                    master.send(
                        {"op": "grant", "seq": number, "t": 0.0, "expect_can": 0, "readable": True}
                    )
                    assert waiter.result() is True
                server_side, _ = server.accept()
                server_side.close()
            with pytest.raises(OSError, match="Bad file descriptor"):
                clock.wait_readable(sock, 1.0, stop)


def test_a_frame_taken_wakes_a_thread_waiting_for_it_at_once() -> None:
    # frames taken while nobody waits skip the condition's notify: a waiter that comes
    # later must still be woken by the frame it waits for, not by its timeout
    traffic = Traffic()
    for _ in range(5):
        traffic.note_can_taken()  # nobody waits
    assert traffic.wait_can_taken(5, timeout_s=0.0)
    for frames in (6, 8):
        waiter = Background(functools.partial(traffic.wait_can_taken, frames, timeout_s=60.0))
        time.sleep(0.05)  # let it block
        started_s = time.monotonic()
        while traffic.can_taken < frames:
            traffic.note_can_taken()
        assert waiter.result() is True
        assert waiter.done_at_s is not None
        assert waiter.done_at_s - started_s < 5.0  # woken, not timed out
    assert not traffic.wait_can_taken(100, timeout_s=0.01)


def test_a_waiter_is_notified_once_its_count_is_reached_not_at_every_frame() -> None:
    traffic = Traffic()
    notified: list[int] = []
    notify_all = traffic._changed.notify_all

    def counting_notify_all() -> None:
        notified.append(traffic.can_taken)
        notify_all()

    traffic._changed.notify_all = counting_notify_all  # type: ignore[method-assign]
    waiter = Background(functools.partial(traffic.wait_can_taken, 10, timeout_s=60.0))
    deadline_s = time.monotonic() + ANSWER_S
    while not traffic._awaited and time.monotonic() < deadline_s:
        time.sleep(0.001)  # until it waits
    for _ in range(12):
        traffic.note_can_taken()
    assert waiter.result() is True
    assert notified[0] == 10  # the frames before its count woke nobody
    assert traffic._awaited == []
