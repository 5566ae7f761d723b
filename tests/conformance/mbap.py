"""A minimal blocking Modbus TCP client for the tests: raw frames in, raw frames out.

Written from the Modbus TCP spec (MBAP header: transaction id, protocol id 0, length,
unit id), independent of the emulator's code, so the tests can send what a standard
client never would (pipelined, malformed, unknown function codes).
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass


class MbapError(AssertionError):
    """The peer answered something that is not a Modbus TCP response to our request."""


@dataclass(frozen=True)
class Reply:
    """One response ADU: transaction id, unit id, function byte and the data after it."""

    transaction_id: int
    unit_id: int
    function: int
    data: bytes

    @property
    def is_exception(self) -> bool:
        """True for an exception response (function byte with bit 7 set)."""
        return bool(self.function & 0x80)

    @property
    def exception_code(self) -> int:
        """The exception code of an exception response."""
        assert self.is_exception, f"not an exception: {self}"
        return self.data[0]

    def registers(self) -> list[int]:
        """Register values of an FC 3/4/23 response."""
        assert not self.is_exception, f"exception {self.data.hex()} for FC {self.function & 0x7F}"
        count = self.data[0]
        return list(struct.unpack(f">{count // 2}H", self.data[1 : 1 + count]))

    def bits(self, count: int) -> list[bool]:
        """The first ``count`` bits of an FC 1/2 response."""
        assert not self.is_exception, f"exception {self.data.hex()}"
        payload = self.data[1:]
        return [bool(payload[i // 8] >> (i % 8) & 1) for i in range(count)]


def adu(*, transaction_id: int, pdu: bytes, unit_id: int = 1, protocol_id: int = 0) -> bytes:
    """A Modbus TCP ADU around ``pdu`` (function code + data)."""
    return struct.pack(">HHHB", transaction_id, protocol_id, len(pdu) + 1, unit_id) + pdu


def read_pdu(fc: int, address: int, count: int) -> bytes:
    """PDU of FC 1/2/3/4."""
    return struct.pack(">BHH", fc, address, count)


def write_registers_pdu(address: int, values: list[int]) -> bytes:
    """PDU of FC 16."""
    return struct.pack(f">BHHB{len(values)}H", 16, address, len(values), 2 * len(values), *values)


class MbapClient:
    """A blocking Modbus TCP connection with a receive timeout (``timeout_s``)."""

    def __init__(self, host: str, port: int, *, timeout_s: float = 2.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._tid = 0
        self._buffer = b""

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def __enter__(self) -> MbapClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def next_tid(self) -> int:
        """A fresh transaction id."""
        self._tid = (self._tid + 1) & 0xFFFF
        return self._tid

    def send(self, data: bytes) -> None:
        """Send raw bytes."""
        self.sock.sendall(data)

    def _recv_exact(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("peer closed the connection")
            self._buffer += chunk
        data, self._buffer = self._buffer[:n], self._buffer[n:]
        return data

    def receive(self) -> Reply:
        """Read one response ADU; raises ConnectionError on EOF, TimeoutError on silence."""
        header = self._recv_exact(7)
        tid, pid, length, unit = struct.unpack(">HHHB", header)
        if pid != 0 or length < 2:
            raise MbapError(f"bad MBAP header {header.hex()}")
        body = self._recv_exact(length - 1)
        return Reply(transaction_id=tid, unit_id=unit, function=body[0], data=body[1:])

    def request(self, pdu: bytes, *, unit_id: int = 1) -> Reply:
        """Send one request and return its response (transaction id checked)."""
        tid = self.next_tid()
        self.send(adu(transaction_id=tid, pdu=pdu, unit_id=unit_id))
        reply = self.receive()
        if reply.transaction_id != tid:
            raise MbapError(f"transaction id {reply.transaction_id}, expected {tid}")
        return reply

    def read_registers(self, address: int, count: int, *, fc: int = 3) -> list[int]:
        """FC 3 (or 4) read; raises AssertionError on an exception response."""
        return self.request(read_pdu(fc, address, count)).registers()

    def write_registers(self, address: int, values: list[int]) -> Reply:
        """FC 16 write."""
        return self.request(write_registers_pdu(address, values))

    def is_closed_by_peer(self, *, timeout_s: float = 2.0) -> bool:
        """True if the peer closes (EOF or reset) within ``timeout_s`` without sending."""
        self.sock.settimeout(timeout_s)
        try:
            data = self.sock.recv(1)
        except ConnectionResetError:
            return True
        except TimeoutError:
            return False
        return data == b""
