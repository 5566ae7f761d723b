"""What faults act on: one port per group of fault kinds.

A group is what a fault kind acts on (:class:`Group`); its port is the emulator API the
group needs, and nothing more:

- wiring: :class:`WiringPort`, ``Bl20Gateway.set_wiring_faults`` and the rig clock;
- Modbus: the gateway server's ``ProtocolFaults`` (emulators/bl20/modbus_faults.py);
- CAN bus: the hub's ``BusFaults`` and ``CanHub.bus_off`` (:class:`BusFaultPort`);
- drive: :class:`DrivePort`, the drives by node id (``Cia402Drive.inject_fault`` /
  ``clear_fault``) and the plant's drive-speed override;
- sensor and plant: :class:`PlantInputsPort`, the plant's inputs;
- host: :class:`HostLoadPort`, busy processes beside the controller on the rig's host.

:class:`FaultTargets` bundles the ports a rig has. The full rig (rig/run/runner.py) has
all of them; ``hilrig gateway`` has the wiring and Modbus ports only, and a fault of
another group is refused before it can be switched on.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, TypeVar

from common.clock import Clock
from common.errors import RigError
from common.signals import BY_NAME
from emulators.bl20 import wiring
from emulators.bl20.modbus_faults import ProtocolFaults
from emulators.canbus.bus_faults import BusFaults
from emulators.canbus.cia402_drive import DriveFault

Undo = Callable[[], None]
"""Switches one fault off again (what a kind's ``apply`` returns when it has an undo)."""

PlantValue = float | int | bool


class FaultError(RigError):
    """A fault names something these targets do not have, or its emulator refused it."""


class Group(StrEnum):
    """What a fault kind acts on; each group has one port in :class:`FaultTargets`."""

    WIRING = "wiring"
    MODBUS = "modbus"
    CAN_BUS = "can_bus"
    DRIVE = "drive"
    SENSOR = "sensor"
    PLANT = "plant"
    HOST = "host"


GROUP_TARGETS: Mapping[Group, str] = {
    Group.WIRING: "the wires between the plant and the gateway's analog inputs",
    Group.MODBUS: "the gateway's Modbus TCP server",
    Group.CAN_BUS: "the CAN bus",
    Group.DRIVE: "a CiA 402 drive",
    Group.SENSOR: "a line array of the plant model",
    Group.PLANT: "the plant model's inputs",
    Group.HOST: "the host the controller runs on (busy processes beside it)",
}
"""What each group acts on, in words (for error messages and docs)."""


class GatewayFaultPort(Protocol):
    """The part of ``Bl20Gateway`` the wiring faults use."""

    @property
    def signals(self) -> Mapping[str, object]:
        """Plant signal name (FMU output, e.g. ``lah1_leading_mA``) -> its channel."""
        ...

    def set_wiring_faults(
        self, *, faults: Sequence[wiring.WiringFault], at_s: float, signal: str | None = None
    ) -> None: ...


class BusFaultPort(Protocol):
    """The part of ``CanHub`` the CAN bus faults use."""

    @property
    def faults(self) -> BusFaults: ...

    def bus_off(self, *, duration_s: float) -> None: ...


class DriveFaultTarget(Protocol):
    """The part of ``Cia402Drive`` the drive faults use."""

    def inject_fault(self, fault: DriveFault) -> None: ...

    def clear_fault(self, fault: DriveFault) -> None: ...


class HostLoadPort(Protocol):
    """Busy processes on the controller's host (rig/run/host_load.py)."""

    def start(self, *, processes: int, duty: float, share_cpu: bool = False) -> Undo:
        """Start ``processes`` processes, each busy for ``duty`` of every 10 ms (with
        ``share_cpu``, on the controller's CPU, the controller pinned to it too);
        returns what ends them."""
        ...


class WiringPort:
    """Electrical faults on the plant's analog signals, by scenario signal name
    (``lah1_leading``; common/signals.py maps it to the FMU output the gateway knows).

    Faults that overlap on one signal are all in force, in the order they were switched
    on (e.g. an offset and noise); switching one off leaves the others. Every change of
    a channel's faults restarts that channel's fault state in the gateway (a drift from
    zero, a stuck value captured anew, the random streams from their seeds): the
    emulator keeps one state per channel (emulators/bl20/wiring.py).
    """

    def __init__(self, *, gateway: GatewayFaultPort, clock: Clock) -> None:
        self._gateway = gateway
        self._clock = clock
        self._on: dict[str, list[tuple[int, wiring.WiringFault]]] = {}
        self._tokens = itertools.count()

    def feeds_a_channel(self, signal: str) -> bool:
        """Whether ``signal`` (scenario name) is wired to a channel of the station."""
        return BY_NAME[signal].fmu_variable in self._gateway.signals

    def switch_on(self, *, signal: str, fault: wiring.WiringFault) -> Undo:
        """Add ``fault`` to ``signal``'s channel now; returns what removes it again.
        Raises the gateway's GatewayError for a signal that feeds no channel."""
        token = next(self._tokens)
        self._on.setdefault(signal, []).append((token, fault))
        self._write(signal)

        def switch_off() -> None:
            self._on[signal] = [(t, f) for t, f in self._on[signal] if t != token]
            self._write(signal)

        return switch_off

    def _write(self, signal: str) -> None:
        self._gateway.set_wiring_faults(
            signal=BY_NAME[signal].fmu_variable,
            faults=[fault for _, fault in self._on[signal]],
            at_s=self._clock.now_s(),
        )


@dataclass(frozen=True, kw_only=True)
class DrivePort:
    """The drives by CANopen node id, and the plant's override of a conveyor drive's
    speed command: ``override_speed(node, speed_m_s)`` holds it (m/s), ``None`` releases."""

    drives: Mapping[int, DriveFaultTarget]
    override_speed: Callable[[int, float | None], None]

    def drive(self, node: int) -> DriveFaultTarget:
        """The drive with node id ``node``. Raises FaultError if there is none."""
        try:
            return self.drives[node]
        except KeyError:
            have = ", ".join(str(n) for n in sorted(self.drives)) or "none"
            raise FaultError(f"no drive with node id {node} (drives: {have})") from None


@dataclass(frozen=True, kw_only=True)
class PlantInputsPort:
    """Sets plant inputs by FMU variable name (docs/plant.md), and reads them back
    where it can (``get_inputs``: what a fault set is put back at its end)."""

    set_inputs: Callable[[Mapping[str, PlantValue]], None]
    get_inputs: Callable[[Sequence[str]], Mapping[str, PlantValue]] | None = None


class FaultTargets:
    """The ports the faults of one run act on, by group; ``seed`` is the run's seed
    (fault ``i`` draws its random numbers from ``seed + i``).

    Built with the emulator objects themselves, every keyword optional: a group whose
    objects are not given has no port, and its faults are refused (FaultError).

    ``gateway`` (with ``clock``, the gateway's time base): the wiring port;
    ``protocol``: the Modbus port; ``hub``: the CAN bus port; ``drives`` (node id ->
    drive, with ``override_drive_speed``): the drive port; ``set_plant_inputs`` (and
    ``get_plant_inputs``, to put inputs back): the sensor and plant port; ``host``: the
    host-load port. Raises
    FaultError for a port given only in part.
    """

    def __init__(
        self,
        *,
        gateway: GatewayFaultPort | None = None,
        protocol: ProtocolFaults | None = None,
        hub: BusFaultPort | None = None,
        drives: Mapping[int, DriveFaultTarget] | None = None,
        set_plant_inputs: Callable[[Mapping[str, PlantValue]], None] | None = None,
        get_plant_inputs: Callable[[Sequence[str]], Mapping[str, PlantValue]] | None = None,
        override_drive_speed: Callable[[int, float | None], None] | None = None,
        clock: Clock | None = None,
        host: HostLoadPort | None = None,
        seed: int = 0,
    ) -> None:
        if gateway is not None and clock is None:
            raise FaultError("the wiring port needs the clock: give clock with gateway")
        if (drives is None) != (override_drive_speed is None):
            raise FaultError("the drive port is drives and override_drive_speed together")
        self.seed = seed
        self._wiring = (
            None if gateway is None or clock is None else WiringPort(gateway=gateway, clock=clock)
        )
        self._modbus = protocol
        self._bus = hub
        self._host = host
        self._drive = (
            None
            if drives is None or override_drive_speed is None
            else DrivePort(drives=drives, override_speed=override_drive_speed)
        )
        self._plant = (
            None
            if set_plant_inputs is None
            else PlantInputsPort(set_inputs=set_plant_inputs, get_inputs=get_plant_inputs)
        )

    @property
    def groups(self) -> frozenset[Group]:
        """The groups these targets have a port for."""
        ports = {
            Group.WIRING: self._wiring,
            Group.MODBUS: self._modbus,
            Group.CAN_BUS: self._bus,
            Group.DRIVE: self._drive,
            Group.SENSOR: self._plant,
            Group.PLANT: self._plant,
            Group.HOST: self._host,
        }
        return frozenset(group for group, port in ports.items() if port is not None)

    @property
    def wiring(self) -> WiringPort:
        """The wiring port. Raises FaultError if these targets have none."""
        return _present(self._wiring, Group.WIRING)

    @property
    def modbus(self) -> ProtocolFaults:
        """The Modbus port. Raises FaultError if these targets have none."""
        return _present(self._modbus, Group.MODBUS)

    @property
    def bus(self) -> BusFaultPort:
        """The CAN bus port. Raises FaultError if these targets have none."""
        return _present(self._bus, Group.CAN_BUS)

    @property
    def drive(self) -> DrivePort:
        """The drive port. Raises FaultError if these targets have none."""
        return _present(self._drive, Group.DRIVE)

    @property
    def sensor(self) -> PlantInputsPort:
        """The plant-inputs port, for the sensor kinds. Raises FaultError if none."""
        return _present(self._plant, Group.SENSOR)

    @property
    def plant(self) -> PlantInputsPort:
        """The plant-inputs port, for the plant kinds. Raises FaultError if none."""
        return _present(self._plant, Group.PLANT)

    @property
    def host(self) -> HostLoadPort:
        """The host-load port. Raises FaultError if these targets have none."""
        return _present(self._host, Group.HOST)


PortT = TypeVar("PortT")


def _present(port: PortT | None, group: Group) -> PortT:
    if port is None:
        raise FaultError(f"no {group} port here: nothing to act on {GROUP_TARGETS[group]}")
    return port
