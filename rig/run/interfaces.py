"""Where a run's interfaces are and who is on the other side: the gateway's and the
hub's bind addresses, the drives' CAN bus (the rig's hub or any python-can interface)
and whether the rig starts the controller or waits for one it did not start
(docs/fat.md). The default is the rig as it always was: everything on 127.0.0.1, free
ports, the drives on the hub, the controller the rig's own subprocess."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

from common.errors import RigError
from emulators.canbus.bus_attachment import CanSpec

DEFAULT_WAIT_CONTROLLER_S = 120.0
"""How long the rig waits for an external controller to come up at its interfaces: a
cabinet's industrial PC boots and starts its program in well under two minutes, and an
operator who started the rig first has that long to power it up."""


class InterfaceError(RigError):
    """A bind address that does not parse, or a combination the rig refuses."""


@dataclass(frozen=True, kw_only=True)
class Bind:
    """A listening address: ``host`` and ``port`` (0: a free port)."""

    host: str = "127.0.0.1"
    port: int = 0

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"

    @property
    def loopback(self) -> bool:
        """Whether only this machine can reach it (127.0.0.0/8, ::1, localhost)."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False  # a name: it may resolve to anything


LOOPBACK = Bind()


def parse_bind(text: str, *, option: str) -> Bind:
    """``HOST:PORT`` (``[V6]:PORT``; PORT 0: a free one) as a :class:`Bind`.

    Raises:
        InterfaceError: no host, or a port outside 0..65535.
    """
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise InterfaceError(
            f"{option} {text!r}: expected HOST:PORT, e.g. 192.168.1.254:502 (PORT 0: a free one)"
        )
    return Bind(host=host, port=int(port_text))


@dataclass(frozen=True, kw_only=True)
class Interfaces:
    """A run's interfaces.

    ``external``: the rig starts no controller and waits for one at its interfaces, at
    most ``wait_controller_s``; ``start_after_s``: the operator's fixed start, that long
    after the rig is ready, instead of the moment the controller is seen up. ``can``:
    the drives on that python-can bus instead of the hub (None: the hub, bound at
    ``hub``)."""

    gateway: Bind = LOOPBACK
    hub: Bind = LOOPBACK
    can: CanSpec | None = None
    external: bool = False
    wait_controller_s: float = DEFAULT_WAIT_CONTROLLER_S
    start_after_s: float | None = None

    @property
    def wait_s(self) -> float:
        """How long the rig waits for an external controller: the stated wait, or the
        operator's fixed start if that is later."""
        return max(self.wait_controller_s, self.start_after_s or 0.0)

    def warnings(self) -> list[str]:
        """One line for each listener that is not on loopback: reachable from the
        network, it must be meant (docs/fat.md)."""
        out = []
        if not self.gateway.loopback:
            out.append(
                f"warning: the gateway listens on {self.gateway}, not loopback: reachable "
                "from the network that address is on"
            )
        if self.can is None and not self.hub.loopback:
            out.append(
                f"warning: the CAN hub listens on {self.hub}, not loopback: reachable from "
                "the network that address is on"
            )
        return out


RIG_DEFAULT = Interfaces()
