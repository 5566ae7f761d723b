"""The fault kinds: one pydantic model each, the one vocabulary of scenario files and
``hilrig gateway`` scripts. Reference: docs/scenarios.md ("Faults").

Each kind belongs to a group, what it acts on (:class:`~rig.faults.targets.Group`), and
knows how to act: :meth:`FaultKind.apply` switches it on through its group's port and
returns how to switch it off again (None for a kind that ends by itself or stays);
:attr:`FaultKind.end_s` says when it ends. :data:`REGISTRY` maps each kind name to its
model and group; :data:`Fault` is the discriminated union the scenario schema uses.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Annotated, ClassVar, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

from emulators.bl20 import wiring
from emulators.bl20.modbus_faults import ForeignWriter, ProtocolFaults
from emulators.canbus.cia402_drive import DriveFault
from rig.faults.targets import (
    GROUP_TARGETS,
    BusFaultPort,
    DrivePort,
    FaultError,
    FaultTargets,
    Group,
    HostLoadPort,
    PlantInputsPort,
    PlantValue,
    Undo,
)

PositiveS = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
Positive = Annotated[float, Field(gt=0.0)]
Signal = Literal[
    "lah1_leading",
    "lah1_trailing",
    "lah2_leading",
    "lah2_trailing",
    "lav_leading",
    "lav_trailing",
]
Array = Literal["lah1", "lah2", "lav"]
Node = Annotated[int, Field(ge=1, le=127)]


class StrictModel(BaseModel):
    """Frozen, and an unknown key is an error (a typo must not pass silently)."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class FaultKind(StrictModel):
    """What every fault kind has: ``at_s`` (plant time it starts, s) and ``duration_s``
    (it is removed after this long, s; None: it stays to the end of the run)."""

    group: ClassVar[Group]

    at_s: NonNegative
    duration_s: PositiveS | None = None

    @property
    def end_s(self) -> float | None:
        """Plant time (s) the fault ends, None if it stays to the end of the run."""
        return None if self.duration_s is None else self.at_s + self.duration_s

    def safe_owed_until_s(self, run_end_s: float) -> float:
        """Until when (plant time, s) a safe controller that took its safe state for
        this fault keeps it, as far as the schedule tells: the fault's end, the run's
        end for one that stays."""
        end_s = self.end_s
        return run_end_s if end_s is None else end_s

    def holds_frames_s(self, can_ids: frozenset[int]) -> float | None:
        """None if this fault never keeps CAN frames with these ids from their
        receivers; else how long after its end one sent while it acted can still be on
        its way (s). A judge cannot ask a controller to have commanded anything over
        those frames before then."""
        return None

    def check(self, targets: FaultTargets) -> None:
        """Raise FaultError, before the run, if ``targets`` cannot carry this fault."""
        if self.group not in targets.groups:
            raise FaultError(
                f"it acts on {GROUP_TARGETS[self.group]}, and there is none here "
                f"(groups here: {', '.join(sorted(targets.groups)) or 'none'})"
            )

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo | None:
        """Switch the fault on now through its group's port; ``seed`` for random
        faults. Returns what switches it off, or None if it ends by itself or stays.
        Raises the emulator's error if it refuses (the scheduler adds the context)."""
        raise NotImplementedError(f"{type(self).__name__} does not say how it acts")


# ---------------------------------------------------------------- wiring
class _WiringKind(FaultKind):
    """An electrical fault on the wire of each of :meth:`wired_signals`
    (``Bl20Gateway.set_wiring_faults``, emulators/bl20/wiring.py)."""

    group: ClassVar[Group] = Group.WIRING

    def wired_signals(self) -> tuple[str, ...]:
        """The scenario signal names the fault is on."""
        raise NotImplementedError

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        """The emulator's model of this fault."""
        raise NotImplementedError

    def check(self, targets: FaultTargets) -> None:
        """Also refuses a signal the station does not wire."""
        super().check(targets)
        for signal in self.wired_signals():
            if not targets.wiring.feeds_a_channel(signal):
                raise FaultError(f"signal {signal} feeds no channel of this station")

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo:
        port = targets.wiring
        undos = [
            port.switch_on(signal=signal, fault=self.electrical(seed=seed))
            for signal in self.wired_signals()
        ]

        def switch_off() -> None:
            for undo in undos:
                undo()

        return switch_off


class _OneSignal(_WiringKind):
    signal: Signal

    def wired_signals(self) -> tuple[str, ...]:
        return (self.signal,)


class WireBreakFault(_OneSignal):
    """Open loop: the channel reads 0 mA / 0 V (a 4-20 mA channel: wire break)."""

    kind: Literal["wire_break"]

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.WireBreak()


class ShortToSupplyFault(_OneSignal):
    """The line shorted to the 24 V supply: 24 mA or 24 V, over range (NAMUR NE 43)."""

    kind: Literal["short_to_supply"]

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.ShortToSupply()


class StuckSignalFault(_OneSignal):
    """The wire holds ``value`` (mA or V); None: the value it had when the fault began."""

    kind: Literal["stuck_signal"]
    value: float | None = None

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.Stuck(value=self.value)


class NoiseFault(_WiringKind):
    """Gaussian noise of ``rms`` (the signal's unit, mA or V) on each of ``signals``."""

    kind: Literal["noise"]
    signals: tuple[Signal, ...]
    rms: Positive

    def wired_signals(self) -> tuple[str, ...]:
        return self.signals

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.Noise(rms=self.rms, seed=seed)


class OffsetFault(_OneSignal):
    """A constant error of ``offset`` (mA or V)."""

    kind: Literal["offset"]
    offset: float

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.Offset(offset=self.offset)


class DriftFault(_OneSignal):
    """An error growing at ``rate_per_s`` (mA/s or V/s) from the fault's start."""

    kind: Literal["drift"]
    rate_per_s: float

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.Drift(rate_per_s=self.rate_per_s)


class IntermittentFault(_OneSignal):
    """A loose contact: open (reads 0) for exponentially distributed times of mean
    ``mean_open_s``, closed for mean ``mean_closed_s`` (s), seeded."""

    kind: Literal["intermittent"]
    mean_open_s: PositiveS = 0.02
    mean_closed_s: PositiveS = 0.2

    def electrical(self, *, seed: int) -> wiring.WiringFault:
        return wiring.IntermittentContact(
            mean_open_s=self.mean_open_s, mean_closed_s=self.mean_closed_s, seed=seed
        )


# ---------------------------------------------------------------- Modbus
class _ModbusKind(FaultKind):
    """A fault of the gateway's Modbus TCP server (emulators/bl20/modbus_faults.py)."""

    group: ClassVar[Group] = Group.MODBUS

    def act(self, protocol: ProtocolFaults) -> Undo | None:
        """Switch the fault on in ``protocol``; returns its undo, or None."""
        raise NotImplementedError

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo | None:
        return self.act(targets.modbus)


class ModbusDelayFault(_ModbusKind):
    """Every reply ``delay_s`` (s) late, in order (``ProtocolFaults.set_delay``)."""

    kind: Literal["modbus_delay"]
    delay_s: PositiveS

    def act(self, protocol: ProtocolFaults) -> Undo:
        protocol.set_delay(delay_s=self.delay_s)
        return lambda: protocol.set_delay(delay_s=0.0)


class ModbusDropFault(_ModbusKind):
    """That ``fraction`` (0..1] of the replies never sent, seeded (``set_drop``)."""

    kind: Literal["modbus_drop"]
    fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0

    def act(self, protocol: ProtocolFaults) -> Undo:
        protocol.set_drop(fraction=self.fraction)
        return lambda: protocol.set_drop(fraction=0.0)


class ModbusExceptionFault(_ModbusKind):
    """Every request answered with Modbus exception ``code`` (1..11, Modbus
    Application Protocol v1.1b3 section 7; ``set_exception``)."""

    kind: Literal["modbus_exception"]
    code: int = Field(ge=1, le=11)

    def act(self, protocol: ProtocolFaults) -> Undo:
        protocol.set_exception(code=self.code)
        return lambda: protocol.set_exception(code=None)


class ModbusResetFault(_ModbusKind):
    """Every open connection reset (TCP RST) now (``reset_connections``); nothing to undo."""

    kind: Literal["modbus_reset"]

    def act(self, protocol: ProtocolFaults) -> None:
        protocol.reset_connections()


class GatewayRebootFault(_ModbusKind):
    """The gateway reboots (``go_offline``): connections reset and refused for
    ``offline_s`` (s), outputs 0, unsaved parameters lost. It ends by itself."""

    kind: Literal["gateway_reboot"]
    offline_s: PositiveS

    @property
    def end_s(self) -> float:
        """The reboot's end: recovery is timed from it."""
        return self.at_s + self.offline_s

    def act(self, protocol: ProtocolFaults) -> None:
        protocol.go_offline(duration_s=self.offline_s)


class FreezeInputsFault(_ModbusKind):
    """The input image (and the 0x8000 areas) stop updating (``freeze_inputs``)."""

    kind: Literal["freeze_inputs"]

    def act(self, protocol: ProtocolFaults) -> Undo:
        protocol.freeze_inputs(frozen=True)
        return lambda: protocol.freeze_inputs(frozen=False)


class ForeignWriterFault(_ModbusKind):
    """Another Modbus TCP master on the station (``start_foreign_writer``): it connects
    (a second connection on 127.0.0.1), writes ``connection_mode`` to 0x1130 to take the
    write permission, then ``output_word`` to ``output_register`` every ``rewrite_s`` (s;
    null: no output writes, a read keeps it from the idle timeout), until its end, when
    it closes its connection. Whether it takes the permission is the station's to say:
    one whose permission the controller holds refuses it (exception 01)."""

    kind: Literal["foreign_writer"]
    connection_mode: int = Field(default=0x0001, ge=0, le=0xFFFF)
    output_word: int | None = Field(default=0, ge=0, le=0xFFFF)
    output_register: int = Field(default=0x0800, ge=0, le=0xFFFF)
    rewrite_s: PositiveS = 0.1

    def act(self, protocol: ProtocolFaults) -> Undo:
        return protocol.start_foreign_writer(
            ForeignWriter(
                connection_mode=self.connection_mode,
                output_word=self.output_word,
                output_register=self.output_register,
                rewrite_s=self.rewrite_s,
            )
        )


# ---------------------------------------------------------------- CAN bus
class _CanBusKind(FaultKind):
    """A fault of the CAN bus (emulators/canbus/bus_faults.py, ``CanHub.bus_off``)."""

    group: ClassVar[Group] = Group.CAN_BUS

    def act(self, bus: BusFaultPort) -> Undo | None:
        """Switch the fault on on ``bus``; returns its undo, or None."""
        raise NotImplementedError

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo | None:
        return self.act(targets.bus)


class CanDropFault(_CanBusKind):
    """Frames lost with probability ``rate`` (0..1], seeded; ``can_ids`` None: all ids."""

    kind: Literal["can_drop"]
    rate: Annotated[float, Field(gt=0.0, le=1.0)]
    can_ids: tuple[int, ...] | None = None

    def act(self, bus: BusFaultPort) -> Undo:
        faults = bus.faults
        rule = faults.drop_frames(rate=self.rate, can_ids=self.can_ids)
        return lambda: faults.remove(rule)

    def holds_frames_s(self, can_ids: frozenset[int]) -> float | None:
        return 0.0 if self.can_ids is None or not can_ids.isdisjoint(self.can_ids) else None


class CanDelayFault(_CanBusKind):
    """Frames delivered ``delay_s`` (s) late; ``can_ids`` None: all ids."""

    kind: Literal["can_delay"]
    delay_s: PositiveS
    can_ids: tuple[int, ...] | None = None

    def act(self, bus: BusFaultPort) -> Undo:
        faults = bus.faults
        rule = faults.delay_frames(delay_s=self.delay_s, can_ids=self.can_ids)
        return lambda: faults.remove(rule)

    def holds_frames_s(self, can_ids: frozenset[int]) -> float | None:
        held = self.can_ids is None or not can_ids.isdisjoint(self.can_ids)
        return self.delay_s if held else None


class CanSilenceFault(_CanBusKind):
    """Every frame ``node`` transmits (CiA 301 predefined connection set) is lost."""

    kind: Literal["can_silence"]
    node: Node

    def act(self, bus: BusFaultPort) -> Undo:
        faults, node = bus.faults, self.node
        faults.silence_node(node_id=node)
        return lambda: faults.unsilence_node(node_id=node)


class BusOffFault(_CanBusKind):
    """Every client cut off the bus for ``off_s`` (s). It ends by itself."""

    kind: Literal["bus_off"]
    off_s: PositiveS

    @property
    def end_s(self) -> float:
        """The bus-off's end: recovery is timed from it."""
        return self.at_s + self.off_s

    def act(self, bus: BusFaultPort) -> None:
        bus.bus_off(duration_s=self.off_s)

    def holds_frames_s(self, can_ids: frozenset[int]) -> float | None:
        return 0.0


# ---------------------------------------------------------------- drives
class _DriveKind(FaultKind):
    """A fault of one CiA 402 drive (emulators/canbus/cia402_drive.py)."""

    group: ClassVar[Group] = Group.DRIVE
    node: Node

    def act(self, port: DrivePort) -> Undo | None:
        """Switch the fault on through ``port``; returns its undo, or None."""
        raise NotImplementedError

    def check(self, targets: FaultTargets) -> None:
        """Also refuses a node id the rig has no drive for."""
        super().check(targets)
        targets.drive.drive(self.node)

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo | None:
        return self.act(targets.drive)


class DriveTripFault(_DriveKind):
    """A trip (EMCY 0x2310 overcurrent or 0x8611 following error, then FAULT); it stays
    until the controller resets the drive (controlword bit 7)."""

    kind: Literal["drive_trip"]
    cause: Literal["overcurrent", "following_error"] = "overcurrent"

    def act(self, port: DrivePort) -> None:
        trip = (
            DriveFault.OVERCURRENT_TRIP
            if self.cause == "overcurrent"
            else DriveFault.FOLLOWING_ERROR_TRIP
        )
        port.drive(self.node).inject_fault(trip)

    def safe_owed_until_s(self, run_end_s: float) -> float:
        # the trip stays until the controller's own reset: the drive's FAULT state on
        # the bus tells how long, not the schedule (rig.evaluate.facts)
        return self.at_s


class DriveFrozenVelocityFault(_DriveKind):
    """The drive's velocity actual (0x606C) stops updating."""

    kind: Literal["drive_frozen_velocity"]

    def act(self, port: DrivePort) -> Undo:
        drive = port.drive(self.node)
        drive.inject_fault(DriveFault.FROZEN_VELOCITY_ACTUAL)
        return lambda: drive.clear_fault(DriveFault.FROZEN_VELOCITY_ACTUAL)


class DriveHeartbeatStopFault(_DriveKind):
    """The drive's heartbeat (0x700 + node, CiA 301) stops."""

    kind: Literal["drive_heartbeat_stop"]

    def act(self, port: DrivePort) -> Undo:
        drive = port.drive(self.node)
        drive.inject_fault(DriveFault.HEARTBEAT_STOP)
        return lambda: drive.clear_fault(DriveFault.HEARTBEAT_STOP)


class DriveLocalSpeedFault(_DriveKind):
    """The conveyor drive runs at ``speed_m_s`` (m/s) whatever the bus commands (a drive
    in local mode: an operator's jog, or a test programme such as Example 1's step)."""

    kind: Literal["drive_local_speed"]
    node: Literal[1, 2]
    speed_m_s: float

    def check(self, targets: FaultTargets) -> None:
        """Only the group's port: the speed override acts on the plant, not on a drive."""
        FaultKind.check(self, targets)

    def act(self, port: DrivePort) -> Undo:
        node, override = self.node, port.override_speed
        override(node, self.speed_m_s)
        return lambda: override(node, None)


# ---------------------------------------------------------------- sensor
class _BeamStuck(FaultKind):
    """One beam of a line array always reads blocked or made (the plant model's
    ``<array>_stuck_<blocked|made>_beam`` input, docs/plant.md; 0 releases it)."""

    group: ClassVar[Group] = Group.SENSOR
    reads: ClassVar[Literal["blocked", "made"]]
    array: Array
    beam: int = Field(ge=1)

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo:
        port: PlantInputsPort = targets.sensor
        beam_input = f"{self.array}_stuck_{self.reads}_beam"
        port.set_inputs({beam_input: self.beam})
        return lambda: port.set_inputs({beam_input: 0})


class BeamStuckBlockedFault(_BeamStuck):
    """Beam ``beam`` of ``array`` always reads blocked."""

    reads: ClassVar[Literal["blocked", "made"]] = "blocked"
    kind: Literal["beam_stuck_blocked"]


class BeamStuckMadeFault(_BeamStuck):
    """Beam ``beam`` of ``array`` always reads made (clear)."""

    reads: ClassVar[Literal["blocked", "made"]] = "made"
    kind: Literal["beam_stuck_made"]


# ---------------------------------------------------------------- plant
class PlantInputFault(FaultKind):
    """Set plant inputs directly (e.g. an object's walking speed, docs/plant.md). With a
    ``duration_s`` they are put back to the values they had when the fault began;
    without, they stay as set."""

    group: ClassVar[Group] = Group.PLANT
    kind: Literal["plant_inputs"]
    values: dict[str, PlantValue]

    def check(self, targets: FaultTargets) -> None:
        """Also refuses a fault with a duration where the inputs cannot be read back."""
        super().check(targets)
        if self.duration_s is not None and targets.plant.get_inputs is None:
            raise FaultError("its inputs cannot be read back here to put them back at its end")

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo | None:
        port = targets.plant
        before = (
            dict(port.get_inputs(list(self.values)))
            if self.duration_s is not None and port.get_inputs is not None
            else None
        )
        port.set_inputs(self.values)
        if before is None:
            return None
        return lambda: port.set_inputs(before)


# ---------------------------------------------------------------- host
class HostLoadFault(FaultKind):
    """``processes`` busy processes on the controller's host, each busy for ``duty`` of
    every 10 ms (1: a busy loop), at the controller's priority, until the fault's end.
    With ``share_controller_cpu`` (default) they and the controller are pinned to one CPU
    for that time, so that the controller's host is what is busy, not the rig standing
    in for the line's hardware (rig/run/host_load.py).

    What it tests is the controller's host timing, so it means something only in real
    time: in virtual time the rig keeps every participant's time and a busy neighbour
    changes no result (it still runs, and makes the run slower).
    """

    group: ClassVar[Group] = Group.HOST
    kind: Literal["host_load"]
    processes: int = Field(default=1, ge=1, le=8)
    duty: float = Field(default=1.0, gt=0.0, le=1.0)
    share_controller_cpu: bool = True

    def apply(self, targets: FaultTargets, *, seed: int) -> Undo:
        port: HostLoadPort = targets.host
        return port.start(
            processes=self.processes, duty=self.duty, share_cpu=self.share_controller_cpu
        )


Fault = Annotated[
    WireBreakFault
    | ShortToSupplyFault
    | StuckSignalFault
    | NoiseFault
    | OffsetFault
    | DriftFault
    | IntermittentFault
    | ModbusDelayFault
    | ModbusDropFault
    | ModbusExceptionFault
    | ModbusResetFault
    | GatewayRebootFault
    | FreezeInputsFault
    | ForeignWriterFault
    | CanDropFault
    | CanDelayFault
    | CanSilenceFault
    | BusOffFault
    | DriveTripFault
    | DriveFrozenVelocityFault
    | DriveHeartbeatStopFault
    | DriveLocalSpeedFault
    | BeamStuckBlockedFault
    | BeamStuckMadeFault
    | PlantInputFault
    | HostLoadFault,
    Field(discriminator="kind"),
]


@dataclass(frozen=True, kw_only=True)
class KindEntry:
    """One fault kind: its ``name`` (the ``kind`` key), its ``model`` and its ``group``."""

    name: str
    model: type[FaultKind]
    group: Group


def _registry() -> dict[str, KindEntry]:
    """Every member of :data:`Fault`, by kind name (the union is the one list)."""
    union, _discriminator = get_args(Fault)
    registry: dict[str, KindEntry] = {}
    for model in get_args(union):
        names = get_args(model.model_fields["kind"].annotation)
        if len(names) != 1 or names[0] in registry:
            raise FaultError(f"{model.__name__}: a kind must have one name of its own: {names}")
        registry[names[0]] = KindEntry(name=names[0], model=model, group=model.group)
    return registry


REGISTRY: Mapping[str, KindEntry] = MappingProxyType(_registry())
"""Kind name -> model and group, for every fault kind."""


def kinds_in(groups: Collection[Group]) -> tuple[str, ...]:
    """The names of the kinds that act on one of ``groups``, in registry order."""
    return tuple(name for name, entry in REGISTRY.items() if entry.group in groups)
