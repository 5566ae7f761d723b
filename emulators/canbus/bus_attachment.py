"""The drives on any python-can interface: a real CAN adapter, a socketcand server, or
python-can's in-process ``virtual`` bus, instead of the rig's own hub.

On its own hub the rig sees every frame and its bus faults act in the hub
(:mod:`emulators.canbus.hub`). On a bus the rig does not host it sees only what its
own node sees: the frames the drives send and the frames they receive. There the faults
act in the drives' send and receive path (:class:`AttachedBus`), and the recording is
that path's view of the bus, after the faults, with the hub's meaning: a frame a fault
took was never on the bus as far as the drives are concerned, and is not recorded.

- ``drop_frames``, ``delay_frames``, ``silence_node``: applied to every frame the drives
  send (before it reaches the adapter) and every frame they receive (before canopen
  handles it), by CAN id, as the hub applies them to every frame; a dropped frame of the
  controller's was on the wire (the adapter acknowledged it) but never reached a drive.
- ``bus_off``: the drives neither send nor receive for that long. On a real bus the rig
  cannot put the controller's adapter into bus-off: the controller sees every drive fall
  silent, not an error frame.

A CAN spec names the interface: ``socketcan:can0``, ``pcan:PCAN_USBBUS1``,
``kvaser:0``, ``socketcand:HOST:PORT`` (channel can0), ``virtual:CHANNEL``; its
interface and channel are python-can's (``can.Bus(interface=..., channel=...)``).
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from common.clock import Clock
from common.errors import RigError
from emulators.canbus.bus_faults import BusFaults
from emulators.canbus.hub import DEFAULT_CHANNEL, CanFrame, FrameTap, HubStats

DRIVES_SENDER = "drives"
"""The ``sender`` of the frames the drives send on an attached bus."""

INTERFACES = ("socketcan", "pcan", "kvaser", "socketcand", "virtual")
"""The python-can interfaces a CAN spec may name (others: give them as python-can does,
``INTERFACE:CHANNEL``; python-can checks that it knows them when the bus opens)."""


class CanSpecError(RigError):
    """A CAN spec that does not parse, or a bus that does not open."""


@dataclass(frozen=True, kw_only=True)
class CanSpec:
    """A python-can bus: ``can.Bus(interface=interface, channel=channel, bitrate=...,
    **options)``."""

    interface: str
    channel: str
    options: dict[str, str | int | float] = field(default_factory=dict)

    def __str__(self) -> str:
        if self.interface == "socketcand":
            return f"socketcand:{self.options['host']}:{self.options['port']}"
        return f"{self.interface}:{self.channel}"


def parse_can_spec(text: str) -> CanSpec:
    """``INTERFACE:CHANNEL`` (``socketcand:HOST:PORT``) as a :class:`CanSpec`.

    Raises:
        CanSpecError: no interface or channel, or a socketcand port that is not a port.
    """
    interface, sep, rest = text.partition(":")
    if not sep or not interface or not rest:
        raise CanSpecError(
            f"--can {text!r}: expected INTERFACE:CHANNEL, e.g. socketcan:can0, "
            "pcan:PCAN_USBBUS1, kvaser:0, socketcand:HOST:PORT or virtual:NAME"
        )
    if interface == "socketcand":
        host, sep, port_text = rest.rpartition(":")
        if not sep or not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise CanSpecError(f"--can {text!r}: expected socketcand:HOST:PORT")
        return CanSpec(
            interface="socketcand",
            channel=DEFAULT_CHANNEL,
            options={"host": host, "port": int(port_text)},
        )
    return CanSpec(interface=interface, channel=rest)


class AttachedBus:
    """The drives' bus when the rig does not host it: opens the python-can bus
    (:meth:`open_bus`, for :class:`~emulators.canbus.drive_host.DriveHost`), and is the
    path every frame of the drives takes (:meth:`send`, :meth:`receive`): the faults
    (:attr:`faults`, :meth:`bus_off`, as on the hub) and the taps (:meth:`add_tap`).

    Use it from the event loop the drives run in (the drive host hands every received
    frame to the loop), so the faults and the taps are single-threaded as on the hub.
    """

    def __init__(
        self, *, spec: CanSpec, clock: Clock, bitrate: int | None, faults: BusFaults | None = None
    ) -> None:
        self.spec = spec
        self.clock = clock
        self.bitrate = bitrate
        self.faults = faults or BusFaults()
        self.stats = HubStats()
        self._taps: list[FrameTap] = []
        self._delayed: list[tuple[float, int, Callable[[], None], CanFrame]] = []
        self._sequence = itertools.count()
        self._timer: asyncio.TimerHandle | None = None

    def __str__(self) -> str:
        return str(self.spec)

    @property
    def receive_sender(self) -> str:
        """The ``sender`` of the frames the drives receive (python-can does not say who
        sent them): the bus itself."""
        return str(self.spec)

    def open_bus(self) -> can.BusABC:
        """Open the python-can bus (blocking).

        Raises:
            can.CanError, OSError: the interface or channel is not there.
        """
        kwargs: dict[str, Any] = dict(self.spec.options)
        if self.bitrate is not None and self.spec.interface not in ("socketcand", "virtual"):
            kwargs["bitrate"] = self.bitrate  # socketcan ignores it: the link's own (ip link)
        if self.spec.interface == "socketcand":
            kwargs["tcp_tune"] = True
        bus: can.BusABC = can.Bus(
            interface=self.spec.interface, channel=self.spec.channel, **kwargs
        )
        return bus

    def add_tap(self, tap: FrameTap) -> None:
        """Call ``tap(frame)`` for every frame the drives send or receive (after faults)."""
        self._taps.append(tap)

    def bus_off(self, *, duration_s: float) -> None:
        """The drives neither send nor receive for ``duration_s`` from now.

        Raises:
            emulators.canbus.bus_faults.CanFaultError: ``duration_s`` out of range.
        """
        self.faults.bus_off(now_s=self.clock.now_s(), duration_s=duration_s)

    def send(self, can_id: int, data: bytes, transmit: Callable[[], None]) -> None:
        """A frame of the drives: ``transmit()`` now, later (a delay) or never (lost)."""
        self._pass(can_id, bytes(data), transmit, sender=DRIVES_SENDER)

    def receive(self, can_id: int, data: bytes, deliver: Callable[[], None]) -> None:
        """A frame from the bus for the drives: ``deliver()`` now, later or never."""
        self._pass(can_id, bytes(data), deliver, sender=self.receive_sender)

    def close(self) -> None:
        """Drop what a delay still holds."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._delayed.clear()

    def _pass(self, can_id: int, data: bytes, go: Callable[[], None], *, sender: str) -> None:
        now_s = self.clock.now_s()
        self.stats.frames_received += 1
        frame = CanFrame(
            can_id=can_id,
            data=data,
            is_extended_id=can_id > 0x7FF,
            received_at_s=now_s,
            delivered_at_s=now_s,
            sender=sender,
        )
        if not self.faults.active:
            self._go(frame, go)
            return
        verdict = self.faults.verdict(can_id=can_id, now_s=now_s)
        if verdict.drop:
            self.stats.frames_dropped += 1
        elif verdict.delay_s > 0.0:
            heapq.heappush(
                self._delayed, (now_s + verdict.delay_s, next(self._sequence), go, frame)
            )
            self._arm()
        else:
            self._go(frame, go)

    def _go(self, frame: CanFrame, go: Callable[[], None]) -> None:
        go()
        self.stats.frames_delivered += 1
        for tap in self._taps:
            tap(frame)

    def _arm(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._delayed:
            wait_s = max(0.0, self._delayed[0][0] - self.clock.now_s())
            self._timer = asyncio.get_running_loop().call_later(wait_s, self._release)

    def _release(self) -> None:
        self._timer = None
        now_s = self.clock.now_s()
        while self._delayed and self._delayed[0][0] <= now_s:
            _, _, go, frame = heapq.heappop(self._delayed)
            if self.faults.is_bus_off(now_s=now_s):
                self.stats.frames_dropped += 1
                self.faults.counters.dropped_bus_off += 1
                continue
            self._go(frame.delivered_at(now_s), go)
        self._arm()
