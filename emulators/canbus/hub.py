"""The emulated CAN bus: an asyncio TCP hub on loopback speaking the socketcand protocol.

Any python-can program joins by configuration alone, with python-can's stock
``socketcand`` interface (``interface="socketcand", host="127.0.0.1", port=N,
channel="can0"``). The hub implements the part of the socketcand protocol that client
uses (socketcand's doc/protocol.md; python-can 4.6 ``can/interfaces/socketcand``):

    hub    -> client   < hi >
    client -> hub      < open can0 >            hub -> client   < ok >
    client -> hub      < rawmode >              hub -> client   < ok >
    client -> hub      < send 601 8 40 0 10 0 0 0 0 0 >    (id hex, dlc hex, bytes hex)
    hub    -> client   < frame 581 12.345678 4B001000A0860100 >   (id, s.us, data)
    hub    -> client   < error 00000040 12.345678 >        (bus-off began)
    client -> hub      < echo >                 hub -> client   < echo >

Every frame goes to every other client in raw mode, in the order the hub received it
(unless a delay fault holds it), stamped with the hub's clock; the sender does not get
its own frame back (a bus that echoes confuses canopen's BaseNode402, docs/hardware.md).
Classic CAN only (DLC 0..8); remote and FD frames are not part of the python-can
client's vocabulary. A malformed or unknown command, or a client that vanishes
mid-command, is logged and that client is disconnected; the others are served on. A
client that does not complete the handshake (raw mode) within
``HubConfig.handshake_timeout_s`` is disconnected too; the hub keeps the latest
``HubConfig.max_error_records`` error messages.

Frames pass :class:`emulators.canbus.bus_faults.BusFaults` and are handed to every tap
(e.g. :class:`emulators.canbus.asc_recorder.CanRecorder`) when they go onto the bus.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import heapq
import itertools
import logging
import math
import re
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from urllib.parse import urlsplit

import can
from can.interfaces.socketcand.socketcand import convert_ascii_message_to_can_message

from common.clock import Clock
from common.errors import RigError
from emulators.canbus.bus_faults import BusFaults

log = logging.getLogger(__name__)

DEFAULT_CHANNEL = "can0"
CAN_ERR_BUSOFF = 0x00000040  # linux/can/error.h: bus off, in the error frame's id


class CanHubError(RigError):
    """The hub could not start, or a bus URL is malformed."""


class SocketcandProtocolError(RigError):
    """A client broke the socketcand protocol; the hub disconnects that client."""


@dataclass(frozen=True)
class CanFrame:
    """One classic CAN frame on the emulated bus.

    ``received_at_s`` is when the hub read it, ``delivered_at_s`` when it went onto the
    bus (later only under a delay fault); both s on the hub's clock. ``sender`` names the
    client connection (``host:port``).
    """

    can_id: int
    data: bytes
    is_extended_id: bool
    received_at_s: float
    delivered_at_s: float
    sender: str
    is_error_frame: bool = False

    def delivered_at(self, now_s: float) -> CanFrame:
        """The same frame, gone onto the bus at ``now_s`` (after a delay fault held it, or
        the modelled wire). Spelled out rather than ``dataclasses.replace``: it runs once
        per frame on a modelled wire."""
        return CanFrame(
            can_id=self.can_id,
            data=self.data,
            is_extended_id=self.is_extended_id,
            received_at_s=self.received_at_s,
            delivered_at_s=now_s,
            sender=self.sender,
            is_error_frame=self.is_error_frame,
        )


FrameTap = Callable[[CanFrame], None]


@dataclass(frozen=True)
class HubConfig:
    """How the hub listens and how strict it is.

    ``port`` 0 picks a free port. ``join_settle_s``: see :class:`_Client` (python-can
    workaround). ``max_command_chars``: a command longer than this without its closing
    ``>`` is malformed. ``max_backlog_bytes``: a client that falls this far behind in
    reading is disconnected rather than stalling the bus. ``send_buffer_bytes``: the
    kernel send buffer per client (SO_SNDBUF; fixed so that the backlog limit means the
    same on every machine; 256 kB is over a second of a busy bus).
    ``handshake_timeout_s``: a client that has not reached raw mode (``< open >``,
    ``< rawmode >``) this long after connecting is disconnected, so that silent or
    half-open connections do not pile up. ``max_error_records``: how many protocol-error
    messages :attr:`HubStats.protocol_errors` keeps (the latest; the count of every
    disconnection stays in ``clients_disconnected_for_errors``).
    """

    host: str = "127.0.0.1"
    port: int = 0
    channel: str = DEFAULT_CHANNEL
    join_settle_s: float = 0.05
    max_command_chars: int = 128
    max_backlog_bytes: int = 4 * 1024 * 1024
    send_buffer_bytes: int = 256 * 1024
    handshake_timeout_s: float = 5.0
    max_error_records: int = 100


@dataclass
class HubStats:
    """Counters for the run report."""

    frames_received: int = 0
    frames_delivered: int = 0
    frames_dropped: int = 0
    clients_connected: int = 0
    clients_disconnected_for_errors: int = 0
    protocol_errors: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class BusUrl:
    """A bus address ``socketcand://HOST:PORT/CHANNEL`` (channel defaults to can0)."""

    host: str
    port: int
    channel: str = DEFAULT_CHANNEL

    def __str__(self) -> str:
        return f"socketcand://{self.host}:{self.port}/{self.channel}"

    def open_bus(self, *, tcp_tune: bool = True) -> can.BusABC:
        """Join the bus with python-can's stock socketcand interface (blocking handshake).

        ``tcp_tune`` is the interface's own option (TCP_NODELAY and quick ACKs); without it
        a client's small frames can wait for delayed ACKs.

        Raises:
            can.CanError: the handshake failed; OSError / TimeoutError: no hub there.
        """
        bus: can.BusABC = can.Bus(
            interface="socketcand",
            host=self.host,
            port=self.port,
            channel=self.channel,
            tcp_tune=tcp_tune,
        )
        return bus


def parse_bus_url(url: str) -> BusUrl:
    """Parse ``socketcand://HOST:PORT[/CHANNEL]``.

    Raises:
        CanHubError: another scheme, no host or port, or a port outside 1..65535.
    """
    parts = urlsplit(url)
    if parts.scheme != "socketcand":
        raise CanHubError(f"bus URL {url!r}: scheme must be socketcand://")
    try:
        port = parts.port
    except ValueError as exc:
        raise CanHubError(f"bus URL {url!r}: {exc}") from None
    if not parts.hostname or port is None or not 1 <= port <= 65535:
        raise CanHubError(f"bus URL {url!r}: expected socketcand://HOST:PORT/CHANNEL")
    channel = parts.path.strip("/") or DEFAULT_CHANNEL
    return BusUrl(host=parts.hostname, port=port, channel=channel)


_HEX = re.compile(r"[0-9A-Fa-f]{1,8}\Z")


def parse_send(arguments: list[str]) -> tuple[int, bool, bytes]:
    """Parse the arguments of ``< send ID DLC B0 .. Bn >`` into (id, extended, data).

    An id of up to 3 hex digits is a standard 11-bit id, 8 digits an extended 29-bit id
    (how python-can's client writes them).

    Raises:
        SocketcandProtocolError: any field missing, not hex, or out of range.
    """
    if len(arguments) < 2:
        raise SocketcandProtocolError("send needs an id and a dlc")
    id_text, dlc_text, *byte_texts = arguments
    if not _HEX.match(id_text) or len(id_text) not in (1, 2, 3, 8):
        raise SocketcandProtocolError(f"send: bad CAN id {id_text!r}")
    can_id = int(id_text, 16)
    extended = len(id_text) == 8
    if can_id > (0x1FFFFFFF if extended else 0x7FF):
        raise SocketcandProtocolError(f"send: CAN id {id_text!r} out of range")
    if not _HEX.match(dlc_text) or int(dlc_text, 16) > 8:
        raise SocketcandProtocolError(f"send: bad dlc {dlc_text!r} (classic CAN: 0..8)")
    dlc = int(dlc_text, 16)
    if len(byte_texts) != dlc:
        raise SocketcandProtocolError(f"send: dlc {dlc} but {len(byte_texts)} data bytes")
    data = bytearray()
    for text in byte_texts:
        if not _HEX.match(text) or len(text) > 2:
            raise SocketcandProtocolError(f"send: bad data byte {text!r}")
        data.append(int(text, 16))
    return can_id, extended, bytes(data)


BASE_FRAME_OVERHEAD_BITS = 47
"""A CAN 2.0A data frame without its data: SOF 1, identifier 11, RTR 1, IDE 1, r0 1,
DLC 4, CRC 15, CRC delimiter 1, ACK slot and delimiter 2, end of frame 7, plus the
3-bit intermission before the next frame (bit stuffing not counted)."""
EXTENDED_FRAME_OVERHEAD_BITS = 67
"""The same for a CAN 2.0B frame: 18 more identifier bits, SRR and IDE in place of one."""


def frame_duration_s(*, dlc: int, extended: bool, bitrate: int) -> float:
    """How long one data frame of ``dlc`` bytes holds the bus at ``bitrate`` bit/s."""
    overhead = EXTENDED_FRAME_OVERHEAD_BITS if extended else BASE_FRAME_OVERHEAD_BITS
    return (overhead + 8 * dlc) / bitrate


def format_frame(*, can_id: int, extended: bool, data: bytes, at_s: float) -> bytes:
    """``< frame ID SEC.USEC DATA >`` as socketcand writes it.

    The data field is written even when empty (two spaces before ``>``): python-can's
    client splits on spaces and needs the third field to exist.
    """
    id_text = f"{can_id:08X}" if extended else f"{can_id:03X}"
    return f"< frame {id_text} {at_s:.6f} {data.hex().upper()} >".encode("ascii")


WIRE_EPSILON_S = 1e-12
"""A frame whose end lies this close after now is on the bus now (sums of floats)."""


class _Phase(Enum):
    AWAIT_OPEN = "await open"
    AWAIT_MODE = "await mode"
    RAW = "raw"


class _Client:
    """One connected socketcand client.

    python-can workaround (the one seam for it): the stock client's handshake reads the
    ``< ok >`` that answers ``< rawmode >`` with a single ``recv(256)`` and compares it to
    the exact string, so a frame that reaches its socket in the same read breaks the
    handshake with ``CanError: Expected '< ok >'``. The hub therefore holds frames for a
    client that has just entered raw mode for ``join_settle_s`` and then flushes them in
    order; nothing is lost, the first frames arrive late by at most that time.

    ``frames_received`` and ``frames_written`` count the frames read from and written to
    its socket (virtual time's ledger, docs/virtual-time.md).

    ``batched`` (virtual time, a watched client: :meth:`CanHub.batch_watched`): frames
    are gathered in ``batch`` with the instant they are on the bus and written in one go
    by :meth:`flush_batch`, those on the bus by then.
    """

    def __init__(self, *, name: str, writer: asyncio.StreamWriter) -> None:
        self.name = name
        self.writer = writer
        self.phase = _Phase.AWAIT_OPEN
        self.held: list[bytes] = []
        self.held_frames = 0
        self.joining = False
        self.watched = False  # counted for the time master (CanHub.watch)
        self.batched = False
        self.batch: collections.deque[tuple[float, bytes, bool]] = collections.deque()
        self.closed = False
        self.timed_out = False
        self.frames_received = 0
        self.frames_written = 0

    @property
    def gone(self) -> bool:
        """Closed by the hub, or its connection lost (the peer went away, which the read
        side has not seen yet).  Nothing more is written to it: asyncio counts each
        write to a lost connection and logs "socket.send() raised exception." from the
        fifth on (drive frames kept coming for a controller that had just stopped)."""
        return self.closed or self.writer.is_closing()

    def write(self, payload: bytes, *, frame: bool = True, at_s: float = -math.inf) -> None:
        """Write (or hold, or batch) one payload; ``frame``: it is a CAN frame (counted);
        ``at_s``: the instant it is on the bus (a batched client gets it from then)."""
        if self.gone:
            return
        if self.joining:
            self.held.append(payload)
            self.held_frames += frame
        elif self.batched:
            self.batch.append((at_s, payload, frame))
        else:
            self.writer.write(payload)
            self.frames_written += frame

    def flush_batch(self, *, up_to_s: float) -> None:
        """Write the batched payloads on the bus by ``up_to_s``, in order, in one write."""
        batch = self.batch
        if self.gone:
            batch.clear()
            return
        parts: list[bytes] = []
        frames = 0
        while batch and batch[0][0] <= up_to_s + WIRE_EPSILON_S:
            _, payload, frame = batch.popleft()
            parts.append(payload)
            frames += frame
        if parts:
            self.writer.write(b"".join(parts))
            self.frames_written += frames

    def release(self) -> None:
        """Write what is held, unless the client is still joining."""
        if self.joining or self.gone:
            return
        held, self.held = self.held, []
        if held:
            self.writer.write(b"".join(held))
            self.frames_written += self.held_frames
        self.held_frames = 0

    def joined(self) -> None:
        self.joining = False
        self.release()

    def backlog_bytes(self) -> int:
        return self.writer.transport.get_write_buffer_size()


class _LocalWriter:
    """The write side of an in-process client (:meth:`CanHub.attach_local`): what the
    hub writes is the socketcand byte stream a TCP client would read, parsed here by
    python-can's own socketcand parser and handed to the client's callback on the next
    loop iteration (as a notifier on the loop would), without a socket or a thread."""

    def __init__(self, on_message: Callable[[can.Message], None]) -> None:
        self.transport = self
        self._on_message = on_message
        self._loop = asyncio.get_running_loop()

    def write(self, payload: bytes) -> None:
        text = payload.decode("ascii")
        start = text.find("<")
        while start >= 0:
            end = text.find(">", start)
            message = _parse_socketcand(text[start : end + 1])
            if message is not None:
                self._loop.call_soon(self._on_message, message)
            start = text.find("<", end)

    def get_write_buffer_size(self) -> int:
        return 0

    def is_closing(self) -> bool:
        """Never lost: the client is closed by its flag."""
        return False

    def abort(self) -> None:
        """Nothing to tear down: the client is closed by its flag."""

    def close(self) -> None:
        """Nothing to tear down: the client is closed by its flag."""


class LocalBus(can.BusABC):
    """A python-can bus joined to a :class:`CanHub` in the same loop (no socket, no
    reader thread): :meth:`send` puts the frame on the hub at once, and frames for it
    reach the callback given to :meth:`CanHub.attach_local` in the loop thread. Virtual
    time uses it for the drives (docs/virtual-time.md): their frames then need no
    round trip through the kernel and a thread, and the master waits for none."""

    def __init__(self, hub: CanHub, client: _Client) -> None:
        super().__init__(channel=hub.config.channel)
        self._hub = hub
        self._client = client
        self.channel_info = f"in-process client {client.name} of the hub"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        del timeout
        if self._client.closed:
            raise can.CanOperationError(f"{self._client.name}: the hub is closed")
        self._hub.receive_local(self._client, msg)

    def send_data(self, can_id: int, data: bytes) -> None:
        """A data frame with an 11- or 29-bit id (by its value, as canopen chooses), put
        on the hub without making a ``can.Message`` (what :meth:`send` does with one)."""
        if self._client.closed:
            raise can.CanOperationError(f"{self._client.name}: the hub is closed")
        hub = self._hub
        hub._on_frame(
            self._client, can_id=can_id, extended=can_id > 0x7FF, data=data, now_s=hub.clock.now_s()
        )

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        del timeout
        return None, False  # frames come through the callback, not recv

    def shutdown(self) -> None:
        super().shutdown()
        self._hub.detach_local(self._client)


def _parse_socketcand(text: str) -> can.Message | None:
    """One ``< frame ... >`` or ``< error ... >`` as python-can's socketcand client
    parses it (the same function, so an in-process client gets what a TCP one gets)."""
    message: can.Message | None = convert_ascii_message_to_can_message(text)
    return message


class CanHub:
    """The bus. ``await start()``, then clients connect; ``await close()`` at the end.

    All methods must be called from the event loop the hub was started in.
    """

    def __init__(
        self, *, clock: Clock, config: HubConfig | None = None, faults: BusFaults | None = None
    ) -> None:
        self.config = config or HubConfig()
        self.clock = clock
        self.faults = faults or BusFaults()
        self.stats = HubStats()
        self._taps: list[FrameTap] = []
        self._clients: dict[str, _Client] = {}
        self._tasks: set[asyncio.Task[None]] = set()
        self._server: asyncio.Server | None = None
        self._delayed: list[tuple[float, int, CanFrame]] = []
        self._delay_timer: asyncio.TimerHandle | None = None
        self._sequence = itertools.count()
        self._port = 0
        self._watch: Callable[[str], bool] | None = None
        self._batch_watched = False
        self._known: dict[str, _Client] = {}  # every client ever connected (the ledger)
        self._wire_bitrate: int | None = None
        self._wire: collections.deque[CanFrame] = collections.deque()
        self._wire_timer: asyncio.TimerHandle | None = None
        self._bus_free_at_s = -math.inf

    async def start(self) -> None:
        """Listen on ``config.host:config.port``.

        Raises:
            CanHubError: the address cannot be bound.
        """
        try:
            self._server = await asyncio.start_server(
                self._serve, host=self.config.host, port=self.config.port
            )
        except OSError as exc:
            raise CanHubError(
                f"cannot listen on {self.config.host}:{self.config.port}: {exc}"
            ) from exc
        self._port = self._server.sockets[0].getsockname()[1]
        log.info("CAN hub listening on %s", self.url)

    @property
    def port(self) -> int:
        """The TCP port the hub listens on (after :meth:`start`)."""
        return self._port

    @property
    def url(self) -> BusUrl:
        """The hub's bus URL."""
        return BusUrl(host=self.config.host, port=self._port, channel=self.config.channel)

    @property
    def client_names(self) -> list[str]:
        """Names (``host:port``) of the clients connected now."""
        return list(self._clients)

    def attach_local(self, *, name: str, on_message: Callable[[can.Message], None]) -> LocalBus:
        """Join a client in this process and loop (:class:`LocalBus`): in raw mode at
        once (its first frames held for ``join_settle_s``), never watched or batched;
        ``on_message(msg)`` gets every frame for it on the loop iteration after the hub
        writes it. Call from the hub's loop."""
        if name in self._clients:
            raise CanHubError(f"a client named {name!r} is connected already")
        client = _Client(name=name, writer=_LocalWriter(on_message))  # type: ignore[arg-type]
        client.phase = _Phase.RAW
        # held for join_settle_s like a TCP client that has just entered raw mode: an
        # in-process client needs no such pause, but with it a run's instants are those
        # of the same run with the drives on a socket (results equal to the last bit)
        client.joining = True
        asyncio.get_running_loop().call_later(self.config.join_settle_s, client.joined)
        self._clients[name] = client
        self._known[name] = client
        self.stats.clients_connected += 1
        return LocalBus(self, client)

    def receive_local(self, client: _Client, msg: can.Message) -> None:
        """A frame sent by an in-process client: onto the bus as if read from a socket."""
        if client.closed:
            return
        self._on_frame(
            client,
            can_id=msg.arbitration_id,
            extended=msg.is_extended_id,
            data=bytes(msg.data),
            now_s=self.clock.now_s(),
        )

    def detach_local(self, client: _Client) -> None:
        client.closed = True
        self._clients.pop(client.name, None)

    def model_wire(self, *, bitrate: int) -> None:
        """Put every frame on the bus for its duration at ``bitrate`` (virtual time):
        frames queue behind each other and reach the other clients when their last bit
        is on the wire (:func:`frame_duration_s`)."""
        if bitrate <= 0:
            raise CanHubError(f"bit rate must be > 0 bit/s, got {bitrate}")
        self._wire_bitrate = bitrate

    def watch(self, predicate: Callable[[str], bool]) -> None:
        """Count the frames of every client that enters raw mode from now on and for
        which ``predicate(name)`` is true (:meth:`watched_frames_written`,
        :meth:`frames_received_from_watched`; virtual time's ledger)."""
        self._watch = predicate

    def batch_watched(self) -> None:
        """Batch the frames for every watched client that enters raw mode from now on
        (virtual time, with :meth:`model_wire`): each is gathered with the instant its
        last bit is on the bus and written at the first :meth:`flush_watched` at or
        after that instant, many in one write. The controller's clock hands on no frame
        before its next grant, before which the master flushes, and each frame carries
        its instant, so when its bytes are written in between changes nothing it sees.

        A frame whose only receivers are such clients (a drive's TPDO: the controller
        alone listens) does not wait on the wire for its instant when no frame is ahead
        of it: it is handed to the taps and gathered as it goes onto the wire, stamped
        with its end (the loop need not wake at every frame's end)."""
        self._batch_watched = True

    def flush_watched(self) -> None:
        """Write what is batched for the watched clients and on the bus by now."""
        now_s = self.clock.now_s()
        for client in list(self._clients.values()):
            if client.batch:
                client.flush_batch(up_to_s=now_s)
                self._check_backlog(client)

    def watched_frames_written(self) -> int:
        """Frames written so far to watched clients (those gone included; frames still
        batched not counted)."""
        return sum(c.frames_written for c in self._known.values() if c.watched)

    def frames_received_from(self, name: str) -> int:
        """Frames read from the client ``name`` so far (0 if never seen)."""
        client = self._known.get(name)
        return client.frames_received if client is not None else 0

    def frames_written_to(self, name: str) -> int:
        """Frames written to the client ``name`` so far (0 if never seen)."""
        client = self._known.get(name)
        return client.frames_written if client is not None else 0

    def frames_received_from_watched(self) -> int:
        """Frames read so far from watched clients (those gone included)."""
        return sum(c.frames_received for c in self._known.values() if c.watched)

    def add_tap(self, tap: FrameTap) -> None:
        """Call ``tap(frame)`` for every frame as it goes onto the bus."""
        self._taps.append(tap)

    def bus_off(self, *, duration_s: float) -> None:
        """Start a bus-off of ``duration_s`` now and tell the clients with an error frame.

        Raises:
            emulators.canbus.bus_faults.CanFaultError: ``duration_s`` out of range.
        """
        now_s = self.clock.now_s()
        self.faults.bus_off(now_s=now_s, duration_s=duration_s)
        error = CanFrame(
            can_id=CAN_ERR_BUSOFF,
            data=b"",
            is_extended_id=True,
            received_at_s=now_s,
            delivered_at_s=now_s,
            sender="hub",
            is_error_frame=True,
        )
        payload = f"< error {CAN_ERR_BUSOFF:08X} {now_s:.6f} >".encode("ascii")
        for client in self._clients.values():
            if client.phase is _Phase.RAW:
                client.write(payload, at_s=now_s)  # python-can: an error frame
        self._tap(error)

    async def close(self) -> None:
        """Stop listening, disconnect every client and wait for their tasks to end."""
        if self._wire_timer is not None:
            self._wire_timer.cancel()
            self._wire_timer = None
        if self._delay_timer is not None:
            self._delay_timer.cancel()
            self._delay_timer = None
        if self._server is not None:
            self._server.close()
        for client in list(self._clients.values()):
            client.closed = True
            client.writer.transport.abort()
        # Closing the transports ends every client task by EOF; cancelling is the fallback.
        tasks = list(self._tasks)
        if tasks:
            _, pending = await asyncio.wait(tasks, timeout=2.0)
            for task in pending:
                task.cancel()
            await asyncio.gather(*pending, return_exceptions=True)
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None

    # --- per client --------------------------------------------------------------------

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None  # a stream handler always runs in a task
        self._tasks.add(task)
        peer = writer.get_extra_info("peername")
        name = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) else str(peer)
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.config.send_buffer_bytes)
        client = _Client(name=name, writer=writer)
        self._clients[name] = client
        self._known[name] = client
        self.stats.clients_connected += 1
        buffer = ""
        handshake = asyncio.get_running_loop().call_later(
            self.config.handshake_timeout_s, self._handshake_expired, client
        )
        try:
            writer.write(b"< hi >")
            while True:
                chunk = await reader.read(65536)
                if client.timed_out:
                    break
                if sock is not None and chunk:
                    # python-can's client leaves Nagle on (unless tcp_tune=True): its next
                    # small frame waits for our ACK, and Linux delays ACKs up to 40 ms.
                    # Quick-ACK mode (reset by the kernel, so set after every read) keeps
                    # such a client's frames flowing without a 40 ms tail.
                    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)
                if not chunk:
                    if buffer.strip():
                        raise SocketcandProtocolError(
                            f"connection closed in the middle of a command: {buffer[:40]!r}"
                        )
                    log.info("CAN hub: client %s left", name)
                    break
                try:
                    buffer += chunk.decode("ascii")
                except UnicodeDecodeError:
                    raise SocketcandProtocolError("non-ASCII bytes on the wire") from None
                buffer = self._handle_commands(client, buffer)
        except SocketcandProtocolError as exc:
            self._protocol_error(f"client {name}: {exc}")
        except (ConnectionError, asyncio.IncompleteReadError) as exc:
            if not client.timed_out:
                log.info("CAN hub: client %s vanished: %s", name, exc)
        except asyncio.CancelledError:
            # The handler is the top of its task; ending quietly keeps asyncio 3.11's
            # stream callback from logging the cancellation as an unhandled error.
            log.info("CAN hub: client %s cancelled at shutdown", name)
        finally:
            handshake.cancel()
            client.closed = True
            self._clients.pop(name, None)
            writer.close()
            with contextlib.suppress(ConnectionError, asyncio.CancelledError):
                await writer.wait_closed()
            self._tasks.discard(task)

    def _protocol_error(self, message: str) -> None:
        """Count a client disconnected for an error and keep its message (the latest
        ``config.max_error_records`` only: a client that keeps misbehaving cannot grow
        the list without bound)."""
        log.warning("CAN hub: disconnecting %s", message)
        self.stats.clients_disconnected_for_errors += 1
        errors = self.stats.protocol_errors
        errors.append(message)
        if len(errors) > self.config.max_error_records:
            del errors[: len(errors) - self.config.max_error_records]

    def _handshake_expired(self, client: _Client) -> None:
        if client.closed or client.phase is _Phase.RAW:
            return
        client.timed_out = True
        client.closed = True
        self._clients.pop(client.name, None)
        self._protocol_error(
            f"client {client.name}: no handshake within {self.config.handshake_timeout_s} s "
            f"(phase {client.phase.value!r})"
        )
        client.writer.transport.abort()

    def _handle_commands(self, client: _Client, buffer: str) -> str:
        """Run every complete ``< ... >`` command in ``buffer``; return the unread rest."""
        now_s: float | None = None
        while True:
            buffer = buffer.lstrip()
            if not buffer:
                return buffer
            if buffer[0] != "<":
                raise SocketcandProtocolError(f"data outside < >: {buffer[:40]!r}")
            end = buffer.find(">")
            if end < 0:
                if len(buffer) > self.config.max_command_chars:
                    raise SocketcandProtocolError(f"command too long: {buffer[:40]!r}")
                return buffer
            body = buffer[1:end]
            buffer = buffer[end + 1 :]
            if "<" in body:
                raise SocketcandProtocolError(f"unterminated command before '<': {body[:40]!r}")
            words = body.split()
            if not words:
                raise SocketcandProtocolError("empty command < >")
            verb, arguments = words[0], words[1:]
            if verb == "send" and client.phase is _Phase.RAW:
                can_id, extended, data = parse_send(arguments)
                if now_s is None:
                    now_s = self.clock.now_s()
                self._on_frame(client, can_id=can_id, extended=extended, data=data, now_s=now_s)
            elif verb == "open" and client.phase is _Phase.AWAIT_OPEN:
                if arguments != [self.config.channel]:
                    raise SocketcandProtocolError(
                        f"open {' '.join(arguments)!r}: this hub serves channel "
                        f"{self.config.channel!r} only"
                    )
                client.phase = _Phase.AWAIT_MODE
                client.writer.write(b"< ok >")
            elif verb == "rawmode" and client.phase is _Phase.AWAIT_MODE and not arguments:
                client.phase = _Phase.RAW
                client.writer.write(b"< ok >")
                client.watched = self._watch is not None and self._watch(client.name)
                client.batched = client.watched and self._batch_watched
                client.joining = True
                asyncio.get_running_loop().call_later(self.config.join_settle_s, client.joined)
            elif verb == "echo" and not arguments:
                client.writer.write(b"< echo >")
            else:
                raise SocketcandProtocolError(
                    f"unknown or out-of-place command {body.strip()[:40]!r} "
                    f"(client is in phase {client.phase.value!r})"
                )

    # --- the bus ---------------------------------------------------------------------

    def _on_frame(
        self, sender: _Client, *, can_id: int, extended: bool, data: bytes, now_s: float
    ) -> None:
        self.stats.frames_received += 1
        sender.frames_received += 1
        frame = CanFrame(
            can_id=can_id,
            data=data,
            is_extended_id=extended,
            received_at_s=now_s,
            delivered_at_s=now_s,
            sender=sender.name,
        )
        if not self.faults.active:
            self._deliver(frame)
            return
        verdict = self.faults.verdict(can_id=can_id, now_s=now_s)
        if verdict.drop:
            self.stats.frames_dropped += 1
            log.debug("CAN hub: 0x%X from %s lost: %s", can_id, sender.name, verdict.reason)
        elif verdict.delay_s > 0.0:
            due_at_s = now_s + verdict.delay_s
            heapq.heappush(self._delayed, (due_at_s, next(self._sequence), frame))
            self._arm_delay_timer()
        else:
            self._deliver(frame)

    def _arm_delay_timer(self) -> None:
        if self._delay_timer is not None:
            self._delay_timer.cancel()
        if not self._delayed:
            self._delay_timer = None
            return
        wait_s = max(0.0, self._delayed[0][0] - self.clock.now_s())
        self._delay_timer = asyncio.get_running_loop().call_later(wait_s, self._release_delayed)

    def _release_delayed(self) -> None:
        self._delay_timer = None
        now_s = self.clock.now_s()
        while self._delayed and self._delayed[0][0] <= now_s:
            _, _, frame = heapq.heappop(self._delayed)
            if self.faults.is_bus_off(now_s=now_s):
                # lost to a bus-off that began while it was delayed: counted as such too
                self.stats.frames_dropped += 1
                self.faults.counters.dropped_bus_off += 1
                continue
            self._deliver(frame.delivered_at(now_s))
        self._arm_delay_timer()

    def _deliver(self, frame: CanFrame) -> None:
        """Onto the bus: at once, or (a modelled wire) after the frames ahead of it and
        its own duration."""
        if self._wire_bitrate is None:
            self._transmit(frame)
            return
        start_s = max(self.clock.now_s(), self._bus_free_at_s)
        self._bus_free_at_s = start_s + frame_duration_s(
            dlc=len(frame.data), extended=frame.is_extended_id, bitrate=self._wire_bitrate
        )
        on_wire = frame.delivered_at(self._bus_free_at_s)
        if not self._wire and self._only_batched_receivers(frame.sender):
            self._transmit(on_wire)  # gathered for its instant (batch_watched)
            return
        self._wire.append(on_wire)
        if self._wire_timer is None:
            self._arm_wire_timer()

    def _only_batched_receivers(self, sender: str) -> bool:
        """Every client but ``sender`` is a batched client in raw mode (and there is one)."""
        if not self._batch_watched:
            return False
        receivers = 0
        for client in self._clients.values():
            if client.name == sender:
                continue
            if not client.batched or client.joining or client.phase is not _Phase.RAW:
                return False
            receivers += 1
        return receivers > 0

    def _arm_wire_timer(self) -> None:
        self._wire_timer = None
        if self._wire:
            wait_s = max(0.0, self._wire[0].delivered_at_s - self.clock.now_s())
            self._wire_timer = asyncio.get_running_loop().call_later(wait_s, self._wire_done)

    def _wire_done(self) -> None:
        now_s = self.clock.now_s()
        while self._wire and self._wire[0].delivered_at_s <= now_s + WIRE_EPSILON_S:
            self._transmit(self._wire.popleft())
        self._arm_wire_timer()

    def _transmit(self, frame: CanFrame) -> None:
        payload = format_frame(
            can_id=frame.can_id,
            extended=frame.is_extended_id,
            data=frame.data,
            at_s=frame.delivered_at_s,
        )
        for client in list(self._clients.values()):
            if client.name == frame.sender or client.phase is not _Phase.RAW:
                continue
            client.write(payload, at_s=frame.delivered_at_s)
            self._check_backlog(client)
        self.stats.frames_delivered += 1
        self._tap(frame)

    def _check_backlog(self, client: _Client) -> None:
        if client.backlog_bytes() > self.config.max_backlog_bytes:
            self._protocol_error(
                f"client {client.name}: stopped reading ({client.backlog_bytes()} B)"
            )
            client.closed = True
            self._clients.pop(client.name, None)
            client.writer.transport.abort()

    def _tap(self, frame: CanFrame) -> None:
        for tap in self._taps:
            tap(frame)
