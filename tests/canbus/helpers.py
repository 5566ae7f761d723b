"""Small clients for the hub tests: python-can's stock socketcand bus and a raw socket."""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Iterator

import can

# The hub holds frames for a client that just joined for join_settle_s (50 ms, the
# python-can handshake workaround); tests wait this long (6x) before relying on delivery.
JOIN_SETTLE_WAIT_S = 0.3


@contextlib.contextmanager
def stock_bus(port: int, *, settle: bool = True) -> Iterator[can.BusABC]:
    """python-can's stock socketcand interface on the hub at ``port``; shut down after."""
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
    try:
        if settle:
            time.sleep(JOIN_SETTLE_WAIT_S)
        yield bus
    finally:
        bus.shutdown()


def recv_all(bus: can.BusABC, *, count: int, timeout_s: float) -> list[can.Message]:
    """Receive up to ``count`` frames, giving up after ``timeout_s`` in total."""
    deadline_s = time.monotonic() + timeout_s
    messages: list[can.Message] = []
    while len(messages) < count:
        left_s = deadline_s - time.monotonic()
        if left_s <= 0.0:
            break
        message = bus.recv(timeout=min(left_s, 0.2))
        if message is not None and not message.is_error_frame:
            messages.append(message)
    return messages


class RawClient:
    """A hand-driven socketcand client on a plain TCP socket."""

    def __init__(self, port: int, *, rcvbuf_bytes: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf_bytes is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        self.sock.settimeout(5.0)
        self.sock.connect(("127.0.0.1", port))
        self.buffer = b""

    def read_until(self, marker: bytes, *, timeout_s: float = 5.0) -> bytes:
        deadline_s = time.monotonic() + timeout_s
        while marker not in self.buffer:
            if time.monotonic() > deadline_s:
                raise AssertionError(f"no {marker!r} within {timeout_s} s; got {self.buffer!r}")
            chunk = self.sock.recv(4096)
            if not chunk:
                raise AssertionError(f"hub closed before {marker!r}; got {self.buffer!r}")
            self.buffer += chunk
        head, _, self.buffer = self.buffer.partition(marker)
        return head + marker

    def handshake(self, *, raw: bool = True) -> None:
        assert self.read_until(b"< hi >").strip() == b"< hi >"
        self.sock.sendall(b"< open can0 >")
        assert self.read_until(b"< ok >").strip() == b"< ok >"
        if raw:
            self.sock.sendall(b"< rawmode >")
            assert self.read_until(b"< ok >").strip() == b"< ok >"

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def closed_by_hub(self, *, timeout_s: float = 5.0) -> bool:
        """Whether the hub closes the connection within ``timeout_s`` (reads to EOF)."""
        deadline_s = time.monotonic() + timeout_s
        while time.monotonic() < deadline_s:
            self.sock.settimeout(max(0.01, deadline_s - time.monotonic()))
            try:
                chunk = self.sock.recv(65536)
            except TimeoutError:
                return False
            except ConnectionResetError:
                return True
            if not chunk:
                return True
        return False

    def close(self) -> None:
        self.sock.close()
