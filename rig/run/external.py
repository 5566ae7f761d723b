"""A controller the rig did not start (`hilrig run --controller external`, docs/fat.md).

The rig starts the plant, the gateway and the drives, writes ``controller.yaml`` for
its endpoints into the run folder, prints them, and waits for a controller to come up
at its interfaces: a cabinet's industrial PC, a PLC, or ``singulator-controller`` started
by hand. Everything it judges it takes from the interfaces, as always; what differs is
how it knows which gateway connection is the controller's, since it holds no PID to ask
the kernel about (rig/run/peers.py):

**The controller's connection** (the station's one-writer rule, docs/gateway.md): the
first connection that polls (reads the input image) and whose write of the output
image the station accepts is the controller's. While it is open no other connection is
the controller's: a second connection that writes the output image is a *foreign
writer* (recorded as a ``foreign_writer`` event, with whether the station accepted the
write: the default station gives the write permission to one connection and refuses
the others, exception 01). A connection that writes without having polled, or one from
another host than the controller's first, is never the controller's. When the
controller's connection closes, the next connection from the same host whose output
write the station accepts is the controller's again: it reconnected (and may write its
outputs before it polls again). From the interfaces alone that is all there is to
go by: on the controller's host, the writer the station obeys is the controller. The
rig's own second master (the ``foreign_writer`` fault's, whose connection the gateway
server knows) is never the controller's.

Virtual time does not apply: the rig cannot be the time master of a controller that
does not speak its time service (docs/virtual-time.md), and refuses the combination.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import sys
from collections import Counter
from collections.abc import Awaitable, Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from common.errors import RigError
from controller.config import ControllerConfig
from rig.records.schema import CONTROLLER_CONNECTION, ModbusRecord
from rig.run.interfaces import Bind, Interfaces
from rig.run.progress import Progress

FOREIGN_WRITER = "foreign_writer"  # a run event: detail client, the peer HOST:PORT
CLOSING_KINDS = frozenset({"disconnect", "reset", "framing_error"})
WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})


class ExternalControllerError(RigError):
    """The external controller did not come up, or the run's set-up refuses it."""


def refuse_virtual_time(*, plan_name: str, virtual: bool, interfaces: Interfaces) -> None:
    """Virtual time needs the rig as every participant's time master: refuse an external
    controller and a CAN bus the rig does not host; and python-can's in-process virtual
    bus for the rig's own controller (another process). Raises ExternalControllerError."""
    can = interfaces.can
    if can is not None and can.interface == "virtual" and not interfaces.external:
        raise ExternalControllerError(
            f"{plan_name}: --can {interfaces.can}: python-can's virtual bus lives inside "
            "one process, and the rig's controller is a process of its own; use a bus "
            "both can reach (socketcan, pcan, kvaser, socketcand)"
        )
    if not virtual:
        return
    if interfaces.external:
        raise ExternalControllerError(
            f"{plan_name}: virtual time needs the rig as the controller's time master "
            "(docs/virtual-time.md), which an external controller does not speak to; run "
            "it with --time real"
        )
    if interfaces.can is not None:
        raise ExternalControllerError(
            f"{plan_name}: virtual time needs every CAN frame through the rig's hub; "
            f"--can {interfaces.can} puts the drives on another bus: run it with --time real"
        )


def connect_host(bind: Bind) -> str:
    """The address a controller connects to for a listener bound at ``bind``: the bind
    address, or 127.0.0.1 for a wildcard (any address of this machine will do)."""
    return "127.0.0.1" if bind.host in WILDCARD_HOSTS else bind.host


class Taps(Protocol):
    """The part of rig.run.taps.InterfaceTaps the tracker writes through."""

    def event(self, kind: str, **detail: Any) -> None: ...


class ControllerConnections:
    """Which gateway connections are the external controller's (the rule above), fed
    every Modbus record as it is written (:meth:`observe`)."""

    def __init__(
        self,
        *,
        taps: Taps,
        input_register: int,
        output_register: int,
        owned_by_rig: Callable[[str], bool],
    ) -> None:
        self.taps = taps
        self.input_register = input_register
        self.output_register = output_register
        self.owned_by_rig = owned_by_rig
        self.clients: set[str] = set()  # every connection found to be the controller's
        self.foreign: set[str] = set()
        self.host: str | None = None  # the controller's host (its first connection's)
        self._open: str | None = None  # the controller's connection open now
        self._polled: set[str] = set()  # connections open now that have read the input image
        self._reads: Counter[str] = Counter()  # input-image reads by connection

    @property
    def polls(self) -> int:
        """Input-image reads on the controller's connections (those before it was known
        included)."""
        return sum(self._reads[c] for c in self.clients)

    @property
    def polled(self) -> bool:
        """Whether any connection has polled the input image yet."""
        return bool(self._polled)

    def observe(self, record: ModbusRecord) -> None:
        client = record.client
        if record.kind in CLOSING_KINDS:
            self._polled.discard(client)
            if client == self._open:
                self._open = None
            return
        if not record.is_request:
            return
        if record.reads_registers_at(self.input_register):
            self._polled.add(client)
            self._reads[client] += 1
            return
        if not (record.writes and self._writes_outputs(record)):
            return
        if client in self.clients:
            return
        accepted = record.response == "ok"
        if self._open is None:
            if not accepted:
                return  # refused, with no controller connection open: it may be one waiting
            host = client.rpartition(":")[0]
            first = self.host is None and client in self._polled
            # a reconnect may write its outputs (its safe state) before it polls again,
            # and its first write may have been refused while its old connection was
            # still open (then it was recorded as a second writer)
            again = host == self.host
            if (first or again) and not self._rigs_own(client):
                self._open = client
                self.host = host
                self.clients.add(client)
                by = "first poll and write" if first else "reconnect from its host"
                self.taps.event(CONTROLLER_CONNECTION, client=client, by=by)
                return
        if client not in self.foreign:
            # a second writer: the station's one-writer rule decides whether it is obeyed
            self.foreign.add(client)
            self.taps.event(FOREIGN_WRITER, client=client, controller=self._open, accepted=accepted)

    def _writes_outputs(self, record: ModbusRecord) -> bool:
        address = record.write_address if record.write_address is not None else record.address
        return address == self.output_register

    def _rigs_own(self, client: str) -> bool:
        return bool(self.owned_by_rig(client))


def announce(
    *,
    interfaces: Interfaces,
    config: ControllerConfig,
    config_path: Path,
    print_line: Callable[[str], None],
) -> None:
    """Print where the controller is to connect, and how the run will start."""
    gateway = config.gateway
    can = config.can
    if can.interface == "socketcand":
        bus = (
            f"socketcand {can.options.get('host')}:{can.options.get('port')} channel {can.channel}"
        )
    else:
        bus = f"python-can {can.interface}:{can.channel} (the drives are on that bus)"
    print_line("external controller: the rig starts none; point the controller at")
    print_line(f"  gateway   Modbus TCP {gateway.host}:{gateway.port}, unit id {gateway.unit_id}")
    print_line(
        f"  CAN       {bus}, nodes C1={can.c1_node_id} C2={can.c2_node_id} "
        f"drum={can.singulator_node_id}"
    )
    print_line(f"  config    {config_path}  (singulator-controller --config {config_path})")
    if interfaces.start_after_s is not None:
        start = f"the run starts {interfaces.start_after_s:g} s from now"
    else:
        start = "the run starts once it polls, writes its outputs and has enabled every drive"
    tty = " (press Enter to start at once)" if _stdin_is_tty() else ""
    wait_s = interfaces.wait_s
    print_line(f"{start}{tty}; waiting at most {wait_s:g} s for it")


def _stdin_is_tty() -> bool:
    try:
        return sys.stdin is not None and sys.stdin.isatty()
    except (ValueError, OSError):
        return False


class OperatorKey:
    """A key press on the terminal (Enter: the terminal is line-buffered) while the rig
    waits; nothing when standard input is not a terminal."""

    def __init__(self) -> None:
        self.pressed = False
        self._fd: int | None = None

    def open(self) -> None:
        if not _stdin_is_tty():
            return
        loop = asyncio.get_running_loop()
        fd = sys.stdin.fileno()
        try:
            loop.add_reader(fd, self._read, fd)
        except (NotImplementedError, ValueError, OSError):
            return
        self._fd = fd

    def _read(self, fd: int) -> None:
        with contextlib.suppress(OSError):
            os.read(fd, 1024)
        self.pressed = True

    def close(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(RuntimeError, ValueError):
                asyncio.get_running_loop().remove_reader(self._fd)
            self._fd = None


async def wait_for_start(
    *,
    interfaces: Interfaces,
    connections: ControllerConnections,
    drives_enabled: Callable[[], Sequence[str]],
    now_s: Callable[[], float],
    hold: Callable[[Progress, str], Awaitable[None]],
    show: Progress,
    key: OperatorKey,
    out: Path,
    print_line: Callable[[str], None],
) -> str:
    """Hold the plant at t = 0 until the run may start: the controller is up at the
    interfaces (its first poll and accepted output write, every drive OPERATION
    ENABLED), or the operator says so (``start_after_s`` passed, or a key press) and a
    controller has polled. Returns what started it. Raises ExternalControllerError
    after the stated wait, saying what was and was not seen."""
    started_s = now_s()
    wait_s = interfaces.wait_s
    deadline_s = started_s + wait_s
    told_no_poll = False
    while True:
        not_enabled = drives_enabled()
        up = bool(connections.clients) and not not_enabled
        if interfaces.start_after_s is not None:
            operator = now_s() - started_s >= interfaces.start_after_s
            why = f"--start-after {interfaces.start_after_s:g} s"
        else:
            operator = False
            why = ""
        if key.pressed:
            operator, why = True, "the operator's key press"
        if operator and connections.polled:
            return why
        if operator and not told_no_poll:
            print_line("no controller has polled the gateway yet: waiting for one")
            told_no_poll = True
        if up and interfaces.start_after_s is None and not key.pressed:
            return "the controller came up at the interfaces"
        if now_s() > deadline_s:
            raise ExternalControllerError(
                f"no external controller came up within {wait_s:g} s "
                f"(--wait-controller): {_seen(connections, not_enabled)}; the rig stopped "
                f"without a run (its endpoints are in {out / 'controller.yaml'})"
            )
        await hold(show, "waiting for the external controller")


def _seen(connections: ControllerConnections, not_enabled: Sequence[str]) -> str:
    if not connections.polled and not connections.clients:
        return "nothing polled the gateway"
    parts = []
    if not connections.clients:
        parts.append("a client polled, but none wrote the output image")
    if not_enabled:
        parts.append(f"drives not OPERATION ENABLED: {', '.join(not_enabled)}")
    return "; ".join(parts) or "up, but the operator did not start the run"
