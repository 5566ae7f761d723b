"""The controller's clock: the only way time enters the controller.

:class:`Clock` has the same method names as the rig's (``now_s``), though the controller
may not import the rig. Every wait of the controller runs on it: sleeps (the poll
period, the trigger instant, its acknowledge), socket waits (the Modbus request
timeout) and the drive adapter's waits (SDO responses, TPDOs, CiA 402 transitions).

- :class:`MonotonicClock` is production's, the one read of ``time.monotonic`` in the
  process; its socket wait is ``select`` with the time left.
- :class:`ServedClock` is virtual time (docs/virtual-time.md "The time protocol (rig <->
  controller)"): a TCP client of the rig's time service, which grants every wait. The
  controller then tells the rig, with each wait, what it has sent and taken in so far
  (:class:`Traffic`, counted by the I/O adapters), so that the rig moves time on only
  when every message has been taken in by its addressee.

:func:`make_clock` builds the one the config's ``clock:`` section names.
"""

from __future__ import annotations

import json
import math
import os
import select
import socket
import threading
import time
import weakref
from dataclasses import dataclass, field
from typing import Any, Protocol

from controller.config import ClockConfig, ClockKind
from controller.errors import ControllerError

STOP_POLL_S = 0.05
"""How often a wait looks at its stop event (wall s): a SIGTERM ends a wait this soon."""

EXPECT_CAN_WALL_S = 5.0
"""How long (wall s) a served clock waits for the CAN frames the rig says are on their
way before it gives up: they are written to its socket before the rig says so, so only
a broken bus adapter takes longer."""

MAX_TCP_ENTRIES = 64
"""Connections kept in :attr:`Traffic.tcp`: the newest (the open one among them); older
closed ones have been reported in many waits since and are dropped."""


def socket_key(sock: socket.socket) -> str:
    """A TCP socket's local address as the time protocol names it, ``"host:port"``."""
    name = sock.getsockname()
    return f"{name[0]}:{name[1]}"


# The served clock writes its two frequent messages (``wait``, ``ack``: one per wait,
# over a thousand in Example 3) itself rather than through json.dumps, whose encoder
# (dict walk, generic dispatch) took about 15 us of the ~70 us of CPU a wait costs the
# controller, all of it wall time under virtual time. The text is json.dumps' with
# separators (",", ":") byte for byte: strings through json's own ASCII escaper, ints
# and finite floats by their repr as json.dumps writes them; any other value (a
# non-finite float, a bool) goes through json.dumps (tests/controller/
# test_served_clock.py compares the two over generated messages).
_json_string = json.encoder.encode_basestring_ascii


def _json_number(value: object) -> str | None:
    """json.dumps' text of an int or a finite float; None for any other value."""
    if type(value) is int:
        return int.__repr__(value)
    if type(value) is float and math.isfinite(value):
        return float.__repr__(value)
    return None


def _compact_json(message: dict[str, Any]) -> str:
    """json.dumps with the protocol's separators (the fallback of the writers below)."""
    return json.dumps(message, separators=(",", ":"))


def wait_line(*, seq: int, until_s: float, sock: str | None, counts_json: str) -> bytes:
    """The ``wait`` message's line: json.dumps of ``{"op": "wait", "seq", "until",
    "sock", "counts"}`` with the protocol's separators, ``counts_json`` the counts' text
    (:meth:`Traffic.counts_json`)."""
    seq_text = _json_number(seq) if type(seq) is int else None
    until_text = _json_number(until_s)
    if seq_text is None or until_text is None or not (sock is None or type(sock) is str):
        head = _compact_json({"op": "wait", "seq": seq, "until": until_s, "sock": sock})
        text = f'{head[:-1]},"counts":{counts_json}}}'
    else:
        sock_text = "null" if sock is None else _json_string(sock)
        text = (
            f'{{"op":"wait","seq":{seq_text},"until":{until_text},"sock":{sock_text},'
            f'"counts":{counts_json}}}'
        )
    return (text + "\n").encode()


def ack_line(counts_json: str) -> bytes:
    """The ``ack`` message's line (json.dumps' bytes, as :func:`wait_line`)."""
    return f'{{"op":"ack","counts":{counts_json}}}\n'.encode()


@dataclass
class TcpCount:
    """Bytes sent and read on one TCP connection (as the Modbus client counts them)."""

    sent: int = 0
    read: int = 0


@dataclass
class Traffic:
    """What the controller has sent and taken in so far, counted by its I/O adapters.

    ``can_sent``: frames handed to python-can; ``can_taken``: frames the notifier has
    given to every listener (counted by a listener added last); ``tcp``: bytes per
    connection to the gateway, keyed by the socket's local address (:func:`socket_key`).
    The counters are written from the poll loop and python-can's notifier thread: use
    the methods, which hold the lock.
    """

    can_sent: int = 0
    can_taken: int = 0
    tcp: dict[str, TcpCount] = field(default_factory=dict)
    _changed: threading.Condition = field(
        default_factory=threading.Condition, repr=False, compare=False
    )
    # The counts the threads in wait_can_taken wait for (under the lock). A frame is
    # taken with a notify only when it completes one: the served clock's thread waits
    # for a grant's whole batch of frames, and waking it at each frame of the batch (to
    # find the count still short and wait again) cost a thread switch per frame.
    _awaited: list[int] = field(default_factory=list, repr=False, compare=False)

    def note_can_sent(self) -> None:
        """One CAN frame handed to python-can."""
        with self._changed:
            self.can_sent += 1

    def note_can_taken(self) -> None:
        """One CAN frame handled by every listener."""
        with self._changed:
            self.can_taken += 1
            if self._awaited and self.can_taken >= min(self._awaited):
                self._changed.notify_all()

    def wait_can_taken(self, frames: int, *, timeout_s: float) -> bool:
        """Block (wall time) until ``can_taken >= frames``; False after ``timeout_s``."""
        if self.can_taken >= frames:
            return True  # it only grows: reached already, no lock or condition needed
        with self._changed:
            self._awaited.append(frames)
            try:
                return self._changed.wait_for(lambda: self.can_taken >= frames, timeout_s)
            finally:
                self._awaited.remove(frames)

    def tcp_connected(self, key: str) -> None:
        """A new connection with local address ``key``: its counts start at zero (a
        reused local port is another connection)."""
        with self._changed:
            self.tcp.pop(key, None)
            self.tcp[key] = TcpCount()
            while len(self.tcp) > MAX_TCP_ENTRIES:
                del self.tcp[next(iter(self.tcp))]

    def note_tcp_sent(self, key: str, nbytes: int) -> None:
        """``nbytes`` written to the connection ``key``."""
        with self._changed:
            self.tcp.setdefault(key, TcpCount()).sent += nbytes

    def note_tcp_read(self, key: str, nbytes: int) -> None:
        """``nbytes`` read from the connection ``key``."""
        with self._changed:
            self.tcp.setdefault(key, TcpCount()).read += nbytes

    def counts(self) -> dict[str, Any]:
        """The protocol's ``counts`` object: ``{"can_sent": n, "can_taken": n,
        "tcp": {"127.0.0.1:PORT": {"sent": bytes, "read": bytes}}}``."""
        with self._changed:
            return {
                "can_sent": self.can_sent,
                "can_taken": self.can_taken,
                "tcp": {k: {"sent": c.sent, "read": c.read} for k, c in self.tcp.items()},
            }

    def counts_json(self) -> str:
        """:meth:`counts` as the protocol's compact JSON text, json.dumps' bytes written
        directly (see :func:`_json_number`): the counts are ints (they start at 0 and the
        methods above add whole frames and byte counts), the keys strings."""
        with self._changed:
            tcp = ",".join(
                f'{_json_string(k)}:{{"sent":{c.sent},"read":{c.read}}}'
                for k, c in self.tcp.items()
            )
            return f'{{"can_sent":{self.can_sent},"can_taken":{self.can_taken},"tcp":{{{tcp}}}}}'


class Clock(Protocol):
    """Monotonic time source (s) with interruptible waits, and the traffic counters."""

    traffic: Traffic

    def now_s(self) -> float:
        """The current instant (s)."""
        ...

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        """Sleep until ``at_s``; return False if ``stop`` was set first."""
        ...

    def wait_readable(self, sock: socket.socket, deadline_s: float, stop: threading.Event) -> bool:
        """Wait until bytes (or EOF) are readable on ``sock``, at the latest until
        ``deadline_s``: True when readable; False at the deadline or when stopped."""
        ...

    def on_frame(self, stamp_s: float | None) -> None:
        """The CAN notifier thread is about to hand on a frame the bus stamped
        ``stamp_s`` (None: it has been handed on)."""
        ...


def _select_readable(sock: socket.socket, timeout_s: float) -> bool:
    """``select`` on one socket; a closed socket counts as readable (its read fails)."""
    try:
        ready, _, _ = select.select([sock], [], [], max(timeout_s, 0.0))
    except InterruptedError:
        return False  # the caller loops (PEP 475 retries itself; kept for clarity)
    except (ValueError, OSError):
        return True  # fd gone: let the reader see the failure
    return bool(ready)


class MonotonicClock:
    """Production clock: ``time.monotonic`` (the single clock read of the process)."""

    def __init__(self) -> None:
        self.traffic = Traffic()

    def now_s(self) -> float:
        """``time.monotonic()`` in seconds."""
        return time.monotonic()

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        """Wait on ``stop`` until ``at_s`` (returns early, False, when stopped)."""
        while True:
            remaining = at_s - self.now_s()
            if remaining <= 0.0:
                return not stop.is_set()
            if stop.wait(remaining):
                return False

    def wait_readable(self, sock: socket.socket, deadline_s: float, stop: threading.Event) -> bool:
        """``select`` with the time left, looking at ``stop`` every ``STOP_POLL_S``."""
        while not stop.is_set():
            remaining = deadline_s - self.now_s()
            if remaining <= 0.0:
                return _select_readable(sock, 0.0)  # one last look, no waiting
            if _select_readable(sock, min(remaining, STOP_POLL_S)):
                return True
        return False

    def on_frame(self, stamp_s: float | None) -> None:
        """Frames are stamped with this clock when they are handled: nothing to note."""

    def close(self) -> None:
        """Nothing to release (a served clock has a connection to close)."""


class ServedClock:
    """Virtual time from the rig's time service (docs/virtual-time.md "The time protocol
    (rig <-> controller)"): every wait is a ``wait`` message and ends at its ``grant``.

    Connects at construction: ``hello`` with the pid, then the first ``time`` message
    sets the clock. :meth:`now_s` is read by python-can's notifier thread (frame
    callbacks) and by signal handlers; it is one float, written only by the waiting
    thread. One wait at a time (a lock): the protocol has one outstanding ``wait``.

    Raises:
        ControllerError: the time service cannot be reached, closes the connection,
            breaks the protocol, or the CAN frames it announces do not arrive.
    """

    def __init__(self, host: str, port: int, *, connect_timeout_s: float = 5.0) -> None:
        self.traffic = Traffic()
        self._where = f"time service {host}:{port}"
        self._now_s = 0.0
        self._frame = threading.local()  # the notifier thread's frame being handed on
        self._seq = 0
        self._buffer = bytearray()
        # Each socket's key, read once (getsockname is a system call, at every socket
        # wait otherwise); with the descriptor it was read on (see _socket_key).
        self._keys: weakref.WeakKeyDictionary[socket.socket, tuple[int, str]] = (
            weakref.WeakKeyDictionary()
        )
        self._lock = threading.Lock()
        self._closed = False
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as exc:
            raise ControllerError(
                f"{self._where}: cannot connect: {exc}; the rig starts it before the "
                "controller (clock.kind served): is the rig running?"
            ) from exc
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._send({"op": "hello", "pid": os.getpid()})
            self._handshake(connect_timeout_s)
            self._sock.settimeout(STOP_POLL_S)
        except (ControllerError, OSError) as exc:
            self._sock.close()
            self._closed = True
            if isinstance(exc, ControllerError):
                raise
            raise ControllerError(f"{self._where}: handshake failed: {exc}") from exc

    def _handshake(self, timeout_s: float) -> None:
        """Read the first message, which must be ``time``, and take it (a wall-clock
        bound: the rig answers ``hello`` at once)."""
        self._sock.settimeout(timeout_s)
        try:
            message = self._next_message(None)
        except TimeoutError as exc:
            raise ControllerError(
                f"{self._where}: no time message within {timeout_s} s of hello"
            ) from exc
        if message is None or message.get("op") != "time":
            raise ControllerError(f"{self._where}: expected a time message first, got {message}")
        self._take_time(message)

    # -- the Clock protocol ---------------------------------------------------------

    def now_s(self) -> float:
        """The virtual time (s) the rig last gave; in the CAN notifier thread, while it
        hands on a frame, the instant the bus stamped on that frame (its arrival)."""
        stamp: float | None = getattr(self._frame, "stamp_s", None)
        return self._now_s if stamp is None else stamp

    def on_frame(self, stamp_s: float | None) -> None:
        """Frames reach this process as the rig's hub puts them on the bus, each stamped
        with that virtual instant (socketcand's frame time), while the controller may be
        waiting at an earlier one: so their callbacks read the stamp, not the last
        grant. A grant ends only once every frame sent before it has been handed on
        (``expect_can``), so no later frame is ever seen early."""
        self._frame.stamp_s = stamp_s

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        """Wait (``sock: null``) until the rig grants ``at_s``; False when ``stop`` was
        set first (then ``run`` has been sent)."""
        if at_s <= self._now_s:
            return not stop.is_set()
        if stop.is_set():
            return False
        granted = self._wait(until_s=at_s, sock=None, stop=stop)
        return granted is not None and not stop.is_set()

    def wait_readable(self, sock: socket.socket, deadline_s: float, stop: threading.Event) -> bool:
        """Wait until the rig says bytes (or EOF) are there on ``sock``, at the latest
        until ``deadline_s``: the grant's ``readable``. Always asks the rig (even at or
        past the deadline), which alone knows what it has written."""
        if stop.is_set():
            return False
        granted = self._wait(until_s=deadline_s, sock=self._socket_key(sock), stop=stop)
        return bool(granted)

    def _socket_key(self, sock: socket.socket) -> str:
        """:func:`socket_key`, kept per socket object while its descriptor is the same
        and its address a bound one: a connected socket's local address does not
        change. A closed socket (descriptor -1) is asked again, so that it fails as
        before; an unbound one (port 0, or the wildcard address) is not kept."""
        fd = sock.fileno()
        known = self._keys.get(sock)
        if known is not None and known[0] == fd and fd != -1:
            return known[1]
        key = socket_key(sock)
        host, _, port = key.rpartition(":")
        if fd != -1 and port != "0" and host not in ("0.0.0.0", "::"):
            self._keys[sock] = (fd, key)
        return key

    def close(self) -> None:
        """Say ``bye`` and close the connection (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send({"op": "bye"})
        except ControllerError:
            pass  # the rig is gone already: nothing to tell it
        finally:
            self._sock.close()

    # -- the protocol ---------------------------------------------------------------

    def _wait(self, *, until_s: float, sock: str | None, stop: threading.Event) -> bool | None:
        """One ``wait``: the grant's ``readable``, or None when stopped (``run`` sent)."""
        with self._lock:
            if self._closed:
                raise ControllerError(f"{self._where}: the served clock is closed")
            self._seq += 1
            seq = self._seq
            self._send_line(
                wait_line(
                    seq=seq, until_s=until_s, sock=sock, counts_json=self.traffic.counts_json()
                )
            )
            while True:
                message = self._next_message(stop)
                if message is None:
                    self._send({"op": "run", "seq": seq})
                    return None
                readable = self._handle(message, seq=seq)
                if readable is not None:
                    return readable

    def _handle(self, message: dict[str, Any], *, seq: int) -> bool | None:
        """Take one message during wait ``seq``; the grant's ``readable`` when it ends
        the wait, else None."""
        op = message.get("op")
        if op == "time":
            self._take_time(message)
            return None
        if op != "grant":
            raise ControllerError(f"{self._where}: unknown message {message}")
        granted = _int_field(message, "seq", self._where)
        if granted < seq:
            return None  # stale: an earlier wait's, ended by run
        if granted > seq:
            raise ControllerError(
                f"{self._where}: grant for wait {granted}, but the controller waits in {seq}"
            )
        self._move_to(message)
        readable = message.get("readable", False)
        if not isinstance(readable, bool):
            raise ControllerError(f"{self._where}: grant with a non-boolean readable: {message}")
        return readable

    def _take_time(self, message: dict[str, Any]) -> None:
        """``time``: take in the announced frames, move the clock, answer ``ack``."""
        self._move_to(message)
        self._send_line(ack_line(self.traffic.counts_json()))

    def _move_to(self, message: dict[str, Any]) -> None:
        """Wait for ``expect_can`` frames taken in, then set the clock to ``t``."""
        t_s = _float_field(message, "t", self._where)
        frames = _int_field(message, "expect_can", self._where)
        if not self.traffic.wait_can_taken(frames, timeout_s=EXPECT_CAN_WALL_S):
            counts = self.traffic.counts()
            raise ControllerError(
                f"{self._where}: expects {frames} CAN frames taken in before t = {t_s} s, "
                f"the controller has taken {counts['can_taken']} (sent {counts['can_sent']}) "
                f"after {EXPECT_CAN_WALL_S} s: frames lost between the hub and the "
                "controller's notifier"
            )
        if t_s < self._now_s:
            raise ControllerError(f"{self._where}: moves time back from {self._now_s} s to {t_s} s")
        self._now_s = t_s

    def _send(self, message: dict[str, Any]) -> None:
        self._send_line((_compact_json(message) + "\n").encode())

    def _send_line(self, line: bytes) -> None:
        try:
            self._sock.sendall(line)
        except OSError as exc:
            raise ControllerError(f"{self._where}: connection broken while sending: {exc}") from exc

    def _next_message(self, stop: threading.Event | None) -> dict[str, Any] | None:
        """The next message (buffered lines first); None once ``stop`` is set and none
        is buffered. Without ``stop`` the socket's timeout raises TimeoutError."""
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                line = bytes(self._buffer[:end])
                del self._buffer[: end + 1]
                return _parse(line, self._where)
            if stop is not None and stop.is_set():
                return None
            try:
                chunk = self._sock.recv(65536)
            except TimeoutError:
                if stop is None:
                    raise
                continue
            except OSError as exc:
                raise ControllerError(f"{self._where}: connection broken: {exc}") from exc
            if not chunk:
                raise ControllerError(
                    f"{self._where}: closed the connection (EOF); the rig ended the run "
                    "or its time service failed"
                )
            self._buffer += chunk


def _parse(line: bytes, where: str) -> dict[str, Any]:
    try:
        message = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ControllerError(f"{where}: unreadable message {line[:200]!r}: {exc}") from exc
    if not isinstance(message, dict):
        raise ControllerError(f"{where}: a message must be a JSON object, got {line[:200]!r}")
    return message


def _float_field(message: dict[str, Any], name: str, where: str) -> float:
    value = message.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ControllerError(f"{where}: {message.get('op')} without a number {name!r}: {message}")
    return float(value)


def _int_field(message: dict[str, Any], name: str, where: str) -> int:
    value = message.get(name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ControllerError(
            f"{where}: {message.get('op')} without an integer {name!r}: {message}"
        )
    return value


def make_clock(config: ClockConfig) -> MonotonicClock | ServedClock:
    """The clock the config's ``clock:`` section names.

    Raises:
        ControllerError: a served clock cannot reach its time service.
    """
    if config.kind is ClockKind.SERVED:
        if config.port is None:  # the config validator already refuses it
            raise ControllerError("clock.kind served needs clock.port")
        return ServedClock(config.host, config.port, connect_timeout_s=config.connect_timeout_s)
    return MonotonicClock()
