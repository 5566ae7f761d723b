"""The BL20-PG-EN gateway over Modbus TCP: the one adapter around pymodbus.

Reads the packed input image (FC 3, or FC 4 by config: both read the same space [A])
from ``station.input_start_register`` and writes the output word to
``station.output_register`` (0x0800, FC 6).  With ``gateway.watchdog_preset_ms`` set,
each new connection first writes the gateway's watchdog preset (0x1120); with
``gateway.claim_write_permission`` the first output write of each connection is preceded
by the connection mode 0x1130 = 0x0001 (one writer; the writing connection takes the
permission if no other holds it).  Every
request has the configured timeout; a failed request closes the connection, except a
refused output write (below).

Write permission (docs/hardware.md, 0x1130): a station that lets one connection write
answers every other connection's write with exception 01.  Such a refusal is not a
broken link: the connection is kept (the inputs are still read), the write is tried
again at every poll (on a station whose permission goes with the first write, it is
taken as soon as the holder leaves), and while the refusals go on the connection is
renewed once every ``gateway.reconnect_max_s`` (a station that grants the permission at
connect, 0x1130 bit 1, gives it to a new connection only; with the claim, the mode is
written again).  A refusal raises :class:`~controller.errors.OutputsRefusedError`; with
``gateway.verify_outputs`` the output word is read back after each write and a
different word raises it too.  A lost or refused
connection spaces the reconnects by an exponential back-off
(``gateway.reconnect_initial_s`` doubling up to ``gateway.reconnect_max_s``) measured on
the runtime's clock (``now_s`` is passed in; nothing here reads a clock); a gateway that
answers late or with an exception is reconnected at the next poll.

pymodbus seam (misbehaviour worked around here, and only here): after a response
timeout the sync client keeps the TCP connection and a late answer then arrives as the
reply to the *next* request, which pymodbus rejects with a transaction-id mismatch; and
its own reconnect delay runs on a private clock; and a connection reset by the peer
during a read escapes its ``recv`` as a bare ``ConnectionResetError`` (OSError) instead
of a ModbusException.  So the client is created with ``retries=0``, every request here
catches ModbusException and OSError, and on any failure this adapter closes the socket
itself and owns the back-off.

The request timeout runs on the runtime's clock (docs/virtual-time.md "What the
controller keeps on its clock"): the sync client's ``send`` and ``recv`` (what its
transaction manager calls for every request) are its one seam, taken by
:class:`_ClockedTcpClient`.  At ``send`` the request's deadline is the clock's now plus
``gateway.request_timeout_s``; at ``recv`` the clock's ``wait_readable`` waits for the
answer until that deadline.  No answer by then is returned as pymodbus' own ``recv``
returns it at its timeout (no bytes), so the transaction manager raises its "no
response" ModbusIOException as before.  With the production clock that wait is
``select`` with the time left, as pymodbus' own.  Both count the bytes into
``clock.traffic.tcp`` (per connection, by local address), which the served clock reports
to the rig.  Left on pymodbus' wall clock: the TCP connect, and an answer split into
several TCP segments whose rest comes more than the timeout of wall time after its
first bytes is cut off (its transaction manager's own deadline); on loopback, with a
gateway that writes each answer at once, that does not happen.
"""

from __future__ import annotations

import threading
from typing import Any

from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException

from controller.clock import Clock, socket_key
from controller.config import GatewayConfig, ModbusFunction, StationConfig
from controller.errors import GatewayError, GatewayUnavailableError, OutputsRefusedError

WATCHDOG_PRESET_REGISTER = 0x1120
CONNECTION_MODE_REGISTER = 0x1130
CLAIM_CONNECTION_MODE = 0x0001
"""0x1130 bit 0: one connection writes, the others are refused; bit 1 clear: the
permission goes with the first write, not to whoever connects first (so a read-only
client that connects while the controller is away cannot take it)."""
EXCEPTION_ILLEGAL_FUNCTION = 0x01
"""What a BL20 answers a write without write permission (docs/hardware.md)."""


def _unreachable(exc: BaseException) -> bool:
    """A lost or refused connection (back off) rather than a late answer (retry at once)."""
    return isinstance(exc, ConnectionException | OSError)


class _ClockedTcpClient(ModbusTcpClient):
    """pymodbus' sync TCP client whose answer wait runs on the runtime's clock and
    whose bytes are counted (see the module docstring).

    ``stop`` ends a wait early (as a timeout); the gateway adapter passes a private one
    that is never set, so that the shutdown's last output write still gets its answer.
    """

    def __init__(self, *, gateway: GatewayConfig, clock: Clock, stop: threading.Event) -> None:
        super().__init__(
            gateway.host,
            port=gateway.port,
            timeout=gateway.request_timeout_s,
            retries=0,
            reconnect_delay=0,
        )
        self._clock = clock
        self._stop = stop
        self._request_timeout_s = gateway.request_timeout_s
        self._deadline_s = float("-inf")
        self._key: str | None = None

    def connect(self) -> bool:
        """pymodbus' connect; a new connection starts its byte counts at zero."""
        was_connected = self.socket is not None
        connected = bool(super().connect())  # type: ignore[no-untyped-call]
        if connected and not was_connected and self.socket is not None:
            self._key = socket_key(self.socket)
            self._clock.traffic.tcp_connected(self._key)
        return connected

    def send(self, request: bytes, addr: tuple[Any, ...] | None = None) -> int:
        """Send (pymodbus), count the bytes, and start the request's timeout."""
        sent = int(super().send(request, addr))
        self._deadline_s = self._clock.now_s() + self._request_timeout_s
        if sent and self._key is not None:
            self._clock.traffic.note_tcp_sent(self._key, sent)
        return sent

    def recv(self, size: int | None) -> bytes:
        """Wait on the clock until the answer is readable or the request's deadline;
        then pymodbus' read (counted), or no bytes: its timeout."""
        sock = self.socket
        if sock is not None and not self._clock.wait_readable(sock, self._deadline_s, self._stop):
            return b""
        data = super().recv(size)
        if data and self._key is not None:
            self._clock.traffic.note_tcp_read(self._key, len(data))
        return data


class GatewayClient:
    """Polls one BL20 station.

    Args:
        gateway: host, port, unit id, timeouts and back-off.
        station: where the input image and the output word are.
        clock: the runtime's clock: the request timeout runs on it, and the bytes are
            counted into its traffic.
    """

    def __init__(self, *, gateway: GatewayConfig, station: StationConfig, clock: Clock) -> None:
        self._gateway = gateway
        self._station = station
        self._input_words = station.input_words()  # the packed image's length, every poll
        self._client = _ClockedTcpClient(gateway=gateway, clock=clock, stop=threading.Event())
        self._next_attempt_at_s = float("-inf")
        self._backoff_s = gateway.reconnect_initial_s
        self._renew_at_s: float | None = None  # refused writes: renew the connection then
        self.connects = 0
        self.failures = 0
        self.refusals = 0
        self._taken_on_connection = False  # a write was taken on this connection
        self._claim_pending = False  # claim before this connection's first output write
        self.claim_refused = False  # the last claim of the write permission was refused

    @property
    def connected(self) -> bool:
        """A TCP connection is open."""
        return bool(self._client.connected)

    def _fail(
        self, *, now_s: float, what: str, exc: Exception | None, backoff: bool = True
    ) -> GatewayError:
        """Close the connection; with ``backoff`` (the gateway is not reachable) space the
        next connect by the back-off, without (it answered late or with an exception)
        reconnect at the next request."""
        self.failures += 1
        self._client.close()  # type: ignore[no-untyped-call]
        if backoff:
            self._next_attempt_at_s = now_s + self._backoff_s
            self._backoff_s = min(self._backoff_s * 2.0, self._gateway.reconnect_max_s)
        else:
            self._next_attempt_at_s = now_s
        reason = f"{what}: {exc}" if exc is not None else what
        return GatewayError(
            f"gateway {self._gateway.host}:{self._gateway.port}: {reason}; "
            f"next attempt in {self._next_attempt_at_s - now_s:.2f} s"
        )

    def _ensure_connected(self, *, now_s: float) -> None:
        if self._client.connected:
            return
        if now_s < self._next_attempt_at_s:
            raise GatewayUnavailableError(
                f"gateway {self._gateway.host}:{self._gateway.port}: down, back-off until "
                f"{self._next_attempt_at_s:.3f} s"
            )
        if not self._client.connect():
            raise self._fail(now_s=now_s, what="connect failed", exc=None)
        self.connects += 1
        self._taken_on_connection = False
        preset = self._gateway.watchdog_preset_ms
        if preset is not None:
            # 0x1120 watchdog preset (ms, 0 = off): with a preset the gateway drops the
            # outputs to 0 when the controller stops talking (docs/hardware.md [A]).
            try:
                response = self._client.write_register(
                    WATCHDOG_PRESET_REGISTER, preset, device_id=self._gateway.unit_id
                )
            except (ModbusException, OSError) as exc:
                raise self._fail(now_s=now_s, what="watchdog preset write failed", exc=exc) from exc
            if response.isError():
                raise self._fail(now_s=now_s, what=f"watchdog preset answered {response}", exc=None)
        # the claim waits for the first output write of the connection: the read goes
        # first, as without it, so a slow station costs no extra round trip before it
        self._claim_pending = self._gateway.claim_write_permission

    def _claim(self, *, now_s: float, confirmed: bool) -> None:
        """Write 0x1130 = 0x0001. Refused (another connection holds the permission, or
        the station does not have the register): the connection stays; the output
        writes then report what that means, and a later connection claims again.
        Unconfirmed (a late gateway, :meth:`send_outputs_unconfirmed`): sent without
        waiting for the answer."""
        try:
            response = self._client.write_register(
                CONNECTION_MODE_REGISTER,
                CLAIM_CONNECTION_MODE,
                device_id=self._gateway.unit_id,
                no_response_expected=not confirmed,
            )
        except (ModbusException, OSError) as exc:
            raise self._fail(
                now_s=now_s,
                what="write permission claim failed",
                exc=exc,
                backoff=_unreachable(exc),
            ) from exc
        self._claim_pending = False
        self.claim_refused = confirmed and bool(response.isError())

    def read_inputs(self, *, now_s: float) -> list[int]:
        """The packed input image, ``station.input_words()`` registers.

        Raises:
            GatewayUnavailableError: down and still backing off (no traffic sent).
            GatewayError: connect failure, timeout, Modbus exception or short answer.
        """
        self._ensure_connected(now_s=now_s)
        count = self._input_words
        start = self._station.input_start_register
        try:
            if self._gateway.read_function is ModbusFunction.INPUT:
                response = self._client.read_input_registers(
                    start, count=count, device_id=self._gateway.unit_id
                )
            else:
                response = self._client.read_holding_registers(
                    start, count=count, device_id=self._gateway.unit_id
                )
        except (ModbusException, OSError) as exc:
            raise self._fail(
                now_s=now_s, what="read failed", exc=exc, backoff=_unreachable(exc)
            ) from exc
        if response.isError():
            raise self._fail(now_s=now_s, what=f"read answered {response}", exc=None, backoff=False)
        registers = list(response.registers)
        if len(registers) < count:
            raise self._fail(now_s=now_s, what=f"short read {len(registers)}/{count}", exc=None)
        self._backoff_s = self._gateway.reconnect_initial_s
        return registers[:count]

    def write_outputs(self, *, now_s: float, word: int) -> None:
        """Write the output word (FC 6) to the output register; with
        ``gateway.verify_outputs`` read it back (FC 3) and compare.

        Raises:
            OutputsRefusedError: the station refused the write (exception 01: another
                connection holds the write permission) or, verifying, holds another word;
                the connection is kept.
            GatewayUnavailableError, GatewayError: as :meth:`read_inputs`.
        """
        if self._renew_at_s is not None and now_s >= self._renew_at_s and self._client.connected:
            # refusals for a while: a new connection (granted at connect; claims again)
            self._client.close()  # type: ignore[no-untyped-call]
            self._renew_at_s = now_s + self._gateway.reconnect_max_s
        self._ensure_connected(now_s=now_s)
        if self._claim_pending:
            self._claim(now_s=now_s, confirmed=True)
        register = self._station.output_register
        try:
            response = self._client.write_register(register, word, device_id=self._gateway.unit_id)
        except (ModbusException, OSError) as exc:
            raise self._fail(
                now_s=now_s, what="write failed", exc=exc, backoff=_unreachable(exc)
            ) from exc
        if response.isError():
            if getattr(response, "exception_code", None) == EXCEPTION_ILLEGAL_FUNCTION:
                raise self._refused(now_s=now_s, what="output write refused (exception 01)")
            raise self._fail(
                now_s=now_s, what=f"write answered {response}", exc=None, backoff=False
            )
        if self._gateway.verify_outputs:
            try:
                back = self._client.read_holding_registers(
                    register, count=1, device_id=self._gateway.unit_id
                )
            except (ModbusException, OSError) as exc:
                raise self._fail(
                    now_s=now_s, what="output read-back failed", exc=exc, backoff=_unreachable(exc)
                ) from exc
            if back.isError() or not back.registers:
                raise self._fail(
                    now_s=now_s, what=f"output read-back answered {back}", exc=None, backoff=False
                )
            if back.registers[0] != word:
                raise self._refused(
                    now_s=now_s,
                    what=f"output word reads 0x{back.registers[0]:04X} after writing 0x{word:04X}",
                )
        self._renew_at_s = None
        self._taken_on_connection = True

    def _refused(self, *, now_s: float, what: str) -> OutputsRefusedError:
        """A refused (or not kept) output write: the connection stays; it is renewed if
        the refusals last ``gateway.reconnect_max_s``."""
        self.refusals += 1
        if self._renew_at_s is None:
            self._renew_at_s = now_s + self._gateway.reconnect_max_s
        claim = "; the write permission claim at connect was refused" if self.claim_refused else ""
        # Our own previous connection may still hold the permission at the station for a
        # moment after we closed it (the station has not processed the close yet): a
        # refusal on a new connection that replaced one of ours is not yet definite.
        return OutputsRefusedError(
            f"gateway {self._gateway.host}:{self._gateway.port}: {what}{claim}; "
            f"connection kept, the write is tried again at the next poll",
            definite=self._taken_on_connection or self.connects <= 1,
        )

    def send_outputs_unconfirmed(self, *, now_s: float, word: int) -> None:
        """Send the output word without waiting for the answer, then drop the connection.

        For a gateway that is reachable but does not answer in time: the write still
        takes effect there (the safe-state lamp goes on) without blocking the poll; the
        connection is closed so that the late answer cannot be taken for another one.

        Raises:
            GatewayUnavailableError, GatewayError: not reachable (no traffic sent).
        """
        self._ensure_connected(now_s=now_s)
        try:
            if self._claim_pending:
                self._claim(now_s=now_s, confirmed=False)
            self._client.write_register(
                self._station.output_register,
                word,
                device_id=self._gateway.unit_id,
                no_response_expected=True,
            )
        except (ModbusException, OSError) as exc:
            raise self._fail(
                now_s=now_s, what="unconfirmed write failed", exc=exc, backoff=_unreachable(exc)
            ) from exc
        finally:
            self._client.close()  # type: ignore[no-untyped-call]

    def close(self) -> None:
        """Close the connection (idempotent)."""
        self._client.close()  # type: ignore[no-untyped-call]
