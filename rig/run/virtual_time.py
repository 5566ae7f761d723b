"""Virtual time: the rig as the time master of every participant (docs/virtual-time.md).

One asyncio loop holds the rig's participants (plant ticker, gateway, hub, drives). In
virtual time its clock is :class:`TimeMaster`'s ``now_s`` and its selector is
:class:`_VirtualSelector`: when the loop has nothing ready and no socket has data, the
selector asks the master whether every participant is waiting. If so, time jumps straight
to the earliest pending instant (the loop's next timer or the controller's wake-up);
if not (the controller runs, a message is still in flight, a thread of the rig has not
handed its work over), the selector waits for I/O on the wall clock, under a watchdog.

The controller takes part through its served clock (controller/clock.py), a TCP client of
the master's time service on 127.0.0.1. What the master needs of the rig's wires (the
hub, the drive host, the gateway server) comes through :class:`Wires`, so this module
imports no device model.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol, TypeVar

from common.errors import RigError

log = logging.getLogger(__name__)

T = TypeVar("T")

WATCHDOG_S = 5.0
"""Wall seconds a participant may run without asking for time before the run ends."""
START_WATCHDOG_S = 30.0
"""Wall seconds the controller may take from its start to its clock's hello."""
NOTHING_SCHEDULED = "nothing is scheduled"
WALL_POLL_S = 0.05
"""Longest single wall-clock wait of the selector (it re-checks its conditions after)."""


class VirtualTimeError(RigError):
    """The time service broke its protocol, or a participant stopped asking for time."""


@dataclass(kw_only=True)
class PeerCounts:
    """What the controller says it has sent and taken in (the protocol's ``counts``)."""

    can_sent: int = 0
    can_taken: int = 0
    tcp_sent: dict[str, int] = field(default_factory=dict)
    tcp_read: dict[str, int] = field(default_factory=dict)

    @classmethod
    def from_message(cls, data: Any) -> PeerCounts:
        if not isinstance(data, dict):
            raise VirtualTimeError(f"counts must be an object, got {data!r}")
        tcp = data.get("tcp", {})
        if not isinstance(tcp, dict):
            raise VirtualTimeError(f"counts.tcp must be an object, got {tcp!r}")
        return cls(
            can_sent=int(data.get("can_sent", 0)),
            can_taken=int(data.get("can_taken", 0)),
            tcp_sent={str(k): int(v.get("sent", 0)) for k, v in tcp.items()},
            tcp_read={str(k): int(v.get("read", 0)) for k, v in tcp.items()},
        )


class Wires(Protocol):
    """What the master needs to know of the rig's wires (implemented by the runner)."""

    def in_flight(self, counts: PeerCounts | None) -> str | None:
        """None when every message sent so far has been taken in by its addressee
        (``counts``: the controller's, None before it said any); else what is in flight."""
        ...

    def readable(self, sock: str, read_bytes: int) -> bool:
        """The rig has written bytes on the controller's connection ``sock`` (its local
        address) beyond ``read_bytes``, or has closed it."""
        ...

    def frames_written(self) -> int:
        """Frames written to the controller's socket so far, after writing those held
        for it (the master asks just before it sends a ``time`` or ``grant``)."""
        ...


class PeerState(Enum):
    EXPECTED = "expected"  # started, its clock has not said hello yet
    SYNCING = "syncing"  # sent `time`, waiting for its ack
    RUNNING = "running"  # granted (or never waited): it computes, time stands still
    WAITING = "waiting"  # sent `wait`: time may move
    GONE = "gone"  # said bye, closed, or exited


@dataclass
class _Peer:
    pid: int | None
    state: PeerState = PeerState.EXPECTED
    writer: asyncio.StreamWriter | None = None
    seq: int = 0
    until_s: float = math.inf
    sock: str | None = None
    counts: PeerCounts | None = None
    since_wall_s: float = field(default_factory=time.monotonic)


class Grid:
    """The rig's periodic ticks in virtual time: the drives' and the plant's, on one grid.

    Its instants are ``k * tick_s`` for whole ``k`` (each computed from its ``k``, never
    summed), so that the drives and the plant share them exactly and, at each, run in
    the order they subscribed (the drives, then the plant: a truth row at an instant
    carries the speed commands the drives gave there). The selector runs them itself,
    one instant after another while nothing else is due (docs/virtual-time.md, "The
    rules the rig keeps", 7), instead of waking an asyncio task per subscriber per
    instant.
    """

    def __init__(self, tick_s: float) -> None:
        if not tick_s > 0.0:
            raise VirtualTimeError(f"a grid needs a tick > 0 s, got {tick_s}")
        self.tick_s = tick_s
        self.next_k = 0
        self._subscribers: list[tuple[Callable[[], None], Callable[[BaseException], None]]] = []
        self._waiters: list[asyncio.Future[float]] = []

    def __bool__(self) -> bool:
        return bool(self._subscribers or self._waiters)

    def at_s(self, k: int) -> float:
        return k * self.tick_s

    def subscribe(
        self, tick: Callable[[], None], *, on_error: Callable[[BaseException], None]
    ) -> None:
        """Call ``tick`` at every grid instant from the next one on, after those that
        subscribed before; an exception it raises unsubscribes it and goes to ``on_error``."""
        self._subscribers.append((tick, on_error))

    def unsubscribe(self, tick: Callable[[], None]) -> None:
        self._subscribers = [s for s in self._subscribers if s[0] != tick]

    def ticked_at(self, now_s: float) -> bool:
        """``now_s`` is a grid instant and its ticks have run (they run before the
        loop's timers there)."""
        return self.next_k > 0 and self.at_s(self.next_k - 1) == now_s

    def next_instant(self) -> asyncio.Future[float]:
        """A future of the next grid instant, done once every subscriber has ticked there."""
        future = asyncio.get_running_loop().create_future()
        self._waiters.append(future)
        return future

    def align(self, now_s: float) -> None:
        """The next instant is the first grid instant after ``now_s``."""
        k = math.floor(now_s / self.tick_s)
        while self.at_s(k) <= now_s:
            k += 1
        self.next_k = max(self.next_k, k)

    def run(self, now_s: float) -> None:
        """Tick every subscriber at ``now_s`` (the instant of ``next_k``), then wake the
        waiters."""
        self.next_k += 1
        for tick, on_error in list(self._subscribers):
            try:
                tick()
            except Exception as exc:  # the subscriber's owner re-raises it where it waits
                self.unsubscribe(tick)
                on_error(exc)
        waiters, self._waiters = self._waiters, []
        for future in waiters:
            if not future.done():
                future.set_result(now_s)


class IdleWork:
    """Work nobody waits for during a run (its records: can.asc, can.jsonl, the truth
    rows), done while the rig would otherwise wait for the controller.

    In virtual time the rig and the controller take turns: while the controller
    computes, the rig's loop waits. Work put here runs then, a few items at a time
    (the selector looks for the controller's next message between them), in the order
    it was put; :meth:`drain` does the rest at once (before a flush of the files, and
    before they close). Each item is a call and its one argument; what the call writes
    is the same whenever it runs, so the files are those of calling it at once.
    """

    CHUNK = 8
    """Items per turn: a few tens of microseconds, so a message from the controller
    waits little longer for the rig than with nothing queued."""

    def __init__(self) -> None:
        self._queue: collections.deque[tuple[Callable[[Any], object], Any]] = collections.deque()
        self.done_idle = 0  # items run while the rig waited (the rest by drain)

    def __len__(self) -> int:
        return len(self._queue)

    def put(self, call: Callable[[Any], object], argument: Any) -> None:
        self._queue.append((call, argument))

    def run_some(self) -> bool:
        """Run up to :attr:`CHUNK` items; True if more remain."""
        queue = self._queue
        for _ in range(min(self.CHUNK, len(queue))):
            call, argument = queue.popleft()
            call(argument)
            self.done_idle += 1
        return bool(queue)

    def drain(self) -> None:
        """Run every item now."""
        queue = self._queue
        while queue:
            call, argument = queue.popleft()
            call(argument)


class TimeMaster:
    """The virtual clock and the time service (one external participant: the controller).

    ``now_s`` is the loop's time. The runner gives the master its :class:`Wires`, holds
    time while it sets up or tears down (:meth:`hold`), and tells it which process is the
    controller (:meth:`expect_controller`).
    """

    def __init__(self) -> None:
        self.now_s = 0.0
        self.wires: Wires | None = None
        self.peer: _Peer | None = None
        self.hang: str | None = None
        self.grants = 0
        self.instants = 0  # the times virtual time moved on
        self.stopping = False  # the rig is stopping the controller
        self._holds: list[str] = []
        self._server: asyncio.Server | None = None
        self.port = 0
        self.grid: Grid | None = None
        self.idle_work = IdleWork()

    def make_grid(self, tick_s: float) -> Grid:
        """The rig's tick grid (one per run), its first instant after now."""
        if self.grid is not None:
            raise VirtualTimeError("the grid exists already")
        self.grid = Grid(tick_s)
        self.grid.align(self.now_s)
        return self.grid

    # ---- set-up by the runner

    async def start(self) -> None:
        """Listen for the controller's clock on 127.0.0.1 (a free port)."""
        self._server = await asyncio.start_server(self._serve, host="127.0.0.1", port=0)
        self.port = int(self._server.sockets[0].getsockname()[1])

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        if self.peer is not None and self.peer.writer is not None:
            self.peer.writer.close()
        self.peer = None

    def expect_controller(self, pid: int) -> None:
        """The controller process ``pid`` has started: time waits for its clock."""
        self.peer = _Peer(pid=pid)

    def controller_exited(self) -> None:
        """The controller process ended: it no longer takes part."""
        if self.peer is not None:
            self.peer.state = PeerState.GONE

    @contextlib.contextmanager
    def hold(self, reason: str) -> Iterator[None]:
        """Time stands still inside (the rig is setting up, or waits on a thread)."""
        self._holds.append(reason)
        try:
            yield
        finally:
            self._holds.remove(reason)

    # ---- the time service

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = self.peer
        if peer is None or peer.writer is not None or peer.state is PeerState.GONE:
            log.warning("time service: unexpected client refused")
            writer.close()
            return
        peer.writer = writer
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            while True:
                line = await reader.readline()
                if not line:
                    break
                self._on_message(peer, line)
        except (ConnectionError, VirtualTimeError) as exc:
            log.warning("time service: %s", exc)
            if isinstance(exc, VirtualTimeError):
                self.hang = f"the controller's clock broke the time protocol: {exc}"
        finally:
            peer.state = PeerState.GONE
            writer.close()

    def _send(self, peer: _Peer, message: dict[str, Any]) -> None:
        assert peer.writer is not None
        peer.writer.write(json.dumps(message).encode() + b"\n")

    def _on_message(self, peer: _Peer, line: bytes) -> None:
        try:
            message = json.loads(line)
            op = message["op"]
        except (ValueError, KeyError, TypeError) as exc:
            raise VirtualTimeError(f"unreadable message {line[:80]!r}: {exc}") from None
        peer.since_wall_s = time.monotonic()
        if "counts" in message:
            peer.counts = PeerCounts.from_message(message["counts"])
        if op == "hello":
            peer.pid = int(message.get("pid", peer.pid or 0))  # the controller's own
            self._sync(peer)
        elif op == "wait":
            peer.seq = int(message["seq"])
            peer.until_s = float(message["until"])
            sock = message.get("sock")
            peer.sock = str(sock) if sock is not None else None
            peer.state = PeerState.WAITING
        elif op == "ack":
            if peer.state is not PeerState.SYNCING:
                raise VirtualTimeError(f"ack without a time message (state {peer.state.value})")
            peer.state = PeerState.RUNNING  # a time is sent only in answer to hello
        elif op == "run":
            if int(message.get("seq", -1)) == peer.seq and peer.state is PeerState.WAITING:
                peer.state = PeerState.RUNNING
        elif op == "bye":
            peer.state = PeerState.GONE
        else:
            raise VirtualTimeError(f"unknown op {op!r}")

    def _sync(self, peer: _Peer) -> None:
        """Give the controller its first time (the answer to its hello; it acks)."""
        assert self.wires is not None
        self._send(peer, {"op": "time", "t": self.now_s, "expect_can": self.wires.frames_written()})
        peer.state = PeerState.SYNCING

    def _grant(self, peer: _Peer, *, readable: bool) -> None:
        assert self.wires is not None
        self._send(
            peer,
            {
                "op": "grant",
                "seq": peer.seq,
                "t": self.now_s,
                "expect_can": self.wires.frames_written(),
                "readable": readable,
            },
        )
        peer.state = PeerState.RUNNING
        peer.since_wall_s = time.monotonic()
        self.grants += 1

    # ---- the decision the selector asks for

    def blocker(self) -> str | None:
        """Why time cannot move now (None: every participant waits, nothing in flight)."""
        if self._holds:
            return f"the rig ({self._holds[-1]})"
        peer = self.peer
        if self.stopping and (peer is None or peer.state is PeerState.GONE):
            return "the rig (stopping)"
        if peer is not None and peer.state not in (PeerState.GONE, PeerState.WAITING):
            return f"the controller (pid {peer.pid}, {peer.state.value})"
        if self.wires is not None:
            counts = peer.counts if peer is not None and peer.state is not PeerState.GONE else None
            return self.wires.in_flight(counts)
        return None

    def act(self) -> bool:
        """Grant the controller's wait if it is due at ``now_s``; True if granted."""
        peer = self.peer
        if peer is None or peer.state is not PeerState.WAITING or self.wires is None:
            return False
        readable = peer.sock is not None and self.wires.readable(
            peer.sock, (peer.counts.tcp_read.get(peer.sock, 0) if peer.counts else 0)
        )
        if readable or peer.until_s <= self.now_s:
            self._grant(peer, readable=readable)
            return True
        return False

    def next_instant(self, timer_at_s: float | None) -> float:
        """The earliest pending instant: the loop's next timer (``timer_at_s``) or the
        controller's wake (the grid's instants are the selector's to compare)."""
        at_s = math.inf if timer_at_s is None else timer_at_s
        peer = self.peer
        if peer is not None and peer.state is PeerState.WAITING:
            at_s = min(at_s, peer.until_s)
        return at_s

    def stalled(self, blocker: str, waited_s: float) -> bool:
        """The watchdog: a participant has blocked time for too long (wall). Sets
        :attr:`hang` and lets the controller go, so that the run can end."""
        peer = self.peer
        limit_s = (
            START_WATCHDOG_S
            if peer is not None and peer.state is PeerState.EXPECTED
            else (WATCHDOG_S)
        )
        if blocker.startswith("the rig") or blocker == NOTHING_SCHEDULED or waited_s < limit_s:
            return False
        self.hang = (
            f"virtual time stood still for {waited_s:.0f} s of wall time: {blocker} did not "
            f"ask for time (at virtual t = {self.now_s:.3f} s)"
        )
        log.error("%s", self.hang)
        if peer is not None:
            peer.state = PeerState.GONE
        return True


class _VirtualSelector(selectors.BaseSelector):
    """The loop's selector in virtual time: real I/O first, then the master's jump."""

    def __init__(self, master: TimeMaster) -> None:
        self._inner = selectors.DefaultSelector()
        self._master = master
        self.loop: asyncio.AbstractEventLoop | None = None  # set by the loop it serves

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._inner.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._inner.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._inner.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._inner.get_map()

    def close(self) -> None:
        self._inner.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        events = self._inner.select(0)
        if events or timeout == 0:
            return events
        master = self._master
        timer_at_s = None if timeout is None else master.now_s + timeout
        started_wall_s = time.monotonic()
        while True:
            blocker = master.blocker()
            if blocker is None:
                if master.act():
                    return self._inner.select(0)
                at_s = master.next_instant(timer_at_s)
                grid = master.grid
                if grid:
                    grid_at_s = grid.at_s(grid.next_k)
                    if grid_at_s <= at_s:
                        # a grid instant before anything else (at a tie, before the
                        # loop's timers and the controller's grant): tick it here and
                        # go on to the next one while nothing else became due
                        master.now_s = grid_at_s
                        master.instants += 1
                        grid.run(grid_at_s)
                        timer_at_s = self._next_timer_at_s()
                        if timer_at_s is not None and timer_at_s <= grid_at_s:
                            return []  # the ticks made work for the loop at this instant
                        started_wall_s = time.monotonic()
                        continue
                if at_s < math.inf:
                    if at_s > master.now_s:
                        master.now_s = at_s
                        master.instants += 1
                    return []
                blocker = NOTHING_SCHEDULED  # only a thread or a process can wake us
            # someone else runs (the controller computes): the rig's deferred work now
            idle_work = master.idle_work
            while idle_work:
                more = idle_work.run_some()
                events = self._inner.select(0)
                if events:
                    return events
                if not more:
                    break
            events = self._inner.select(WALL_POLL_S)
            if events:
                return events
            if master.stalled(blocker, time.monotonic() - started_wall_s):
                return []

    def _next_timer_at_s(self) -> float | None:
        """When the loop has work next: now if a callback is ready, else its earliest
        timer (a cancelled one counts: the loop then only drops it). The loop's
        ``_ready`` and ``_scheduled`` are private to asyncio; this is the one place
        that reads them, so that the grid's ticks, which may schedule work, hand over
        to the loop at once."""
        loop = self.loop
        assert loop is not None
        if loop._ready:  # type: ignore[attr-defined]
            return self._master.now_s
        scheduled = loop._scheduled  # type: ignore[attr-defined]
        return float(scheduled[0].when()) if scheduled else None


class VirtualEventLoop(asyncio.SelectorEventLoop):
    """An asyncio loop on the master's virtual clock."""

    def __init__(self, master: TimeMaster) -> None:
        selector = _VirtualSelector(master)
        super().__init__(selector=selector)
        selector.loop = self
        self.master = master

    def time(self) -> float:
        return self.master.now_s


class LoopClock:
    """The rig's :class:`~common.clock.Clock` on the running loop's time (virtual in a
    :class:`VirtualEventLoop`)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def now_s(self) -> float:
        return self._loop.time()


async def wall_timeout(awaitable: Awaitable[T], timeout_s: float) -> T:
    """``asyncio.wait_for`` on the wall clock (a thread's timer), for waits on processes
    that must not be cut short by virtual time running ahead. Raises TimeoutError."""
    loop = asyncio.get_running_loop()
    task = asyncio.ensure_future(awaitable)
    timer = threading.Timer(timeout_s, lambda: loop.call_soon_threadsafe(_expire, task))
    timer.daemon = True
    timer.start()
    try:
        return await task
    except asyncio.CancelledError:
        if task.cancelled() and getattr(task, "_wall_expired", False):
            raise TimeoutError(f"no result within {timeout_s} s of wall time") from None
        raise
    finally:
        timer.cancel()


def _expire(task: asyncio.Future[Any]) -> None:
    if not task.done():
        task._wall_expired = True  # type: ignore[attr-defined]
        task.cancel()


def run_virtual(main: Callable[[TimeMaster], Awaitable[T]]) -> T:
    """Run ``main(master)`` to completion on a fresh :class:`VirtualEventLoop`."""
    master = TimeMaster()
    with asyncio.Runner(loop_factory=lambda: VirtualEventLoop(master)) as runner:
        return runner.run(_as_coroutine(main(master)))


async def _as_coroutine(awaitable: Awaitable[T]) -> T:
    return await awaitable
