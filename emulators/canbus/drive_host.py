"""The asyncio host of the drive emulators: one bus connection, one ticker.

:class:`DriveHost` joins a socketcand bus (docs/canbus.md), attaches and boots the
:class:`~emulators.canbus.cia402_drive.Cia402Drive` nodes it is given and calls their
:meth:`~emulators.canbus.cia402_drive.Cia402Drive.tick` every ``tick_s`` in the loop
thread, the same thread that handles their frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable, Sequence
from typing import Protocol

import can
import canopen

from common.clock import Clock
from emulators.canbus.cia402_drive import Cia402Drive
from emulators.canbus.cia402_state_machine import DriveError
from emulators.canbus.hub import CanHub, LocalBus

log = logging.getLogger(__name__)


class BusOpener(Protocol):
    """What opens the drives' bus: the hub's :class:`~emulators.canbus.hub.BusUrl`, or an
    :class:`~emulators.canbus.bus_attachment.AttachedBus` (any python-can interface)."""

    def open_bus(self) -> can.BusABC: ...


class FramePath(Protocol):
    """The drives' send and receive path on a bus the rig does not host (faults, taps):
    each frame goes on with ``go()`` now, later or never
    (:class:`~emulators.canbus.bus_attachment.AttachedBus`)."""

    def send(self, can_id: int, data: bytes, transmit: Callable[[], None]) -> None: ...

    def receive(self, can_id: int, data: bytes, deliver: Callable[[], None]) -> None: ...


class DriveHost:
    """Runs drives on a socketcand bus inside the running asyncio loop.

    The thread seam: python-can's socketcand bus is read by a ``Notifier`` thread;
    given the loop, the notifier hands every frame over with ``call_soon_threadsafe``,
    so canopen's SDO server, the RPDO/NMT handlers and :meth:`Cia402Drive.tick` all run
    in the loop thread and never concurrently.

    ``local``: join that hub in this process instead (:meth:`CanHub.attach_local`, the
    hub served by this loop; virtual time): no socket and no thread, each frame for the
    drives handed to the same listeners on the loop's next iteration.

    ``ticked_by_owner``: start no ticker; the owner calls :meth:`tick` every ``tick_s``
    (virtual time's grid, which runs the drives' and the plant's ticks in one place)
    and hands an error a tick raised to :meth:`tick_failed`.
    """

    def __init__(
        self,
        *,
        bus_url: BusOpener,
        drives: Sequence[Cia402Drive],
        clock: Clock,
        tick_s: float = 0.002,
        path: FramePath | None = None,
        local: CanHub | None = None,
        ticked_by_owner: bool = False,
    ) -> None:
        if not 0.0005 <= tick_s <= 0.05:
            raise DriveError(f"tick period must be within 0.5..50 ms, got {tick_s * 1000} ms")
        self.bus_url = bus_url
        self.path = path  # None: the hub sees the frames (and holds the faults) itself
        self.local = local
        self.drives = list(drives)
        self.clock = clock
        self.tick_s = tick_s
        self.network: canopen.Network | None = None
        self._notifier: can.Notifier | None = None
        self._ticker: asyncio.Task[None] | None = None
        self.ticked_by_owner = ticked_by_owner
        self.tick_overruns = 0
        self.frames_taken = 0
        self._tick_error: BaseException | None = None

    @property
    def frames_sent(self) -> int:
        """Frames the drives have handed to the bus so far (virtual time's ledger)."""
        return self.network.frames_sent if isinstance(self.network, _CountingNetwork) else 0

    def _count_taken(self, msg: can.Message) -> None:
        del msg
        self.frames_taken += 1

    async def start(self) -> None:
        """Connect, attach and boot the drives, start ticking.

        Raises:
            DriveError: the bus cannot be reached or refuses the handshake.
        """
        if self.local is not None:
            self._join_local(self.local)
        else:
            await self._join()
        network = self.network
        assert network is not None
        for drive in self.drives:
            drive.attach(network)
            drive.start()
        if not self.ticked_by_owner:
            self._ticker = asyncio.create_task(self._tick_forever(), name="cia402-ticker")
            self._ticker.add_done_callback(_log_ticker_death)

    def tick(self) -> None:
        """One drive cycle of every drive, in order."""
        for drive in self.drives:
            drive.tick()

    def tick_failed(self, exc: BaseException) -> None:
        """A tick its owner called raised ``exc``: the drives tick no more, and
        :meth:`close` re-raises it after the clean-up (as a ticker's death does)."""
        log.error("drive ticks stopped: %r", exc)
        self._tick_error = exc

    async def _join(self) -> None:
        try:
            # The stock client connects and handshakes with blocking socket calls; off the
            # loop, so a hub served by this same loop can answer.
            bus = await asyncio.to_thread(self.bus_url.open_bus)
        except (OSError, can.CanError) as exc:
            raise DriveError(f"cannot join the CAN bus {self.bus_url}: {exc}") from exc
        network = _CountingNetwork(bus, path=self.path)
        self.network = network
        self._notifier = can.Notifier(bus, network.listeners, 0.1, loop=asyncio.get_running_loop())
        # added last: a frame is counted once every other listener has had it
        self._notifier.add_listener(self._count_taken)
        network.notifier = self._notifier

    def _join_local(self, hub: CanHub) -> None:
        def deliver(msg: can.Message) -> None:
            # what a notifier on the loop does with each frame: every listener in turn
            if self.network is None:
                return  # closed meanwhile
            for listener in self.network.listeners:
                listener(msg)
            self.frames_taken += 1  # counted once every listener has had it

        self.network = _CountingNetwork(
            hub.attach_local(name="drives (in-process)", on_message=deliver)
        )

    async def _tick_forever(self) -> None:
        loop = asyncio.get_running_loop()
        next_at = loop.time()
        while True:
            self.tick()
            next_at += self.tick_s
            delay_s = next_at - loop.time()
            if delay_s < 0.0:
                self.tick_overruns += 1
                next_at = loop.time()
                delay_s = 0.0
            await asyncio.sleep(delay_s)

    async def close(self) -> None:
        """Stop ticking, detach the drives, stop the reader thread and close the socket.

        A ticker that died of an error (e.g. a plant port error) re-raises it here, after
        the clean-up.
        """
        ticker, self._ticker = self._ticker, None
        try:
            if ticker is not None:
                ticker.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await ticker
        finally:
            await self._disconnect()
        if self._tick_error is not None:
            raise self._tick_error

    async def _disconnect(self) -> None:
        for drive in self.drives:
            drive.detach()
        if self._notifier is not None:
            notifier, self._notifier = self._notifier, None
            await asyncio.to_thread(notifier.stop, 2.0)
        if self.network is not None and self.network.bus is not None:
            self.network.bus.shutdown()
            self.network.bus = None
        self.network = None


class _CountingNetwork(canopen.Network):
    """A canopen network that counts the frames it sends and, with a ``path``, hands
    every frame it sends and receives through it (both in the loop thread: the notifier
    runs its listeners there)."""

    def __init__(self, bus: can.BusABC, *, path: FramePath | None = None) -> None:
        super().__init__(bus)
        self.frames_sent = 0
        self.path = path

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        bus = self.bus
        if isinstance(bus, LocalBus) and self.path is None and not remote:
            # joined in process (virtual time): straight onto the hub, without the
            # can.Message canopen would make and the hub take apart again (and with no
            # notifier there is no reader thread whose error canopen's check() reports)
            bus.send_data(can_id, bytes(data))
            self.frames_sent += 1
            return
        if self.path is None or remote:
            super().send_message(can_id, data, remote)
            self.frames_sent += 1
            return
        frame = bytes(data)

        def transmit() -> None:
            if self.bus is not None:  # not after the drives have left the bus
                super(_CountingNetwork, self).send_message(can_id, frame, remote)
                self.frames_sent += 1

        self.path.send(can_id, frame, transmit)

    def notify(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.path is None:
            super().notify(can_id, data, timestamp)
            return
        self.path.receive(
            can_id,
            bytes(data),
            lambda: super(_CountingNetwork, self).notify(can_id, data, timestamp),
        )


def _log_ticker_death(task: asyncio.Task[None]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("drive ticker stopped: %r", task.exception())
