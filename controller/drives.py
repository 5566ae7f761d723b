"""CiA 402 drives over CANopen: the one adapter around python-can and canopen.

Nodes (docs/architecture.md): C1 and C2 conveyor drives in profile velocity mode (3), the
singulator drum in profile position mode (1).  Units on the wire: velocity mm/s INT32
(0x60FF target, 0x606C actual), position um INT32 (0x6064 actual); the singulator's
target position 0x607A is in its own position units (one finger pitch =
``singulation.finger_pitch_counts``).

PDO mapping the controller expects (and, with ``can.configure_pdos``, writes into the
drives by SDO at start-up, CiA 301 procedure: disable, map, enable):

=========  ========  =================================================  ==============
drive      PDO       mapped objects                                     transmission
=========  ========  =================================================  ==============
C1, C2     RPDO1     0x6040 controlword (16), 0x60FF target velocity    255, on request
           TPDO1     0x6041 statusword (16), 0x606C velocity actual     255, timer, inhibit
           TPDO2     0x6064 position actual (32)                        255, timer, inhibit
drum       RPDO1     0x6040 controlword (16), 0x607A target position    255, on request
           TPDO1     0x6041 statusword (16), 0x6064 position actual     255, event timer
           TPDO2     not valid (COB-ID bit 31)                          -
=========  ========  =================================================  ==============

The object dictionary is built here in code (no EDS file to keep in step): it is the
single declaration of that mapping.  The TPDOs carry an event timer because
BaseNode402 otherwise falls back to SDO or times out (docs/hardware.md pitfalls).  The
conveyors' TPDOs carry an inhibit time (``can.actuals_inhibit_time_ms``, 8 ms, below
the event timer): their actual values change at every drive cycle while a belt runs,
so on change alone each would go out every cycle (500 frames/s per TPDO at a 2 ms
cycle); the poll reads them once per 40 ms and carries the position over its age with
the velocity, so a frame every few ms serves it as well, at a third of the frames.

The trigger (singulator): one new set-point of one finger pitch: a frame with target
position += pitch and controlword 0x000F, then the same with 0x001F (bit 4 new
set-point rising: that frame is the trigger instant).  Bit 4 stays up in the following
polls' frames until the drive acknowledges the set-point (statusword bit 12), then
drops to 0x000F: a lost trigger frame is repeated by the next poll.

Library seams (worked around here, and only here):

- Every wait runs on the runtime's clock (docs/virtual-time.md "What the controller keeps
  on its clock"), so none is kept on a library's wall clock.  canopen's BaseNode402 state
  changes (its ``state`` setter and ``reset_from_fault``) poll with their own
  ``time.monotonic`` timeouts and are not used: the CiA 402 walk to OPERATION ENABLED is
  done here (:meth:`DriveBus._walk_to_enabled`), controlwords through RPDO1, each step
  waited for on the clock in the statusword of TPDO1 (which BaseNode402 keeps in
  ``tpdo_values``), within ``can.enable_timeout_s``.  The walk matches the rig's drive
  (emulators/canbus/cia402_state_machine.py): fault reset is the rising bit 7 (0x0000
  then 0x0080), then 0x0006 shutdown, 0x0007 switch on, 0x000F enable operation.  The
  wait for a TPDO1 (``PdoMap.wait_for_reception`` is a wall-clock condition wait) counts
  our own TPDO1 callback's calls instead, and canopen's SDO client, which waits for its
  response with a wall-clock ``queue.get(timeout)``, gets a response wait on the clock
  (:func:`_clocked_read_response`, its ``read_response`` with the same abort handling).
  Left on canopen's wall clock: the retry delay after a failed CAN send.
- Heartbeats and EMCYs are taken from our own subscriptions, stamped with the runtime's
  injected clock, because canopen stamps them with the CAN frame's clock.
- BaseNode402 keeps each TPDO's values in ``tpdo_values`` by reading every mapped
  variable's ``raw``, which formats a debug line (two f-strings and an index string)
  per value whether or not debug logging is on: about 15 us of CPU per TPDO on the
  rig's 2-core host, over 7,000 TPDOs in Example 3, where the controller's CPU is the
  run's wall time.  Its callback is replaced by :func:`_tpdo_values_callback`, which
  stores the same values (byte-aligned variables unpacked as canopen does, any other
  through ``raw``) and raises canopen's error on a short frame.  The poll loop's RPDO
  writes go through :func:`write_pdo` for the same reason (canopen's ``set_data``
  hex-encodes each value for its debug line).
- Counting for virtual time: after ``network.connect`` the bus is wrapped
  (:class:`_CountingBus`) so that every frame handed to python-can is counted in
  ``clock.traffic.can_sent``, and a listener added last to python-can's notifier counts
  ``can_taken`` (it runs after canopen's listener, so a counted frame has been handled).
"""

from __future__ import annotations

import enum
import math
import queue
import struct
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
from canopen.objectdictionary import (
    ObjectDictionary,
    ObjectDictionaryError,
    ODRecord,
    ODVariable,
    datatypes,
)
from canopen.pdo.base import PDO_NOT_VALID, PdoMap, PdoVariable
from canopen.profiles.p402 import BaseNode402
from canopen.sdo.client import SdoClient
from canopen.sdo.constants import RESPONSE_ABORTED
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError, SdoError

from controller.clock import Clock, Traffic
from controller.config import CanConfig, SingulationConfig
from controller.core import DriveActuals
from controller.drive_health import DataAgeReading, FrameArrivals
from controller.errors import DriveError

CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_OPERATION = 0x0007  # CiA 402 transition 5: OPERATION ENABLED -> SWITCHED ON
SW_STATE_402_MASK = 0x006F
SW_SWITCHED_ON = 0x0023
SW_OPERATION_ENABLED = 0x0027
CW_NEW_SET_POINT = 0x0010
SW_STATE_MASK = 0x004F
SW_FAULT = 0x0008
SW_SET_POINT_ACK = 0x1000
MODE_PROFILE_POSITION = 1
MODE_PROFILE_VELOCITY = 3
NMT_BOOT_UP = 0x00
NMT_OPERATIONAL = 0x05
NMT_BAD_HEARTBEATS = 2
CW_DISABLE_VOLTAGE = 0x0000
CW_FAULT_RESET = 0x0080
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
SDO_POLL_S = 0.0005
"""How often (clock s) an SDO request looks for its response."""
STATE_POLL_S = 0.001
"""How often (clock s) a wait for a TPDO1 or a CiA 402 state looks at the statusword."""

NOTIFIER_CYCLE_S = 0.1
"""The longest single read (wall s) of python-can's notifier thread on the bus: how
long closing the bus may wait for that thread to see it should stop."""
MAX_WALK_STEPS = 8
"""CiA 402 states a walk to OPERATION ENABLED may pass (FAULT to it is five)."""


class State402(enum.StrEnum):
    """The CiA 402 states as the statusword shows them (BaseNode402's names)."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"
    UNKNOWN = "UNKNOWN"


_STATE_BITS: tuple[tuple[State402, int, int], ...] = (
    (State402.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State402.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State402.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State402.SWITCHED_ON, 0x6F, 0x23),
    (State402.OPERATION_ENABLED, 0x6F, 0x27),
    (State402.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State402.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State402.FAULT, 0x4F, 0x08),
)
"""Statusword mask and value of each state (CiA 402 table 30)."""

WALK_COMMANDS: dict[State402, tuple[int, ...]] = {
    State402.FAULT: (CW_DISABLE_VOLTAGE, CW_FAULT_RESET),  # rising bit 7: transition 15
    State402.FAULT_REACTION_ACTIVE: (),  # the drive goes on to FAULT by itself (14)
    State402.NOT_READY_TO_SWITCH_ON: (),  # self-test, then SWITCH ON DISABLED (1)
    State402.QUICK_STOP_ACTIVE: (CW_DISABLE_VOLTAGE,),  # transition 12
    State402.SWITCH_ON_DISABLED: (CW_SHUTDOWN,),  # transition 2
    State402.READY_TO_SWITCH_ON: (CW_SWITCH_ON,),  # transition 3
    State402.SWITCHED_ON: (CW_ENABLE_OPERATION,),  # transition 4
}
"""The controlwords sent in each state on the way to OPERATION ENABLED."""


def state_402(statusword: int) -> State402:
    """The CiA 402 state a statusword shows."""
    for state, mask, bits in _STATE_BITS:
        if statusword & mask == bits:
            return state
    return State402.UNKNOWN


class _CountingBus(can.BusABC):
    """Forwards to python-can's bus and counts every frame sent into the traffic.

    Assigned to ``network.bus`` after connecting: canopen sends through it, while the
    notifier goes on reading the bus it was given.
    """

    def __init__(self, bus: can.BusABC, traffic: Traffic) -> None:
        super().__init__(channel=bus.channel_info)
        self.channel_info = bus.channel_info
        self._bus = bus
        self._traffic = traffic

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send on the real bus; counted once python-can has taken the frame."""
        self._bus.send(msg, timeout)
        self._traffic.note_can_sent()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._bus.recv(timeout), True

    def shutdown(self) -> None:
        """Shut down the real bus too."""
        super().shutdown()
        self._bus.shutdown()


class _FrameStamp(can.Listener):
    """The notifier's first listener: tells the clock the bus's stamp of the frame that
    the listeners after it handle (a served clock reads it, docs/virtual-time.md)."""

    def __init__(self, clock: Clock) -> None:
        self._clock = clock

    def on_message_received(self, msg: can.Message) -> None:
        self._clock.on_frame(float(msg.timestamp))

    def stop(self) -> None:
        """Nothing to release."""


class _TakenCounter(can.Listener):
    """The notifier's last listener: counts every frame all listeners have handled."""

    def __init__(self, traffic: Traffic, clock: Clock) -> None:
        self._traffic = traffic
        self._clock = clock

    def on_message_received(self, msg: can.Message) -> None:
        del msg
        self._clock.on_frame(None)
        self._traffic.note_can_taken()

    def stop(self) -> None:
        """Nothing to release."""


def _clocked_read_response(
    sdo: SdoClient, *, clock: Clock, stop: threading.Event
) -> Callable[[], bytes]:
    """canopen's ``SdoClient.read_response`` with its wait on ``clock``: the response
    queue polled every ``SDO_POLL_S`` until ``sdo.RESPONSE_TIMEOUT`` (clock s).

    As the stock one: no response raises ``SdoCommunicationError("No SDO response
    received")``, an abort response ``SdoAbortedError`` with its code.  The queue is
    looked up at every poll (``request_response`` replaces it).
    """

    def read_response() -> bytes:
        deadline_s = clock.now_s() + float(sdo.RESPONSE_TIMEOUT)
        while True:
            try:
                response = bytes(sdo.responses.get_nowait())
            except queue.Empty:
                now_s = clock.now_s()
                if now_s >= deadline_s or not clock.sleep_until(
                    min(deadline_s, now_s + SDO_POLL_S), stop
                ):
                    raise SdoCommunicationError("No SDO response received") from None
                continue
            (command,) = struct.unpack_from("B", response)
            if command == RESPONSE_ABORTED:
                (abort_code,) = struct.unpack_from("<L", response, 4)
                raise SdoAbortedError(abort_code)
            return response

    return read_response


_TpdoDecoder = tuple[int, int, int, struct.Struct | None, PdoVariable]
"""One mapped variable: index, byte slice start and end, its struct (None: not byte
aligned or not a fixed-size type, read through ``raw``), the variable."""


def _tpdo_decoder(var: PdoVariable) -> _TpdoDecoder:
    """How :func:`_tpdo_values_callback` reads one variable (and :func:`write_pdo`
    writes one: at those bytes when it has a struct): canopen's
    ``PdoVariable.get_data`` takes ``len(od) // 8`` bytes at a byte offset when the
    offset and length are whole bytes, and ``decode_raw`` unpacks a fixed-size type
    with its struct."""
    od = var.od
    offset = var.offset
    unpack = None
    if offset is not None and od.data_type is not None and offset % 8 == var.length % 8 == 0:
        unpack = od.STRUCT_TYPES.get(od.data_type)
    start = (offset or 0) // 8
    return (od.index, start, start + len(od) // 8, unpack, var)


def _tpdo_values_callback(node: BaseNode402) -> Callable[[PdoMap], None]:
    """``BaseNode402.on_TPDOs_update_callback`` without ``Variable.raw``'s debug text
    (see the module docstring): ``node.tpdo_values[index]`` of each mapped variable, in
    mapping order, from the frame the map has just taken.  A frame too short for a
    variable raises ``ObjectDictionaryError`` as canopen's ``decode_raw`` does (the
    values before it stored, the ones after not).  The decoders follow the map's
    variables: a map read again is decoded by its new entries."""
    values = node.tpdo_values
    plans: dict[int, tuple[list[PdoVariable], int, list[_TpdoDecoder]]] = {}

    def on_tpdo(pdo_map: PdoMap) -> None:
        entries = pdo_map.map
        plan = plans.get(id(pdo_map))
        if plan is None or plan[0] is not entries or plan[1] != len(entries):
            plan = (entries, len(entries), [_tpdo_decoder(var) for var in entries])
            plans[id(pdo_map)] = plan
        data = pdo_map.data
        for index, start, end, unpack, var in plan[2]:
            if unpack is None:
                values[index] = var.raw
                continue
            try:
                (values[index],) = unpack.unpack(data[start:end])
            except struct.error:
                raise ObjectDictionaryError(
                    "Mismatch between expected and actual data size"
                ) from None

    return on_tpdo


def _take_tpdo_values(node: BaseNode402) -> bool:
    """Put :func:`_tpdo_values_callback` in the place of BaseNode402's own on every TPDO
    (after ``setup_402_state_machine`` added it); True when it was there to replace."""
    ours = _tpdo_values_callback(node)
    replaced = False
    for pdo_map in node.tpdo.values():
        for i, callback in enumerate(pdo_map.callbacks):
            if callback == node.on_TPDOs_update_callback:
                pdo_map.callbacks[i] = ours
                replaced = True
    return replaced


_PdoSlot = tuple[list[PdoVariable], int, PdoVariable, int | None]
"""A mapped variable found by name: the map's entry list and length it was found in,
the variable, and its first byte (None: not byte aligned or not a fixed-size type)."""

_pdo_slots: weakref.WeakKeyDictionary[PdoMap, dict[str, _PdoSlot]] = weakref.WeakKeyDictionary()


def write_pdo(pdo_map: PdoMap, name: str, value: int) -> None:
    """``pdo_map[name].raw = value`` without the debug text canopen builds for it.

    canopen's ``PdoVariable.set_data`` hex-encodes the bytes and builds the map's name
    for a debug line whether or not debug logging is on, and its lookup by name first
    tries the name as a hex index (an exception each time); the poll loop writes four
    or five RPDO values every 40 ms.  A byte-aligned fixed-size variable is encoded by
    its OD entry (canopen's ``encode_raw``: its range warnings and errors) and put at
    its bytes, as ``set_data`` does; any other goes through ``raw``.  The variable is
    canopen's own lookup (a name not mapped raises its KeyError), kept while the map's
    entries are the same list of the same length (a map read again is looked up again).
    tests/controller/test_tpdo_values.py compares the two on generated values.
    """
    slots = _pdo_slots.setdefault(pdo_map, {})
    entries = pdo_map.map
    slot = slots.get(name)
    if slot is None or slot[0] is not entries or slot[1] != len(entries):
        var = pdo_map[name]
        _, first_byte, _, packs, _ = _tpdo_decoder(var)  # the same byte layout both ways
        slot = (entries, len(entries), var, None if packs is None else first_byte)
        slots[name] = slot
    var, at = slot[2], slot[3]
    if at is None:
        var.raw = value
        return
    data = var.od.encode_raw(value)
    pdo_map.data[at : at + len(data)] = data
    pdo_map.update()


class DriveRole(enum.StrEnum):
    """Which drive a node is."""

    C1 = "c1"
    C2 = "c2"
    SINGULATOR = "singulator"


def _var(
    name: str, index: int, subindex: int, data_type: int, default: int, *, access: str = "rw"
) -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.default = default
    var.value = default
    var.access_type = access
    var.pdo_mappable = True
    return var


def _pdo_records(
    od: ObjectDictionary,
    *,
    com_index: int,
    map_index: int,
    cob_id: int,
    event_timer_ms: int,
    mapped: list[tuple[int, int, int]],
    inhibit_100us: int = 0,
    enabled: bool = True,
) -> None:
    com = ODRecord(f"PDO communication 0x{com_index:04X}", com_index)
    com.add_member(_var("Highest sub-index", com_index, 0, datatypes.UNSIGNED8, 5, access="ro"))
    # bit 31 of the COB-ID: the PDO is not valid (CiA 301): the drive does not send it
    valid_bit = 0 if enabled else PDO_NOT_VALID
    com.add_member(_var("COB-ID", com_index, 1, datatypes.UNSIGNED32, cob_id | valid_bit))
    com.add_member(_var("Transmission type", com_index, 2, datatypes.UNSIGNED8, 255))
    if com_index >= 0x1800:
        # TPDOs only: RPDO communication records often stop at sub-index 2 (CiA 301
        # makes 3 and 5 optional there), and writing them aborts.
        com.add_member(_var("Inhibit time", com_index, 3, datatypes.UNSIGNED16, inhibit_100us))
        com.add_member(_var("Event timer", com_index, 5, datatypes.UNSIGNED16, event_timer_ms))
    od.add_object(com)
    mapping = ODRecord(f"PDO mapping 0x{map_index:04X}", map_index)
    mapping.add_member(
        _var("Number of entries", map_index, 0, datatypes.UNSIGNED8, len(mapped), access="rw")
    )
    for sub in range(1, 9):
        value = 0
        if sub <= len(mapped):
            index, subindex, bits = mapped[sub - 1]
            value = index << 16 | subindex << 8 | bits
        mapping.add_member(
            _var(f"Mapping entry {sub}", map_index, sub, datatypes.UNSIGNED32, value)
        )
    od.add_object(mapping)


def build_object_dictionary(
    *, role: DriveRole, node_id: int, event_timer_ms: int, actuals_inhibit_100us: int = 0
) -> ObjectDictionary:
    """The object dictionary the controller assumes for one drive (mapping as above).

    ``actuals_inhibit_100us``: the inhibit time (0x1800+k:3, 100 us units) of the
    conveyors' TPDOs, whose actual values change at every drive cycle while the belt
    runs. The drum's TPDO1 has none: its statusword carries the set-point acknowledge
    the runtime waits for (``can.trigger_ack_timeout_s``), and its position changes only
    while the drum moves. The drum's TPDO2 (0x1801, which drives commonly have) is
    declared not valid: the controller reads nothing from it.
    """
    od = ObjectDictionary()  # type: ignore[no-untyped-call]
    od.node_id = node_id
    for name, index, dtype, default in (
        ("Producer heartbeat time", 0x1017, datatypes.UNSIGNED16, 0),
        ("Controlword", 0x6040, datatypes.UNSIGNED16, 0),
        ("Statusword", 0x6041, datatypes.UNSIGNED16, 0),
        ("Modes of operation", 0x6060, datatypes.INTEGER8, 0),
        ("Modes of operation display", 0x6061, datatypes.INTEGER8, 0),
        ("Position actual value", 0x6064, datatypes.INTEGER32, 0),
        ("Velocity actual value", 0x606C, datatypes.INTEGER32, 0),
        ("Target position", 0x607A, datatypes.INTEGER32, 0),
        ("Profile acceleration", 0x6083, datatypes.UNSIGNED32, 0),
        ("Profile deceleration", 0x6084, datatypes.UNSIGNED32, 0),
        ("Target velocity", 0x60FF, datatypes.INTEGER32, 0),
        ("Error code", 0x603F, datatypes.UNSIGNED16, 0),
    ):
        od.add_object(_var(name, index, 0, dtype, default))
    drum = role is DriveRole.SINGULATOR
    target = (0x607A, 0, 32) if drum else (0x60FF, 0, 32)
    actual = (0x6064, 0, 32) if drum else (0x606C, 0, 32)  # beside the statusword in TPDO1
    _pdo_records(
        od,
        com_index=0x1400,
        map_index=0x1600,
        cob_id=0x200 + node_id,
        event_timer_ms=0,
        mapped=[(0x6040, 0, 16), target],
    )
    _pdo_records(
        od,
        com_index=0x1800,
        map_index=0x1A00,
        cob_id=0x180 + node_id,
        event_timer_ms=event_timer_ms,
        mapped=[(0x6041, 0, 16), actual],
        inhibit_100us=0 if drum else actuals_inhibit_100us,
    )
    _pdo_records(
        od,
        com_index=0x1801,
        map_index=0x1A01,
        cob_id=0x280 + node_id,
        event_timer_ms=event_timer_ms,
        mapped=[] if drum else [(0x6064, 0, 32)],
        inhibit_100us=0 if drum else actuals_inhibit_100us,
        enabled=not drum,
    )
    return od


@dataclass(kw_only=True)
class _Echo:
    """The freshness echo of one drive (see :meth:`DriveBus.command_speeds`).

    ``phase``: None (idle), ``"disable"`` (controlword 0x0007 sent, waiting for the
    statusword to show SWITCHED ON) or ``"enable"`` (0x000F sent, waiting for
    OPERATION ENABLED).  Stamps are the runtime's clock.
    """

    phase: str | None = None
    sent_at_s: float = 0.0
    answered_at_s: float | None = None
    first_half_s: float = 0.0
    round_trip_s: float | None = None
    done_at_s: float | None = None


@dataclass(kw_only=True)
class _DriveState:
    role: DriveRole
    node: BaseNode402
    last_heartbeat_at_s: float | None = None
    emcy_active: list[str] = field(default_factory=list)
    target: int = 0
    set_point_high: bool = False
    last_position_raw: int | None = None
    position_unwrapped: int = 0
    started: bool = False
    state_machine_ready: bool = False
    nmt_state: int | None = None
    nmt_not_operational: int = 0
    rebooted: bool = False
    last_tpdo_at_s: float | None = None
    last_position_at_s: float | None = None
    tpdo1_received: int = 0
    echo: _Echo = field(default_factory=_Echo)


def unwrap_int32(*, previous_raw: int | None, raw: int, accumulated: int) -> int:
    """Continue an INT32 position count across its wrap-around (2**32 counts).

    0x6064 in um wraps after 2147 m, i.e. about 2 h of belt at 0.3 m/s: the controller
    integrates the differences (each taken modulo 2**32 into -2**31..2**31-1) instead.
    """
    if previous_raw is None:
        return raw
    delta = (raw - previous_raw + 2**31) % 2**32 - 2**31
    return accumulated + delta


class DriveBus:
    """The CAN side of the controller: one BaseNode402 master per drive.

    Args:
        config: the ``can`` section.
        singulation: for the finger pitch (position units).
        clock: the runtime's clock: it stamps heartbeats, EMCYs and TPDOs, every wait
            runs on it, and the frames are counted into its traffic.

    All methods raise :class:`~controller.errors.DriveError` on bus or drive errors.
    """

    def __init__(self, *, config: CanConfig, singulation: SingulationConfig, clock: Clock) -> None:
        self._config = config
        self._pitch = singulation.finger_pitch_counts
        self._clock = clock
        self._stop = threading.Event()  # for the clock's waits; never set: they time out
        self._lock = threading.Lock()
        self._arrivals = FrameArrivals()  # the bus's frame stamps on our clock
        self._network: canopen.Network | None = None
        self._drives: dict[DriveRole, _DriveState] = {}

    # -- life cycle -----------------------------------------------------------------

    def open(self) -> None:
        """Connect to the bus and create the node masters (no traffic yet)."""
        cfg = self._config
        kwargs: dict[str, Any] = dict(cfg.options)
        if cfg.bitrate is not None:
            kwargs["bitrate"] = cfg.bitrate
        network = canopen.Network()
        # canopen's notifier reads the bus with a 1 s timeout, and its disconnect joins
        # that thread: every shutdown waited up to a second for a read to time out
        network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
        try:
            network.connect(interface=cfg.interface, channel=cfg.channel, **kwargs)
        except (can.CanError, OSError, ValueError, TypeError) as exc:
            if network.bus is not None:
                network.bus.shutdown()
            raise DriveError(f"cannot open CAN {cfg.interface}:{cfg.channel}: {exc}") from exc
        self._count_traffic(network)
        self._network = network
        for role, node_id in (
            (DriveRole.C1, cfg.c1_node_id),
            (DriveRole.C2, cfg.c2_node_id),
            (DriveRole.SINGULATOR, cfg.singulator_node_id),
        ):
            od = build_object_dictionary(
                role=role,
                node_id=node_id,
                event_timer_ms=cfg.tpdo_event_timer_ms,
                actuals_inhibit_100us=round(cfg.actuals_inhibit_time_ms * 10),
            )
            node = BaseNode402(node_id, od)  # type: ignore[no-untyped-call]
            network.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout_s
            # canopen's own response wait is on its wall clock: ours is on the clock
            node.sdo.read_response = _clocked_read_response(
                node.sdo, clock=self._clock, stop=self._stop
            )
            node.tpdo.read(from_od=True)  # type: ignore[no-untyped-call]
            node.rpdo.read(from_od=True)  # type: ignore[no-untyped-call]
            state = _DriveState(role=role, node=node)
            self._drives[role] = state
            network.subscribe(0x700 + node_id, self._heartbeat_callback(state))
            node.emcy.add_callback(self._emcy_callback(state))

    def _count_traffic(self, network: canopen.Network) -> None:
        """Count the frames sent (the bus wrapped) and taken in (a listener added last)."""
        traffic = self._clock.traffic
        if network.bus is None or network.notifier is None:
            raise DriveError("CAN network not connected: nothing to count on")
        network.bus = _CountingBus(network.bus, traffic)
        network.notifier.listeners.insert(0, _FrameStamp(self._clock))
        network.notifier.add_listener(_TakenCounter(traffic, self._clock))

    def _heartbeat_callback(self, state: _DriveState) -> Callable[[int, bytearray, float], None]:
        def on_heartbeat(can_id: int, data: bytearray, timestamp: float) -> None:
            del can_id, timestamp
            with self._lock:
                state.last_heartbeat_at_s = self._clock.now_s()
                if data:
                    state.nmt_state = data[0] & 0x7F
                    if state.nmt_state == NMT_OPERATIONAL:
                        state.nmt_not_operational = 0
                    else:
                        state.nmt_not_operational += 1
                    if state.nmt_state == NMT_BOOT_UP and state.started:
                        # A boot-up after start: the drive lost its configuration.
                        state.rebooted = True

        return on_heartbeat

    def _tpdo_callback(
        self, state: _DriveState, *, carries_position: bool = False
    ) -> Callable[[Any], None]:
        """Stamps a TPDO's arrival: TPDO1 (statusword) or the position actual's TPDO."""

        def on_tpdo(pdo_map: Any) -> None:
            with self._lock:
                # Dated by the bus's stamp, not by when this thread got to it (a busy
                # host holds the notifier thread back: controller/drive_health.py).
                now_s = self._arrivals.arrival_s(
                    stamp_s=pdo_map.timestamp, receipt_s=self._clock.now_s()
                )
                if carries_position:
                    state.last_position_at_s = now_s
                    return
                state.last_tpdo_at_s = now_s
                state.tpdo1_received += 1
                echo = state.echo
                if echo.phase is None or echo.answered_at_s is not None:
                    return
                try:
                    statusword = int(pdo_map["Statusword"].raw)
                except (KeyError, TypeError, ValueError):
                    return
                wanted = SW_SWITCHED_ON if echo.phase == "disable" else SW_OPERATION_ENABLED
                if statusword & SW_STATE_402_MASK == wanted:
                    echo.answered_at_s = now_s

        return on_tpdo

    def _emcy_callback(self, state: _DriveState) -> Callable[[Any], None]:
        def on_emcy(entry: Any) -> None:
            with self._lock:
                if entry.code == 0:
                    state.emcy_active.clear()
                else:
                    state.emcy_active.append(f"EMCY 0x{entry.code:04X} reg 0x{entry.register:02X}")

        return on_emcy

    def start(self) -> None:
        """Configure and enable every drive (blocking, start-up and recovery only).

        NMT pre-operational, heartbeat producer time, PDO mapping (if configured), mode
        of operation and (conveyors) profile acceleration/deceleration by SDO; NMT
        operational; then the CiA 402 state machine to OPERATION ENABLED.
        """
        for state in self._drives.values():
            self._start_one(state)

    def _start_one(self, state: _DriveState) -> None:
        cfg = self._config
        role = state.role
        node = state.node
        decel_mm_s2 = round(cfg.safe_stop_decel_m_s2 * 1000)
        try:
            node.nmt.state = "PRE-OPERATIONAL"
            node.sdo[0x1017].raw = cfg.heartbeat_producer_ms
            if cfg.configure_pdos:
                node.tpdo.save()  # type: ignore[no-untyped-call]
                node.rpdo.save()  # type: ignore[no-untyped-call]
            mode = MODE_PROFILE_POSITION if role is DriveRole.SINGULATOR else MODE_PROFILE_VELOCITY
            node.sdo[0x6060].raw = mode
            if role is not DriveRole.SINGULATOR:
                # The safe-state ramp; the drum keeps its own profile (its units are the
                # drive's position units, not mm).
                node.sdo[0x6084].raw = decel_mm_s2
                node.sdo[0x6083].raw = round(cfg.profile_accel_m_s2 * 1000)
            if role is DriveRole.SINGULATOR:
                state.target = int(node.sdo[0x6064].raw)
                node.rpdo[1]["Target position"].raw = state.target
            else:
                node.rpdo[1]["Target velocity"].raw = 0
            node.rpdo[1]["Controlword"].raw = 0x0000
            node.nmt.state = "OPERATIONAL"
            if not state.state_machine_ready:
                # Once per node: it subscribes the TPDOs and adds BaseNode402's callback
                # (it keeps the statusword in tpdo_values), which ours replaces (the same
                # values, less CPU), then ours that stamps the arrivals.
                node.setup_402_state_machine(read_pdos=False)  # type: ignore[no-untyped-call]
                _take_tpdo_values(node)
                node.tpdo[1].add_callback(self._tpdo_callback(state))
                if role is not DriveRole.SINGULATOR:
                    node.tpdo[2].add_callback(self._tpdo_callback(state, carries_position=True))
                state.state_machine_ready = True
            # The walk reads the state from the last TPDO1: wait for a fresh one so it
            # does not start from a stale or all-zero ("not ready") statusword.
            self._wait_for_tpdo1(state, since=state.tpdo1_received)
            self._walk_to_enabled(state)
        except (SdoError, RuntimeError, ValueError, can.CanError) as exc:
            raise DriveError(f"{role.value} (node {node.id}): enable failed: {exc}") from exc
        with self._lock:
            state.started = True
            state.rebooted = False
            state.nmt_not_operational = 0
            state.emcy_active.clear()
            if state.last_heartbeat_at_s is None:
                state.last_heartbeat_at_s = self._clock.now_s()

    def close(self) -> None:
        """Disconnect from the bus (stops python-can's notifier thread)."""
        if self._network is not None:
            network, self._network = self._network, None
            try:
                network.disconnect()
            except (can.CanError, OSError) as exc:
                raise DriveError(f"CAN disconnect failed: {exc}") from exc

    # -- poll loop ------------------------------------------------------------------

    def _transmit(self, state: _DriveState) -> None:
        try:
            state.node.rpdo[1].transmit()
        except (can.CanError, OSError) as exc:
            raise DriveError(f"{state.role.value}: RPDO1 transmit failed: {exc}") from exc

    def command_speeds(
        self,
        *,
        c1_speed_m_s: float,
        c2_speed_m_s: float,
        echo: frozenset[str] = frozenset(),
    ) -> None:
        """Send the conveyors' target velocities (m/s -> mm/s INT32) and keep the drum frame.

        Also drops the singulator's new-set-point bit after a trigger.

        ``echo`` names the drives (role values) whose data the core wants shown fresh:
        such a drive is sent "disable operation" (0x0007) until its TPDO1 shows
        SWITCHED ON, then "enable operation" (0x000F) until it shows OPERATION ENABLED;
        each half's round trip (the controlword's transmission to the statusword's
        arrival) is an upper bound of the TPDO1's age.  A drive no longer named is
        re-enabled at once.  Only asked for with the line stopped (the core's safe state).
        """
        with self._lock:
            now_s = self._clock.now_s()
            words = {
                role: self._echo_step(self._drives[role], role.value in echo, now_s)
                for role in DriveRole
            }
        for role, speed in ((DriveRole.C1, c1_speed_m_s), (DriveRole.C2, c2_speed_m_s)):
            state = self._drives[role]
            rpdo = state.node.rpdo[1]
            write_pdo(rpdo, "Controlword", words[role])
            write_pdo(rpdo, "Target velocity", round(speed * 1000.0))
            self._transmit(state)
        drum = self._drives[DriveRole.SINGULATOR]
        if drum.echo.phase is not None:
            drum.set_point_high = False  # no set-point under way in the safe state
            write_pdo(drum.node.rpdo[1], "Controlword", words[DriveRole.SINGULATOR])
            self._transmit(drum)
        elif drum.set_point_high:
            # CiA 402 handshake: bit 4 stays up until the drive acknowledges the set-point
            # (statusword bit 12).  A trigger still unacknowledged after the runtime's
            # repeats is so repeated by the next poll's frame; after the ack bit 4 drops.
            if self.trigger_acknowledged():
                write_pdo(drum.node.rpdo[1], "Controlword", CW_ENABLE_OPERATION)
                drum.set_point_high = False
            self._transmit(drum)

    @staticmethod
    def _echo_step(state: _DriveState, wanted: bool, now_s: float) -> int:
        """Advance one drive's echo (under the lock); returns the controlword to send."""
        echo = state.echo
        if echo.phase == "disable" and echo.answered_at_s is not None:
            echo.first_half_s = echo.answered_at_s - echo.sent_at_s
            echo.phase, echo.sent_at_s, echo.answered_at_s = "enable", now_s, None
        elif echo.phase == "disable" and not wanted:
            # No longer asked for before its answer: back to enabled, nothing measured.
            echo.phase, echo.sent_at_s, echo.answered_at_s = "enable", now_s, None
            echo.first_half_s = math.inf
        elif echo.phase == "enable" and echo.answered_at_s is not None:
            second = echo.answered_at_s - echo.sent_at_s
            if math.isfinite(echo.first_half_s):
                echo.round_trip_s = max(echo.first_half_s, second)
                echo.done_at_s = echo.answered_at_s
            echo.phase, echo.answered_at_s = None, None
        if echo.phase is None and wanted:
            echo.phase, echo.sent_at_s, echo.answered_at_s = "disable", now_s, None
        return CW_DISABLE_OPERATION if echo.phase == "disable" else CW_ENABLE_OPERATION

    def trigger(self) -> None:
        """One finger pitch: target position += pitch with a rising new-set-point bit."""
        drum = self._drives[DriveRole.SINGULATOR]
        drum.target += self._pitch
        self._send_set_point(drum)

    def repeat_trigger(self) -> None:
        """Send the last set-point again (same absolute target, bit 4 low then high).

        For a trigger the drive has not acknowledged: its frame may be lost.  If the
        drive had taken it after all, the repeat asks for the position it is already
        moving to, which changes nothing.
        """
        self._send_set_point(self._drives[DriveRole.SINGULATOR])

    def trigger_acknowledged(self) -> bool:
        """The drum's statusword (TPDO1) shows the set-point acknowledged (bit 12)."""
        return bool(self.statusword(DriveRole.SINGULATOR) & SW_SET_POINT_ACK)

    def _send_set_point(self, drum: _DriveState) -> None:
        rpdo = drum.node.rpdo[1]
        # Two frames: the target with bit 4 low, then bit 4 rising.  A drive may apply
        # a PDO's objects in mapping order (the rig's emulator does), so the edge must
        # not arrive in the same frame as the target it refers to.
        write_pdo(rpdo, "Target position", drum.target)
        write_pdo(rpdo, "Controlword", CW_ENABLE_OPERATION)
        self._transmit(drum)
        write_pdo(rpdo, "Controlword", CW_ENABLE_OPERATION | CW_NEW_SET_POINT)
        self._transmit(drum)
        drum.set_point_high = True

    def actuals(self, role: DriveRole, *, now_s: float) -> DriveActuals:
        """Actual values of one drive at ``now_s`` from its latest TPDOs (SI units).

        The conveyor position is unwrapped across the INT32 limit (see
        :func:`unwrap_int32`) and carried from the TPDO's arrival to ``now_s`` with the
        velocity actual; call once per poll.
        """
        state = self._drives[role]
        values = state.node.tpdo_values
        statusword = self.statusword(role)
        with self._lock:
            heartbeat_at = state.last_heartbeat_at_s
            emcy = list(state.emcy_active)
            rebooted, nmt_state = state.rebooted, state.nmt_state
            tpdo_at = state.last_tpdo_at_s
            position_at = state.last_position_at_s
            echo = state.echo
            pending = (
                now_s - echo.sent_at_s
                if echo.phase is not None and echo.answered_at_s is None
                else None
            )
            age = DataAgeReading(
                tpdo_age_s=self._tpdo_age_s(
                    role, now_s=now_s, tpdo_at=tpdo_at, position_at=position_at
                ),
                echo_round_trip_s=echo.round_trip_s,
                echo_done_at_s=echo.done_at_s,
                echo_pending_s=pending,
            )
            # Two heartbeats in a row: one frame in flight across the NMT start must
            # not count.
            not_operational = state.nmt_not_operational >= NMT_BAD_HEARTBEATS
        fault: str | None = None
        if rebooted:
            fault = "drive rebooted (boot-up after start): configuration lost"
        elif not_operational:
            fault = f"NMT state 0x{nmt_state:02X} in its heartbeat, not operational"
        elif statusword & SW_STATE_MASK in (SW_FAULT, 0x000F):
            fault = f"statusword 0x{statusword:04X} (FAULT)"
        elif emcy:
            fault = ", ".join(emcy)
        heartbeat_ok = heartbeat_at is not None and (
            now_s - heartbeat_at <= self._config.heartbeat_timeout_s
        )
        received = 0.0
        if role is DriveRole.SINGULATOR:
            # The drum's units are not metres: its actual values stay in counts
            # (singulator_position_counts); here only its health matters.
            velocity, position = 0.0, 0.0
        else:
            raw = int(values.get(0x6064, 0))
            state.position_unwrapped = unwrap_int32(
                previous_raw=state.last_position_raw,
                raw=raw,
                accumulated=state.position_unwrapped,
            )
            state.last_position_raw = raw
            velocity = values.get(0x606C, 0) / 1000.0
            position = received = state.position_unwrapped / 1e6
            if position_at is not None:
                # TPDO2 is up to its event timer old (10 ms: 12 mm at 1.2 m/s), and its
                # age varies from poll to poll.  Carry the position from its arrival to
                # the instant asked for with the velocity actual, no further than the
                # staleness limit (an older TPDO is a fault anyway).  A position that
                # arrived after that instant (during a slow Modbus read, whose middle
                # is the poll's instant) is carried back to it: seen here 7 ms late at
                # 0.46 m/s, 3 mm of belt ahead of the edges read.
                limit_s = self._config.tpdo_timeout_s
                age_s = min(max(now_s - position_at, -limit_s), limit_s)
                position += velocity * age_s
        return DriveActuals(
            velocity_m_s=velocity,
            position_m=position,
            fault=fault,
            heartbeat_ok=heartbeat_ok,
            age=age,
            position_received_m=received,
            position_received_at_s=position_at,
        )

    @staticmethod
    def _tpdo_age_s(
        role: DriveRole, *, now_s: float, tpdo_at: float | None, position_at: float | None
    ) -> float | None:
        """Time since the older of the drive's TPDOs arrived (TPDO1; and TPDO2, the
        position, of a conveyor); None before both have arrived once."""
        stamps = [tpdo_at] if role is DriveRole.SINGULATOR else [tpdo_at, position_at]
        if any(stamp is None for stamp in stamps):
            return None
        return max(now_s - stamp for stamp in stamps if stamp is not None)

    def statusword(self, role: DriveRole) -> int:
        """The drive's last statusword (0x6041) from its TPDO1."""
        return int(self._drives[role].node.tpdo_values.get(0x6041, 0))

    def singulator_position_counts(self) -> int:
        """The drum's position actual (0x6064) in its own position units."""
        return int(self._drives[DriveRole.SINGULATOR].node.tpdo_values.get(0x6064, 0))

    def singulator_target_counts(self) -> int:
        """The drum's last commanded target position (0x607A) in its position units."""
        return self._drives[DriveRole.SINGULATOR].target

    def reset_faults(self) -> None:
        """Fault reset (controlword bit 7 rising) and re-enable every drive.

        A drive that rebooted (boot-up frame after start) or whose heartbeat shows it
        not OPERATIONAL is configured and enabled from scratch instead.  A drive that
        sent an EMCY whose last TPDO1 does not show a fault yet is judged by a fresh
        TPDO1 first (the EMCY may arrive before the TPDO that shows FAULT).

        Blocking (the CiA 402 walk, each step on the clock), used only from the safe
        state.  canopen's ``reset_from_fault`` is not used: it first waits its whole
        timeout for the fault to clear before it sends the rising edge (its own FIXME),
        on its own wall clock.
        """
        for state in self._drives.values():
            with self._lock:
                had_emcy = bool(state.emcy_active)
                state.emcy_active.clear()
                restart = state.rebooted or state.nmt_not_operational >= NMT_BAD_HEARTBEATS
            if restart or not state.started:
                self._start_one(state)
                continue
            seen = state_402(self.statusword(state.role))
            if seen is State402.OPERATION_ENABLED and not had_emcy:
                continue
            node = state.node
            try:
                if state.role is DriveRole.SINGULATOR:
                    node.rpdo[1]["Target position"].raw = state.target
                else:
                    node.rpdo[1]["Target velocity"].raw = 0
                if had_emcy and seen not in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
                    self._wait_for_tpdo1(state, since=state.tpdo1_received)
                self._walk_to_enabled(state)
            except (SdoError, RuntimeError, ValueError, can.CanError) as exc:
                raise DriveError(f"{state.role.value}: fault reset failed: {exc}") from exc

    # -- the CiA 402 walk, on the clock ---------------------------------------------

    def _wait_on_clock(self, done: Callable[[], bool], *, timeout_s: float) -> bool:
        """Poll ``done`` every ``STATE_POLL_S`` on the clock for up to ``timeout_s``."""
        deadline_s = self._clock.now_s() + timeout_s
        while not done():
            now_s = self._clock.now_s()
            if now_s >= deadline_s or not self._clock.sleep_until(
                min(deadline_s, now_s + STATE_POLL_S), self._stop
            ):
                return done()
        return True

    def _wait_for_tpdo1(self, state: _DriveState, *, since: int) -> None:
        """Wait for a TPDO1 after the ``since``-th (within ``can.enable_timeout_s``)."""
        timeout_s = self._config.enable_timeout_s
        if not self._wait_on_clock(lambda: state.tpdo1_received > since, timeout_s=timeout_s):
            raise DriveError(
                f"{state.role.value} (node {state.node.id}): no TPDO1 received within {timeout_s} s"
            )

    def _walk_to_enabled(self, state: _DriveState) -> None:
        """CiA 402 from the statusword's state to OPERATION ENABLED.

        In each state the controlwords of :data:`WALK_COMMANDS` go out by RPDO1, then
        the walk waits on the clock for the statusword to show another state, at most
        ``can.enable_timeout_s`` (a TPDO1 sent before the drive took the command shows
        the old state and does not end the wait); from there it goes on.

        Raises:
            DriveError: a step timed out (naming the state the drive stayed in), an
                unknown statusword, or no OPERATION ENABLED after ``MAX_WALK_STEPS``.
        """
        where = f"{state.role.value} (node {state.node.id})"
        seen = state_402(self.statusword(state.role))
        path = [seen.value]
        for _ in range(MAX_WALK_STEPS):
            if seen is State402.OPERATION_ENABLED:
                return
            commands = WALK_COMMANDS.get(seen)
            if commands is None:
                raise DriveError(
                    f"{where}: statusword 0x{self.statusword(state.role):04X} shows no "
                    "CiA 402 state; cannot enable"
                )
            for controlword in commands:
                state.node.rpdo[1]["Controlword"].raw = controlword
                self._transmit(state)
            seen = self._wait_for_change(state, from_state=seen, commands=commands)
            path.append(seen.value)
        raise DriveError(
            f"{where}: no OPERATION ENABLED after {MAX_WALK_STEPS} CiA 402 steps: "
            + " -> ".join(path)
        )

    def _wait_for_change(
        self, state: _DriveState, *, from_state: State402, commands: tuple[int, ...]
    ) -> State402:
        """The state the statusword shows once it leaves ``from_state``."""
        timeout_s = self._config.enable_timeout_s
        if not self._wait_on_clock(
            lambda: state_402(self.statusword(state.role)) is not from_state,
            timeout_s=timeout_s,
        ):
            sent = ", ".join(f"0x{cw:04X}" for cw in commands) or "nothing (automatic)"
            raise DriveError(
                f"{state.role.value} (node {state.node.id}): still {from_state.value} "
                f"(statusword 0x{self.statusword(state.role):04X}) {timeout_s} s after "
                f"controlword {sent}"
            )
        return state_402(self.statusword(state.role))
