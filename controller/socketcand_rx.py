"""A faster receive for python-can's socketcand bus: the same ``can.Message`` values.

python-can's ``SocketCanDaemonBus._recv_internal`` (4.6) does more Python work per frame
than it needs: it formats a debug line with an f-string whether or not debug logging is
on, rebuilds its text buffer with slices for every frame and parses each through a
general function.  The drives' TPDOs (over 7,000 in Example 3) all pass through it, and
in virtual time the controller's CPU is the run's wall time.  :class:`SocketcandReceive`
is that method rewritten, installed on the bus instance by :func:`install_fast_receive`:
the same ``select``, the same parse of the same text (a ``< frame ... >`` builds its
message as python-can's ``convert_ascii_message_to_can_message`` does; anything else
goes to that function), the same warnings on python-can's logger, the same ``CanError``
on a failure.  It reads at most 1,024 bytes at a time as python-can does: a message cut
at that limit is warned of as python-can warns of it (the rig's controller.log shows
those lines), so nothing the controller writes changes.

It reads the bus's private (name-mangled) attributes; :func:`install_fast_receive`
installs nothing, and python-can's own receive goes on, when a python-can release has
other ones (tests/controller/test_socketcand_rx.py checks the installed version has).
"""

from __future__ import annotations

import logging
import select
import socket
import traceback
from collections import deque

import can
from can.interfaces.socketcand import socketcand as _socketcand
from can.interfaces.socketcand.socketcand import (
    SocketCanDaemonBus,
    convert_ascii_message_to_can_message,
)

RECV_BYTES = 1024
"""The most one read takes from the socket (python-can's figure)."""

_log = _socketcand.log  # python-can's logger: its warnings read as before
_PRIVATE = "_SocketCanDaemonBus__"


class SocketcandReceive:
    """``SocketCanDaemonBus._recv_internal`` for one bus (see the module docstring).

    Shares the bus's message queue, so frames python-can had queued are handed on first.
    """

    def __init__(self, bus: SocketCanDaemonBus) -> None:
        self._socket: socket.socket = getattr(bus, _PRIVATE + "socket")
        self._queue: deque[can.Message] = getattr(bus, _PRIVATE + "message_buffer")
        self._tcp_tune = bool(getattr(bus, _PRIVATE + "tcp_tune"))
        self._channel = bus.channel
        # Text received but not parsed yet: python-can's receive buffer, taken over.
        self._text: str = getattr(bus, _PRIVATE + "receive_buffer")

    def __call__(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """Receive one message, as python-can's ``_recv_internal`` (never filtered)."""
        queue = self._queue
        if queue:
            return queue.popleft(), False
        try:
            ready, _, _ = select.select([self._socket], [], [], timeout)
        except OSError as exc:
            _log.error(f"Failed to receive: {exc}")
            raise can.CanError(f"Failed to receive: {exc}") from exc
        try:
            if not ready:
                _log.debug("Socket not ready")
                return None, False
            chunk = self._socket.recv(RECV_BYTES).decode("ascii")
            if self._tcp_tune:
                self._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)
            if _log.isEnabledFor(logging.DEBUG):
                _log.debug(f"Received Ascii Message: {chunk}")
            self._parse(self._text + chunk if self._text else chunk)
            return (queue.popleft() if queue else None), False
        except Exception as exc:
            _log.error(f"Failed to receive: {exc}  {traceback.format_exc()}")
            raise can.CanError(f"Failed to receive: {exc}  {traceback.format_exc()}") from exc

    def _parse(self, text: str) -> None:
        """Queue every complete message of ``text``; keep the rest for the next read.

        python-can's loop, on positions instead of slices: a message runs from the first
        ``<`` to the first ``>`` after the last message (so text before a ``<`` is
        dropped, and a ``>`` before any ``<`` yields an invalid message); no ``<`` at all
        drops the text; an incomplete message longer than 200 characters is dropped.
        """
        queue = self._queue
        size = len(text)
        pos = 0
        while pos < size:
            start = text.find("<", pos)
            if start == -1:
                _log.warning(
                    f"Bad data: No opening < found => discarding entire buffer '{text[pos:]}'"
                )
                pos = size
                break
            end = text.find(">", pos)
            if end == -1:
                _log.warning("Got incomplete message => waiting for more data")
                if size - pos > 200:
                    _log.warning("Incomplete message exceeds 200 chars => Discarding")
                    pos = size
                break
            single = text[start : end + 1]
            pos = end + 1
            if single.startswith("< frame ") and single.endswith(" >"):
                # convert_ascii_message_to_can_message's frame branch, inline
                # (in its order, so that a malformed frame fails with the same error)
                parts = single[8:-2].split(" ", 3)
                arbitration_id, timestamp = int(parts[0], 16), float(parts[1])
                data = bytearray.fromhex(parts[2])
                message: can.Message | None = can.Message(
                    timestamp=timestamp,
                    arbitration_id=arbitration_id,
                    data=data,
                    dlc=len(data),
                    is_extended_id=len(parts[0]) != 3,
                    is_rx=True,
                )
            else:
                message = convert_ascii_message_to_can_message(single)
            if message is None:
                _log.warning(f"Invalid Frame: {single}")
            else:
                message.channel = self._channel
                queue.append(message)
        self._text = text[pos:] if pos < size else ""


def install_fast_receive(bus: can.BusABC) -> bool:
    """Give a socketcand bus :class:`SocketcandReceive` as its ``_recv_internal``
    (before any thread reads it); True when installed.  Any other bus, or a python-can
    whose socketcand bus lacks the attributes it reads, keeps its own receive."""
    if not isinstance(bus, SocketCanDaemonBus):
        return False
    try:
        receive = SocketcandReceive(bus)
    except AttributeError:
        return False
    bus._recv_internal = receive  # type: ignore[method-assign]
    return True
