"""The gateway on the wire: a pymodbus Modbus TCP server in front of :class:`Bl20Gateway`.

pymodbus provides the asyncio listener and transport plumbing (``ModbusTcpServer`` /
``ModbusProtocol``) and the response PDUs and MBAP encoding (``pymodbus.pdu`` classes,
``FramerSocket.buildFrame``). What bare pymodbus 3.16 does wrong for a device that must be
indistinguishable from a BL20 is fixed at ONE seam, :class:`Bl20FramingSeam`, the
per-connection protocol object (see its docstring for each misbehaviour).

Time is injected: the server never reads a clock itself but calls ``clock.now_s()`` (a
:class:`~common.clock.Clock`, seconds, monotonic) once per request, calls
``before_request(now_s)`` (the rig advances the plant to that instant and feeds the
gateway), then answers. Every request and connection event
goes to ``recorder(event)`` as a :class:`ModbusEvent`.
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import itertools
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

from pymodbus.framer import FramerSocket
from pymodbus.pdu import DecodePDU, ExceptionResponse, ModbusPDU
from pymodbus.pdu.bit_message import (
    ReadCoilsResponse,
    ReadDiscreteInputsResponse,
    WriteMultipleCoilsResponse,
    WriteSingleCoilResponse,
)
from pymodbus.pdu.register_message import (
    ReadHoldingRegistersResponse,
    ReadInputRegistersResponse,
    ReadWriteMultipleRegistersResponse,
    WriteMultipleRegistersResponse,
    WriteSingleRegisterResponse,
)
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice
from pymodbus.transport import CommParams, CommType, ModbusProtocol

from common.clock import Clock
from emulators.bl20.gateway import Bl20Gateway, Bl20ModbusError, ExcCode
from emulators.bl20.modbus_faults import ForeignWriter, ProtocolFaults

SUPPORTED_FUNCTION_CODES = frozenset({1, 2, 3, 4, 5, 6, 15, 16, 23})
"""Function codes of the BL20-PG-EN [V, BL20-E-GW-EN data sheet]; FC 22 is not one."""

MBAP_HEADER_BYTES = 7  # transaction id, protocol id, length, unit id
MAX_MBAP_LENGTH = 254  # unit id + the largest PDU (253 bytes), Modbus TCP spec 4.1


class ModbusServerError(RuntimeError):
    """The server could not start (port in use, bad host) or was used in the wrong state."""


@dataclass(frozen=True, kw_only=True)
class ModbusEvent:
    """One thing that happened at the gateway's Modbus interface.

    ``kind``: ``request`` (with ``response`` ``ok`` / ``exception`` / ``dropped``),
    ``connect``, ``disconnect``, ``refused`` (connection limit or offline),
    ``framing_error`` (connection closed), ``reset`` (a fault reset the connection).
    ``at_s`` is the request's instant on the injected clock; ``values`` are the words or
    bits written (writes) or read (reads); FC 23 records its read span in ``address`` /
    ``count`` / ``values`` and its write in ``write_address`` / ``written``;
    ``exception_code`` is set for exceptions.
    """

    at_s: float
    kind: str
    client: str
    transaction_id: int | None = None
    unit_id: int | None = None
    function_code: int | None = None
    address: int | None = None
    count: int | None = None
    values: tuple[int, ...] | None = None
    response: str | None = None
    exception_code: int | None = None
    write_address: int | None = None
    written: tuple[int, ...] | None = None
    detail: str = ""

    def as_record(self) -> dict[str, object]:
        """The event as a JSON-ready dict (one line of the rig's modbus.jsonl), without
        the fields that do not apply to its kind."""
        record = dataclasses.asdict(self)
        for key in ("values", "written"):
            if record[key] is not None:
                record[key] = list(record[key])
        return {k: v for k, v in record.items() if v is not None and v != ""}


@dataclass(frozen=True, slots=True, kw_only=True)
class _Request:
    """A decoded, validated request PDU. ``address``/``count``/``values`` are the read
    or write span (the write span for FC 23, whose read span is ``read_*``)."""

    fc: int
    address: int
    count: int
    values: tuple[int, ...] = ()
    read_address: int = 0
    read_count: int = 0


def parse_request(pdu: bytes) -> _Request:
    """Decode and validate one request PDU (function code + data).

    Raises Bl20ModbusError: 01 for a function code the BL20 does not support, 03 for a
    count outside the function's limits, a byte count that disagrees with the count or a
    PDU of the wrong length, 02 for an address range past 0xFFFF (Modbus Application
    Protocol 1.1b3, section 6: the order of these checks is the spec's).
    """
    fc = pdu[0]
    data = pdu[1:]
    if fc not in SUPPORTED_FUNCTION_CODES:
        raise Bl20ModbusError(ExcCode.ILLEGAL_FUNCTION, f"function code {fc} not supported")

    def need(length: int) -> None:
        if len(data) != length:
            raise Bl20ModbusError(
                ExcCode.ILLEGAL_DATA_VALUE, f"FC {fc}: {len(data)} data bytes, expected {length}"
            )

    def span(address: int, count: int, limit: int) -> None:
        if not 1 <= count <= limit:
            raise Bl20ModbusError(
                ExcCode.ILLEGAL_DATA_VALUE, f"FC {fc}: count {count} not in 1..{limit}"
            )
        if address + count > 0x10000:
            raise Bl20ModbusError(ExcCode.ILLEGAL_DATA_ADDRESS, f"FC {fc}: range past 0xFFFF")

    if fc in (1, 2, 3, 4):
        need(4)
        address, count = struct.unpack_from(">HH", data)
        span(address, count, 2000 if fc in (1, 2) else 125)
        return _Request(fc=fc, address=address, count=count)
    if fc in (5, 6):
        need(4)
        address, value = struct.unpack_from(">HH", data)
        if fc == 5 and value not in (0x0000, 0xFF00):
            raise Bl20ModbusError(ExcCode.ILLEGAL_DATA_VALUE, f"FC 5: value 0x{value:04X}")
        return _Request(fc=fc, address=address, count=1, values=(value,))
    if fc in (15, 16):
        if len(data) < 5:
            need(5)
        address, count, byte_count = struct.unpack_from(">HHB", data)
        span(address, count, 1968 if fc == 15 else 123)
        expected = (count + 7) // 8 if fc == 15 else 2 * count
        if byte_count != expected:
            raise Bl20ModbusError(
                ExcCode.ILLEGAL_DATA_VALUE, f"FC {fc}: byte count {byte_count}, expected {expected}"
            )
        need(5 + byte_count)
        if fc == 15:
            bits = tuple(int(data[5 + i // 8] >> (i % 8) & 1) for i in range(count))
            return _Request(fc=fc, address=address, count=count, values=bits)
        words = struct.unpack_from(f">{count}H", data, 5)
        return _Request(fc=fc, address=address, count=count, values=tuple(words))
    # fc == 23
    if len(data) < 9:
        need(9)
    read_address, read_count, write_address, write_count, byte_count = struct.unpack_from(
        ">HHHHB", data
    )
    span(read_address, read_count, 125)
    span(write_address, write_count, 121)
    if byte_count != 2 * write_count:
        raise Bl20ModbusError(
            ExcCode.ILLEGAL_DATA_VALUE,
            f"FC 23: byte count {byte_count}, expected {2 * write_count}",
        )
    need(9 + byte_count)
    words = struct.unpack_from(f">{write_count}H", data, 9)
    return _Request(
        fc=fc,
        address=write_address,
        count=write_count,
        values=tuple(words),
        read_address=read_address,
        read_count=read_count,
    )


@dataclass
class ConnectionTraffic:
    """Bytes read from and written to one client connection, and whether it is closed
    (virtual time's ledger, docs/virtual-time.md)."""

    received_bytes: int = 0
    sent_bytes: int = 0
    closed: bool = False


class Bl20ModbusServer:
    """A BL20-PG-EN station served over Modbus TCP on ``host``:``port`` (0 = a free port).

    ``clock``: the rig's monotonic clock (``clock.now_s()``, s). ``before_request(now_s)``:
    called before each request is answered. ``recorder(event)``: called with every
    :class:`ModbusEvent`.
    ``faults``: the run-time protocol faults (a fresh :class:`ProtocolFaults` if None).
    ``response_time_s``: how long after reading a request the answer is sent (0: at
    once; virtual time models the station's response time with it).
    :attr:`traffic` counts the bytes of every client connection, keyed ``host:port``.
    Use ``async with`` or :meth:`start` / :meth:`stop`; everything runs in the caller's
    event loop.
    """

    def __init__(
        self,
        *,
        gateway: Bl20Gateway,
        clock: Clock,
        host: str = "127.0.0.1",
        port: int = 0,
        before_request: Callable[[float], None] | None = None,
        recorder: Callable[[ModbusEvent], None] | None = None,
        faults: ProtocolFaults | None = None,
        response_time_s: float = 0.0,
    ) -> None:
        if response_time_s < 0.0:
            raise ModbusServerError(f"response time must be >= 0 s, got {response_time_s}")
        self.response_time_s = response_time_s
        self.traffic: dict[str, ConnectionTraffic] = {}
        self.gateway = gateway
        self.clock = clock
        self.host = host
        self._requested_port = port
        self.before_request = before_request
        self.recorder = recorder
        self.faults = faults if faults is not None else ProtocolFaults()
        self.faults.bind(
            reset_connections=self.reset_connections,
            go_offline=self.go_offline,
            freeze_inputs=lambda frozen: self.gateway.freeze_inputs(frozen=frozen),
            foreign_writer=self.start_foreign_writer,
        )
        self._foreign: set[asyncio.Task[None]] = set()
        # the client names (``host:port``) of the foreign masters this server started
        self.foreign_clients: set[str] = set()
        self._listener: _Bl20Listener | None = None
        self._connections: dict[int, Bl20FramingSeam] = {}
        self._ids = itertools.count(1)
        self._offline_until_s: float | None = None
        self._offline_timer: asyncio.TimerHandle | None = None
        self._closing: set[asyncio.Future[None]] = set()
        self.port = 0

    async def __aenter__(self) -> Bl20ModbusServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def start(self) -> None:
        """Bind and listen. Sets :attr:`port` to the bound port. Raises ModbusServerError."""
        if self._listener is not None:
            raise ModbusServerError("server already started")
        listener = _Bl20Listener(owner=self, address=(self.host, self._requested_port))
        try:
            await listener.serve_forever(background=True)
        except RuntimeError as exc:  # pymodbus' way of saying the bind failed
            raise ModbusServerError(f"cannot listen on {self.host}:{self._requested_port}") from exc
        server = listener.transport
        sockets = getattr(server, "sockets", None)
        if not sockets:
            listener.close()
            raise ModbusServerError(f"cannot listen on {self.host}:{self._requested_port}")
        self._listener = listener
        self.port = int(sockets[0].getsockname()[1])

    async def stop(self) -> None:
        """Close every connection and the listener; returns when their sockets are closed."""
        if self._offline_timer is not None:
            self._offline_timer.cancel()
            self._offline_timer = None
        foreign, self._foreign = self._foreign, set()
        for task in foreign:
            task.cancel()
        if foreign:
            await asyncio.wait(foreign, timeout=5.0)
        for conn in list(self._connections.values()):
            conn.drop(reason="server stopped", abort=False)
        listener, self._listener = self._listener, None
        if listener is not None:
            server = listener.transport
            if not listener.serving.done():
                listener.serving.set_result(True)
            listener.close()
            if isinstance(server, asyncio.AbstractServer):
                await server.wait_closed()
        if self._closing:
            await asyncio.wait(set(self._closing), timeout=5.0)
        # Let the transports run their connection_lost callbacks (they close the fds).
        for _ in range(3):
            await asyncio.sleep(0)

    @property
    def connection_count(self) -> int:
        """Connections open now (refused ones never count)."""
        return len(self._connections)

    @property
    def offline(self) -> bool:
        """True while a go-offline fault is in force."""
        return self._offline_until_s is not None

    def reset_connections(self) -> None:
        """Reset (TCP RST) every open connection now."""
        for conn in list(self._connections.values()):
            conn.drop(reason="reset by fault", abort=True, kind="reset")

    def go_offline(self, duration_s: float) -> None:
        """Reboot the gateway: reset connections, refuse new ones for ``duration_s``."""
        now_s = self.clock.now_s()
        self.gateway.reboot(at_s=now_s)
        self.reset_connections()
        self._offline_until_s = now_s + duration_s
        if self._offline_timer is not None:
            self._offline_timer.cancel()
        self._offline_timer = asyncio.get_running_loop().call_later(duration_s, self._back_online)

    def start_foreign_writer(self, writer: ForeignWriter) -> Callable[[], None]:
        """Another master connects to this station over TCP (the server's own address;
        127.0.0.1 when it listens on every address) and writes as ``writer`` says, in this
        event loop; returns what stops it (its connection is closed)."""
        task = asyncio.get_running_loop().create_task(self._foreign_master(writer))
        self._foreign.add(task)
        task.add_done_callback(self._foreign.discard)

        def stop() -> None:
            task.cancel()

        return stop

    async def _foreign_master(self, spec: ForeignWriter) -> None:
        host = "127.0.0.1" if self.host in ("", "0.0.0.0", "::") else self.host
        try:
            reader, writer = await asyncio.open_connection(host, self.port)
        except OSError:
            return  # refused (offline, connection limit): it could not get in
        local = writer.get_extra_info("sockname")
        if isinstance(local, tuple):
            self.foreign_clients.add(f"{local[0]}:{local[1]}")
        tid = 0

        async def request(pdu: bytes) -> None:
            nonlocal tid
            tid = (tid + 1) & 0xFFFF
            writer.write(struct.pack(">HHHB", tid, 0, len(pdu) + 1, 1) + pdu)
            await writer.drain()
            _tid, _pid, length, _unit = struct.unpack(">HHHB", await reader.readexactly(7))
            await reader.readexactly(length - 1)  # taken or refused: the station decides

        try:
            await request(struct.pack(">BHH", 6, 0x1130, spec.connection_mode))
            while True:
                if spec.output_word is None:
                    await request(struct.pack(">BHH", 3, 0x1130, 1))
                else:
                    await request(struct.pack(">BHH", 6, spec.output_register, spec.output_word))
                await asyncio.sleep(spec.rewrite_s)
        except (OSError, asyncio.IncompleteReadError):
            pass  # the station closed it (reset, reboot, timeout)
        finally:
            writer.close()

    def _back_online(self) -> None:
        self._offline_until_s = None
        self._offline_timer = None

    def record(self, event: ModbusEvent) -> None:
        """Hand an event to the recorder, if any."""
        if self.recorder is not None:
            self.recorder(event)

    # -- called by the seam
    def _admit(self, conn: Bl20FramingSeam) -> bool:
        if (
            self._offline_until_s is not None
            or len(self._connections) >= self.gateway.max_connections
        ):
            return False
        self._connections[conn.connection_id] = conn
        self.gateway.connect(connection_id=conn.connection_id)
        return True

    def _forget(self, conn: Bl20FramingSeam) -> None:
        if self._connections.pop(conn.connection_id, None) is not None:
            self.gateway.disconnect(connection_id=conn.connection_id)


class _Bl20Listener(ModbusTcpServer):
    """pymodbus' TCP listener, handing every accepted socket to :class:`Bl20FramingSeam`
    instead of pymodbus' ``ServerRequestHandler``."""

    def __init__(self, *, owner: Bl20ModbusServer, address: tuple[str, int]) -> None:
        # pymodbus insists on a datastore; the gateway model is the real one, this
        # one-register device is never consulted.
        placeholder = SimDevice(0, simdata=[SimData(0, values=0, datatype=DataType.REGISTERS)])
        super().__init__(placeholder, address=address)
        self.owner = owner

    def callback_new_connection(self) -> ModbusProtocol:
        """Called by pymodbus for every accepted socket."""
        return Bl20FramingSeam(owner=self.owner)


class Bl20FramingSeam(ModbusProtocol):
    """THE seam: one accepted connection, framed and answered the way a BL20 does.

    Bare pymodbus 3.16 (its ``ServerRequestHandler`` on ``ModbusProtocol`` with
    ``FramerSocket``) misbehaves here, and this class replaces exactly that layer:

    - several requests in one TCP segment got one answer: the handler keeps only the last
      decoded PDU, and ``ModbusProtocol.send`` clears the receive buffer. Here every
      complete ADU in the buffer is answered, in order.
    - a malformed MBAP header (protocol id != 0, length 0/1 or > 254) left the connection
      silently stuck: the framer returns "need more data" for ever. Here the connection
      is closed (recorded as ``framing_error``); other connections are untouched.
    - an unknown function code was answered with function byte 0x80 (the decoder fails,
      the handler answers fc 0): here fc | 0x80 with exception 01.
    - an illegal count was answered with exception 01 (the decoder raises ValueError and
      the handler calls every decode failure ILLEGAL_FUNCTION): here exception 03.
    - addresses outside the BL20 map answer exception 02 (the gateway model decides).
    - ``ModbusProtocol`` silently discards its buffer when more than 264 bytes are
      pending; here the buffer holds any number of pipelined frames.

    pymodbus 3.16.3 answers the first, third and fourth of these right (the pipelined,
    unknown-function and illegal-count cases of tests/gateway/test_framing_seam.py); the
    seam stays, for the malformed header, the buffer limit and everything below.

    It also enforces the connection limit (8 [V]), the connection timeout (0x1131), the
    unit-id filter and the protocol faults, and records every event.
    """

    def __init__(self, *, owner: Bl20ModbusServer) -> None:
        params = CommParams(
            comm_name="bl20-connection",
            comm_type=CommType.TCP,
            reconnect_delay=0.0,
            reconnect_delay_max=0.0,
            timeout_connect=0.0,
        )
        # pymodbus prepares a listen call (0.0.0.0:502 when no address is given) for every
        # protocol object; a connection never makes it.
        super().__init__(params, True)
        self.owner = owner
        self.connection_id = next(owner._ids)
        self.client = "?"
        self._buffer = bytearray()
        self._admitted = False
        self._dropped = False
        self._queue: collections.deque[tuple[float, bytes, ModbusEvent]] = collections.deque()
        self._drain_task: asyncio.Task[None] | None = None
        self._idle_timer: asyncio.TimerHandle | None = None
        self._framer = FramerSocket(DecodePDU(True))
        self.traffic = ConnectionTraffic()  # replaced by the owner's at connect
        self._lost: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        owner._closing.add(self._lost)
        self._lost.add_done_callback(owner._closing.discard)

    # -- asyncio / pymodbus callbacks
    def callback_new_connection(self) -> ModbusProtocol:
        """Only listeners accept connections; a connection never does."""
        raise ModbusServerError("a connection does not accept connections")

    def callback_connected(self) -> None:
        """A socket was accepted: admit it or refuse it (reset) at once."""
        peer = self.transport.get_extra_info("peername")
        self.client = f"{peer[0]}:{peer[1]}" if peer else "?"
        # keyed by the client's address: a later connection from the same port counts
        # from zero again, as the client's own counts do (docs/virtual-time.md)
        self.traffic = self.owner.traffic[self.client] = ConnectionTraffic()
        now_s = self.owner.clock.now_s()
        if not self.owner._admit(self):
            self.owner.record(
                ModbusEvent(
                    at_s=now_s,
                    kind="refused",
                    client=self.client,
                    detail="offline" if self.owner.offline else "connection limit",
                )
            )
            self._dropped = True
            self.traffic.closed = True
            self._abort_transport()
            return
        self._admitted = True
        self.owner.record(ModbusEvent(at_s=now_s, kind="connect", client=self.client))
        self._arm_idle_timer()

    def callback_disconnected(self, exc: Exception | None) -> None:
        """The peer closed or the transport failed."""
        self._teardown(reason=str(exc) if exc else "peer closed")

    def callback_data(self, data: bytes, addr: tuple[str, int] | None = None) -> int:
        """Not used: :meth:`data_received` is overridden (see the class docstring)."""
        _ = data, addr
        return 0

    def connection_lost(self, exc: Exception | None) -> None:
        """asyncio: the socket is closed."""
        super().connection_lost(exc)
        self._teardown(reason=str(exc) if exc else "closed")
        if not self._lost.done():
            self._lost.set_result(None)

    def data_received(self, data: bytes) -> None:
        """asyncio: bytes arrived. Frame every complete ADU and answer it, in order."""
        self.traffic.received_bytes += len(data)
        if self._dropped:
            return
        buffer = self._buffer
        buffer += data
        while len(buffer) >= MBAP_HEADER_BYTES and not self._dropped:
            transaction_id, protocol_id, length = struct.unpack_from(">HHH", buffer)
            if protocol_id != 0 or not 2 <= length <= MAX_MBAP_LENGTH:
                self.owner.record(
                    ModbusEvent(
                        at_s=self.owner.clock.now_s(),
                        kind="framing_error",
                        client=self.client,
                        transaction_id=transaction_id,
                        detail=f"protocol id {protocol_id}, length {length}",
                    )
                )
                self.drop(reason="broken framing", abort=False, kind=None)
                return
            end = 6 + length
            if len(buffer) < end:
                break
            unit_id = buffer[6]
            pdu = bytes(buffer[MBAP_HEADER_BYTES:end])
            del buffer[:end]
            self._answer(transaction_id=transaction_id, unit_id=unit_id, pdu=pdu)

    # -- answering
    def _answer(self, *, transaction_id: int, unit_id: int, pdu: bytes) -> None:
        owner = self.owner
        now_s = owner.clock.now_s()
        if owner.before_request is not None:
            owner.before_request(now_s)
        gateway = owner.gateway
        gateway.begin_request(now_s=now_s)
        fc = pdu[0]
        state = owner.faults.state
        allowed = gateway.station.gateway.unit_ids
        request: _Request | None = None
        values: tuple[int, ...] | None = None
        exception_code: int | None = None
        response: ModbusPDU
        try:
            if allowed is not None and unit_id not in allowed:
                raise Bl20ModbusError(ExcCode.GATEWAY_TARGET_FAILED, f"unit id {unit_id}")
            if state.exception_code is not None:
                exception_code = state.exception_code
                response = ExceptionResponse(fc & 0x7F, exception_code)
            else:
                request = parse_request(pdu)
                response, values = self._execute(request)
        except Bl20ModbusError as exc:
            exception_code = int(exc.code)
            response = ExceptionResponse(fc & 0x7F, exception_code)
        response.transaction_id = transaction_id
        response.dev_id = unit_id
        frame = self._framer.buildFrame(response)
        self._arm_idle_timer()  # after the request: it may have written 0x1131
        dropped = owner.faults.should_drop()
        event = ModbusEvent(
            at_s=now_s,
            kind="request",
            client=self.client,
            transaction_id=transaction_id,
            unit_id=unit_id,
            function_code=fc,
            address=None
            if request is None
            else (request.read_address if fc == 23 else request.address),
            count=None if request is None else (request.read_count if fc == 23 else request.count),
            values=values,
            response="dropped" if dropped else ("exception" if exception_code else "ok"),
            exception_code=exception_code,
            write_address=request.address if request is not None and fc == 23 else None,
            written=request.values if request is not None and fc == 23 else None,
        )
        if dropped:
            owner.record(event)
            return
        # recorded when the answer goes out: its record's answer instant is then true,
        # under a delay fault or a modelled response time too
        delay_s = state.delay_s + owner.response_time_s
        if delay_s > 0.0 or self._queue:
            loop = asyncio.get_running_loop()
            self._queue.append((loop.time() + delay_s, frame, event))
            if self._drain_task is None:
                self._drain_task = loop.create_task(self._drain())
        else:
            self._write(frame)
            owner.record(event)

    def _execute(self, request: _Request) -> tuple[ModbusPDU, tuple[int, ...]]:
        gateway = self.owner.gateway
        fc = request.fc
        cid = self.connection_id
        if fc in (3, 4):
            words = gateway.read_registers(address=request.address, count=request.count)
            cls = ReadHoldingRegistersResponse if fc == 3 else ReadInputRegistersResponse
            return cls(registers=words), tuple(words)
        if fc in (1, 2):
            if fc == 1:
                bits = gateway.read_coils(address=request.address, count=request.count)
                return ReadCoilsResponse(bits=bits), tuple(int(b) for b in bits)
            bits = gateway.read_discrete_inputs(address=request.address, count=request.count)
            return ReadDiscreteInputsResponse(bits=bits), tuple(int(b) for b in bits)
        if fc == 5:
            on = request.values[0] == 0xFF00
            gateway.write_coils(address=request.address, values=[on], connection_id=cid)
            return WriteSingleCoilResponse(address=request.address, bits=[on]), (int(on),)
        if fc == 6:
            gateway.write_registers(
                address=request.address, values=request.values, connection_id=cid
            )
            return (
                WriteSingleRegisterResponse(
                    address=request.address, registers=list(request.values)
                ),
                tuple(request.values),
            )
        if fc == 15:
            gateway.write_coils(
                address=request.address, values=[bool(v) for v in request.values], connection_id=cid
            )
            return WriteMultipleCoilsResponse(address=request.address, count=request.count), tuple(
                request.values
            )
        if fc == 16:
            gateway.write_registers(
                address=request.address, values=request.values, connection_id=cid
            )
            return WriteMultipleRegistersResponse(
                address=request.address, count=request.count
            ), tuple(request.values)
        # fc == 23: write first, then read (Modbus Application Protocol 6.17)
        gateway.write_registers(address=request.address, values=request.values, connection_id=cid)
        words = gateway.read_registers(address=request.read_address, count=request.read_count)
        return ReadWriteMultipleRegistersResponse(registers=words), tuple(words)

    async def _drain(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            while self._queue:
                send_at, frame, event = self._queue[0]
                wait_s = send_at - loop.time()
                if wait_s > 0.0:
                    await asyncio.sleep(wait_s)
                self._queue.popleft()
                if self._dropped or self.transport is None:
                    self.owner.record(dataclasses.replace(event, response="dropped"))
                    return
                self._write(frame)
                self.owner.record(event)
        finally:
            self._drain_task = None

    # -- closing
    def _arm_idle_timer(self) -> None:
        if self._idle_timer is not None:
            self._idle_timer.cancel()
            self._idle_timer = None
        timeout_s = self.owner.gateway.connection_timeout_s
        if timeout_s > 0 and not self._dropped:
            self._idle_timer = asyncio.get_running_loop().call_later(
                timeout_s, lambda: self.drop(reason="connection timeout 0x1131", abort=False)
            )

    def _write(self, frame: bytes) -> None:
        self._tcp().write(frame)
        self.traffic.sent_bytes += len(frame)

    def _tcp(self) -> asyncio.Transport:
        return cast(asyncio.Transport, self.transport)

    def _abort_transport(self) -> None:
        if self.transport is not None:
            self._tcp().abort()

    def drop(self, *, reason: str, abort: bool, kind: str | None = "disconnect") -> None:
        """Close this connection (FIN, or RST if ``abort``) and forget it."""
        if self._dropped:
            return
        self._dropped = True
        if abort:
            self._abort_transport()
        self.close()
        self._teardown(reason=reason, kind=kind)

    def _teardown(self, *, reason: str, kind: str | None = "disconnect") -> None:
        self._dropped = True
        self.traffic.closed = True
        if self._idle_timer is not None:
            self._idle_timer.cancel()
            self._idle_timer = None
        if self._drain_task is not None:
            self._drain_task.cancel()
            self._drain_task = None
        for _, _, event in self._queue:  # asked, never answered: recorded as such
            self.owner.record(dataclasses.replace(event, response="dropped"))
        self._queue.clear()
        if self._admitted:
            self._admitted = False
            self.owner._forget(self)
            if kind is not None:
                self.owner.record(
                    ModbusEvent(
                        at_s=self.owner.clock.now_s(), kind=kind, client=self.client, detail=reason
                    )
                )
