"""The CiA 402 drive node: NMT, SDO server hooks, PDO timing, EMCY and fault injection.

Each drive is a canopen ``LocalNode`` built from an EDS kept in ``emulators/canbus/eds/``
(which drive is which: :mod:`emulators.canbus.drive_roster`), composed of its own CiA 402
state machine (:mod:`emulators.canbus.cia402_state_machine`; canopen has the master side
only) and a motion profile (:mod:`emulators.canbus.motion_profile`). Objects and
units (docs/architecture.md "CAN", docs/hardware.md "Drives on CAN"; the EDS files list them all):

- conveyors, profile velocity (0x6060 = 3): 0x60FF target velocity and 0x606C velocity
  actual in mm/s (INT32), 0x6064 position actual in um (INT32); 0x607F max profile
  velocity, 0x6083/0x6084 profile acceleration/deceleration, 0x6085 quick stop
  deceleration, all mm/s or mm/s^2.
- singulator, profile position (0x6060 = 1): position unit 0.001 rad (mrad), velocity
  mrad/s, acceleration mrad/s^2. 0x607A target position; one trigger is one new set-point
  (controlword bit 4 rising) of one finger pitch, 0x2000 (mrad per finger, default 1571
  = a 4-finger drum). Bit 6 of the controlword makes the set-point relative to the last
  target. 0x6081 profile velocity, 0x607F max profile velocity, 0x6083/0x6084/0x6085,
  0x6065 following error window (mrad) and 0x6066 time out (ms); 0x2001 counts the
  accepted set-points.
- PDOs (defaults of the EDS): RPDO1 0x200+n = controlword (0x6060 by SDO); RPDO2
  0x300+n = target velocity (conveyor) or target position (singulator); TPDO1 0x180+n =
  statusword + modes display, type 255: on its event timer (10 ms, so BaseNode402's
  periodic-TPDO waits never time out) and at once when its content changes (after the
  inhibit time); TPDO2 0x280+n = velocity actual + position actual, type 254: on its
  event timer only. Types 1..240 go out on SYNC.
- heartbeat producer 0x1017 (100 ms), NMT (boot-up, then PRE-OPERATIONAL; PDOs only in
  OPERATIONAL), SDO server, EMCY 0x80+n on faults (0x2310 overcurrent, 0x8611 following
  error; 0x0000 on reset), 0x603F error code and 0x1001 error register.
- emulator-only 0x2100 "fault injection" (U8): 1 overcurrent trip, 2 following-error trip,
  3 frozen velocity actual, 4 heartbeat stops, 0 clears 3 and 4. Trips stay until a
  fault reset. The rig's fault scheduler calls :meth:`Cia402Drive.inject_fault` instead.

Threads: canopen and python-can deliver frames on a reader thread.
:class:`~emulators.canbus.drive_host.DriveHost` is the one seam: it gives python-can's
``Notifier`` the asyncio loop, so every frame is handled in the loop thread, where the
ticker also runs; the drive code is single-threaded. The drive never reads
``time.monotonic()``: it is given a :class:`~common.clock.Clock`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
from collections.abc import Mapping
from enum import Enum, IntEnum
from pathlib import Path
from typing import Any

import canopen
from canopen import SdoAbortedError

from common.clock import Clock
from emulators.canbus.cia402_state_machine import (
    CW_HALT,
    CW_NEW_SET_POINT,
    CW_RELATIVE,
    SW_INTERNAL_LIMIT,
    SW_REMOTE,
    Cia402StateMachine,
    Cia402TransitionError,
    DriveError,
    State402,
    decode_controlword,
)
from emulators.canbus.drive_port import PlantPort
from emulators.canbus.drive_roster import RIG_DRIVES, DriveConfig, DriveKind
from emulators.canbus.motion_profile import (
    MotionProfile,
    ProfileLimits,
    clamp_int32,
    wrap_int32,
)

log = logging.getLogger(__name__)

S = State402

# SDO abort codes (CiA 301 table 22).
ABORT_READ_ONLY = 0x06010002
ABORT_NOT_IN_OD = 0x06020000
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_HIGH = 0x06090031
ABORT_VALUE_TOO_LOW = 0x06090032

# EMCY error codes (CiA 301 / CiA 402) and error register bits (0x1001, CiA 301).
EMCY_OVERCURRENT = 0x2310
EMCY_FOLLOWING_ERROR = 0x8611
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_CURRENT = 0x02
ERROR_REGISTER_PROFILE = 0x20

# Timers (heartbeat, event timer, inhibit) fire when due within 1 us: tick instants are
# sums of floats, and 0.1 s after 100.0 s must not slip a whole tick for a rounding bit.
TIMER_EPSILON_S = 1e-6

# Objects the drive keeps in its own parameter store (read from the EDS defaults, then
# as written): heartbeat 0x1017, quick stop option 0x605A, and the profile's 0x607F,
# 0x6081, 0x6083, 0x6084, 0x6085, 0x6065, 0x6066 (those the EDS has).
_PARAMETERS = (0x1017, 0x605A, 0x607F, 0x6081, 0x6083, 0x6084, 0x6085, 0x6065, 0x6066)
_PROFILE_PARAMETERS = frozenset({0x607F, 0x6081, 0x6083, 0x6084, 0x6085, 0x6065, 0x6066})
_FINGER_PITCH = 0x2000  # singulator only; stored, read by the controller


class NmtState(IntEnum):
    """CANopen NMT states as the heartbeat reports them (CiA 301)."""

    INITIALISING = 0
    STOPPED = 4
    OPERATIONAL = 5
    PRE_OPERATIONAL = 127


class DriveFault(Enum):
    """Faults the rig can switch on in a drive (0x2100 values in brackets)."""

    OVERCURRENT_TRIP = 1
    FOLLOWING_ERROR_TRIP = 2
    FROZEN_VELOCITY_ACTUAL = 3
    HEARTBEAT_STOP = 4


def profile_limits(params: Mapping[int, int]) -> ProfileLimits:
    """The profile's limits from the parameter store (index -> value, drive units; 0x6066
    in ms). 0x6081, 0x6065 and 0x6066 are optional (the conveyor EDS has none of them)."""
    window = params.get(0x6065)
    timeout_ms = params.get(0x6066)
    profile_velocity = params.get(0x6081)
    return ProfileLimits(
        max_velocity=float(params[0x607F]),
        acceleration=float(params[0x6083]),
        deceleration=float(params[0x6084]),
        quick_stop_deceleration=float(params[0x6085]),
        profile_velocity=None if profile_velocity is None else float(profile_velocity),
        following_error_window=window,
        following_error_timeout_s=None if timeout_ms is None else timeout_ms / 1000.0,
    )


def _local_node(*, node_id: int, eds_path: Path) -> Any:
    """canopen's ``LocalNode`` from an EDS, typed Any.

    canopen's annotations are partial (untyped callbacks, Optional PDO maps, union OD
    entries); the drive talks to the library's node only through this attribute.
    """
    return canopen.LocalNode(node_id, str(eds_path))


class _Tpdo:
    """Transmission state of one TPDO, from the local OD (0x1800+k / 0x1A00+k).

    ``slices``: each mapped object's (index, subindex, OD entry, first byte)
    when every one of them lies on whole bytes (then :meth:`Cia402Drive._fill` writes
    the bytes canopen's ``PdoVariable.set_data`` would, without its per-call lookups);
    None when one does not (canopen's path then)."""

    def __init__(self, pdo_map: Any) -> None:
        self.map = pdo_map
        self.last_sent_at_s = -math.inf
        self.last_data: bytes | None = None
        self.sync_count = 0
        self.slices: list[tuple[int, int, Any, int]] | None = []
        for variable in pdo_map:
            if variable.offset % 8 or variable.length % 8:
                self.slices = None
                break
            self.slices.append(
                (variable.index, variable.subindex, variable.od, variable.offset // 8)
            )


class Cia402Drive:
    """One CiA 402 drive emulator on a canopen ``Network``.

    Create it, :meth:`attach` it to a network, :meth:`start` it (boot-up), then call
    :meth:`tick` regularly (every 1-5 ms) from the thread that also delivers the
    network's frames (see :class:`~emulators.canbus.drive_host.DriveHost`).
    """

    def __init__(self, *, config: DriveConfig, plant: PlantPort, clock: Clock) -> None:
        self.config = config
        self.plant = plant
        self.clock = clock
        self.node = _local_node(node_id=config.node_id, eds_path=config.eds_path)
        self.machine = Cia402StateMachine()
        self.nmt_state = NmtState.INITIALISING
        self.refused_commands: list[str] = []
        self._params: dict[int, int] = {}
        for index in _PARAMETERS:
            if index in self.node.object_dictionary:
                self._params[index] = int(self.node.object_dictionary[index].default)
        if config.kind is DriveKind.SINGULATOR:
            self._params[_FINGER_PITCH] = int(self.node.object_dictionary[_FINGER_PITCH].default)
        self.machine.quick_stop_option_code = self._params[0x605A]
        self.profile = MotionProfile(mode=config.mode, limits=profile_limits(self._params))
        self._controlword = 0
        self._mode = config.mode
        self._velocity_actual = 0  # 0x606C
        self._position_actual = 0  # 0x6064
        self._position_actual_exact = 0.0
        self._error_code = 0  # 0x603F
        self._error_register = 0  # 0x1001
        self._frozen_velocity = False
        self._heartbeat_stopped = False
        self._last_tick_s: float | None = None
        self._last_heartbeat_s = -math.inf
        self._pdo_dirty = False
        self._tpdos: list[_Tpdo] = []
        self._rpdo_maps: list[Any] = []
        self._network: canopen.Network | None = None
        self.node.add_read_callback(self._on_sdo_read)
        self.node.add_write_callback(self._on_sdo_write)
        # canopen workaround: NmtSlave runs the heartbeat on python-can periodic-send
        # threads (outside the loop and the injected clock) and leaves a node that got
        # "reset" in INITIALISING. This drive keeps NMT and heartbeat itself (see _on_nmt).
        self.node._write_callbacks.remove(self.node.nmt.on_write)

    # --- wiring ------------------------------------------------------------------------

    def attach(self, network: canopen.Network) -> None:
        """Join ``network`` (subscribes SDO, NMT, SYNC and the RPDOs)."""
        network.add_node(self.node)
        network.unsubscribe(0, self.node.nmt.on_command)  # see the workaround in __init__
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x80, self._on_sync)
        self._network = network
        self._read_pdo_config()

    def detach(self) -> None:
        """Leave the network (the drive stops transmitting)."""
        network = self._network
        if network is None:
            return
        for pdo_map in self._rpdo_maps:
            with contextlib.suppress(KeyError, ValueError):
                network.unsubscribe(pdo_map.cob_id, pdo_map.on_message)
        with contextlib.suppress(KeyError, ValueError):
            network.unsubscribe(0, self._on_nmt)
        with contextlib.suppress(KeyError, ValueError):
            network.unsubscribe(0x80, self._on_sync)
        network.subscribe(0, self.node.nmt.on_command)  # remove_network() unsubscribes it
        self.node.remove_network()
        network.nodes.pop(self.config.node_id, None)
        self._network = None

    def start(self) -> None:
        """Power up: self-test (transition 1), boot-up frame, NMT PRE-OPERATIONAL."""
        now_s = self.clock.now_s()
        self.plant.advance_to(t_s=now_s)
        self._read_actuals(now_s=now_s, dt_s=0.0)
        self.machine.reset()
        self._boot(now_s=now_s)

    def _send(self, cob_id: int, data: bytes) -> None:
        if self._network is None:
            raise DriveError(f"drive {self.config.name} is not attached to a network")
        self._network.send_message(cob_id, data)

    def _boot(self, *, now_s: float) -> None:
        self.nmt_state = NmtState.INITIALISING
        self._send(0x700 + self.config.node_id, bytes([0]))
        self.nmt_state = NmtState.PRE_OPERATIONAL
        self._last_heartbeat_s = now_s

    def _read_pdo_config(self) -> None:
        self.node.tpdo.read()
        self.node.rpdo.read()
        self._tpdos = [_Tpdo(pdo_map) for pdo_map in self.node.tpdo.map.values() if pdo_map.enabled]
        self._rpdo_maps = [pdo_map for pdo_map in self.node.rpdo.map.values() if pdo_map.enabled]
        for pdo_map in self._rpdo_maps:
            if self._on_rpdo not in pdo_map.callbacks:
                pdo_map.add_callback(self._on_rpdo)
        self._pdo_dirty = False

    # --- faults ------------------------------------------------------------------------

    def inject_fault(self, fault: DriveFault) -> None:
        """Switch ``fault`` on now. Trips stay until a fault reset; the others until
        :meth:`clear_fault`."""
        now_s = self.clock.now_s()
        if fault is DriveFault.OVERCURRENT_TRIP:
            self._trip(
                code=EMCY_OVERCURRENT,
                register=ERROR_REGISTER_GENERIC | ERROR_REGISTER_CURRENT,
                now_s=now_s,
            )
        elif fault is DriveFault.FOLLOWING_ERROR_TRIP:
            self._trip(
                code=EMCY_FOLLOWING_ERROR,
                register=ERROR_REGISTER_GENERIC | ERROR_REGISTER_PROFILE,
                now_s=now_s,
            )
        elif fault is DriveFault.FROZEN_VELOCITY_ACTUAL:
            self._frozen_velocity = True
        else:
            self._heartbeat_stopped = True
        log.info("drive %s: fault %s injected", self.config.name, fault.name)

    def clear_fault(self, fault: DriveFault) -> None:
        """Switch a frozen velocity actual or a stopped heartbeat off again.

        Raises:
            DriveError: ``fault`` is a trip; those clear only with a controlword fault reset.
        """
        if fault is DriveFault.FROZEN_VELOCITY_ACTUAL:
            self._frozen_velocity = False
        elif fault is DriveFault.HEARTBEAT_STOP:
            self._heartbeat_stopped = False
            self._last_heartbeat_s = -math.inf
        else:
            raise DriveError(f"{fault.name} is cleared by a fault reset (controlword bit 7)")

    def _trip(self, *, code: int, register: int, now_s: float) -> None:
        if self.machine.state in (S.FAULT_REACTION_ACTIVE, S.FAULT):
            return
        self._error_code = code
        self._error_register = register
        self.machine.fault()
        if code == EMCY_OVERCURRENT:
            # An overcurrent trip switches the power stage off at once: the axis coasts.
            self.profile.cut_velocity_demand()
        self._command_plant(now_s=now_s)
        self.node.emcy.send(code, register, b"")
        log.warning("drive %s: trip 0x%04X", self.config.name, code)
        self._after_change(now_s=now_s)

    # --- frames (called in the loop thread) ---------------------------------------------

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.config.node_id):
            return
        now_s = self.clock.now_s()
        command = data[0]
        if command == 1:
            self.nmt_state = NmtState.OPERATIONAL
        elif command == 2:
            self.nmt_state = NmtState.STOPPED
        elif command == 128:
            self.nmt_state = NmtState.PRE_OPERATIONAL
        elif command == 129:  # reset node: the application restarts too
            self.plant.advance_to(t_s=now_s)
            self.machine.reset()
            self._controlword = 0
            self.profile.target_velocity = 0
            self.profile.cut_velocity_demand()
            self._error_code = 0
            self._error_register = 0
            self._frozen_velocity = False
            self._heartbeat_stopped = False
            self._command_plant(now_s=now_s)
            self._boot(now_s=now_s)
        elif command == 130:  # reset communication
            self._boot(now_s=now_s)
        else:
            log.info("drive %s: unknown NMT command %d ignored", self.config.name, command)

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.nmt_state is not NmtState.OPERATIONAL:
            return
        for tpdo in self._tpdos:
            trans_type = tpdo.map.trans_type
            if trans_type is not None and 1 <= trans_type <= 240:
                tpdo.sync_count += 1
                if tpdo.sync_count >= trans_type:
                    tpdo.sync_count = 0
                    self._transmit(tpdo, now_s=self.clock.now_s())

    def _on_rpdo(self, pdo_map: Any) -> None:
        if self.nmt_state is not NmtState.OPERATIONAL or not pdo_map.enabled:
            return
        for variable in pdo_map:
            # set_data runs the same write callback an SDO download does.
            try:
                self.node.set_data(variable.index, variable.subindex, variable.get_data())
            except SdoAbortedError as exc:
                # A PDO has no answer: a real drive ignores the value (and so does this one).
                log.info(
                    "drive %s: RPDO value for 0x%04X ignored (abort 0x%08X)",
                    self.config.name,
                    variable.index,
                    exc.code,
                )

    def _on_sdo_read(self, *, index: int, subindex: int, od: Any) -> int | None:
        """The live value of a dynamic object, or None to let canopen use its data store."""
        if index == 0x6041:
            return self.statusword
        if index in (0x6061, 0x6060):
            return self._mode
        if index == 0x6064:
            return self._position_actual
        if index == 0x606C:
            return self._velocity_actual
        if index == 0x603F:
            return self._error_code
        if index == 0x1001:
            return self._error_register
        if index == 0x60F4:
            return self.profile.following_error
        if index == 0x6040:
            return self._controlword
        if index == 0x2001 and self.config.kind is DriveKind.SINGULATOR:
            return self.profile.set_points_accepted
        return None

    def _on_sdo_write(self, *, index: int, subindex: int, od: Any, data: bytes) -> None:
        """Check range and apply a write (SDO download or RPDO); raises SdoAbortedError."""
        value = od.decode_raw(data)
        if isinstance(value, int):
            if od.max is not None and value > od.max:
                raise SdoAbortedError(ABORT_VALUE_TOO_HIGH)
            if od.min is not None and value < od.min:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
        now_s = self.clock.now_s()
        # Time contract: the plant is at the frame's instant before the frame is applied.
        self.plant.advance_to(t_s=now_s)
        if index == 0x6040:
            self._on_controlword(int(value), now_s=now_s)
        elif index == 0x6060:
            # The drive's one profile mode, or 0 "no mode" (the axis then stands still).
            if value not in (0, self.config.mode):
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self._mode = int(value)
        elif index == 0x60FF:
            self.profile.target_velocity = int(value)
        elif index == 0x607A:
            self.profile.write_target_position(int(value))
        elif index == 0x2100:
            self._on_fault_injection(int(value))
        elif 0x1400 <= index <= 0x1BFF:
            self._pdo_dirty = True  # re-read once the write is stored
        elif index in self._params or index == _FINGER_PITCH:
            self._params[index] = int(value)
            if index == 0x605A:
                self.machine.quick_stop_option_code = int(value)
            elif index in _PROFILE_PARAMETERS:
                self.profile.limits = profile_limits(self._params)
        self._after_change(now_s=now_s)

    def _on_fault_injection(self, value: int) -> None:
        if value == 0:
            self.clear_fault(DriveFault.FROZEN_VELOCITY_ACTUAL)
            self.clear_fault(DriveFault.HEARTBEAT_STOP)
        else:
            self.inject_fault(DriveFault(value))

    def _on_controlword(self, controlword: int, *, now_s: float) -> None:
        previous, self._controlword = self._controlword, controlword
        command = decode_controlword(controlword=controlword, previous=previous)
        if command is not None:
            was_faulted = self.machine.state is S.FAULT
            try:
                self.machine.command(command)
            except Cia402TransitionError as exc:
                self.refused_commands.append(str(exc))
                log.info("drive %s: refused: %s", self.config.name, exc)
            if was_faulted and self.machine.state is not S.FAULT:
                self._error_code = 0
                self._error_register = 0
                self.node.emcy.reset()
        if self.machine.state is not S.OPERATION_ENABLED:
            self._settle_disabled()
        elif (
            self.config.kind is DriveKind.SINGULATOR
            and controlword & CW_NEW_SET_POINT
            and not previous & CW_NEW_SET_POINT
        ):
            self.profile.accept_set_point(relative=bool(controlword & CW_RELATIVE))
        self._command_plant(now_s=now_s)

    def _settle_disabled(self) -> None:
        state = self.machine.state
        if state in (S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE):
            return  # they ramp down in tick()
        self.profile.hold(position=self._position_actual_exact)

    # --- the control loop ------------------------------------------------------------

    def tick(self) -> None:
        """Advance profile, plant I/O, supervision, TPDOs and heartbeat to now."""
        now_s = self.clock.now_s()
        dt_s = 0.0 if self._last_tick_s is None else max(0.0, now_s - self._last_tick_s)
        self._last_tick_s = now_s
        self.profile.close_latch()
        if self._pdo_dirty:
            self._read_pdo_config()
        self.plant.advance_to(t_s=now_s)
        self._read_actuals(now_s=now_s, dt_s=dt_s)
        self._profile(dt_s=dt_s, now_s=now_s)
        self._command_plant(now_s=now_s)
        self._transmit_due(now_s=now_s, changed_only=False)
        heartbeat_ms = self._params[0x1017]
        if (
            heartbeat_ms > 0
            and not self._heartbeat_stopped
            and now_s - self._last_heartbeat_s >= heartbeat_ms / 1000.0 - TIMER_EPSILON_S
        ):
            self._last_heartbeat_s = now_s
            self._send(0x700 + self.config.node_id, bytes([int(self.nmt_state)]))

    def _read_actuals(self, *, now_s: float, dt_s: float) -> None:
        axis = self.config.axis
        speed_si: float | None = None
        if axis.speed_output is not None:
            speed_si = self.plant.get_output(name=axis.speed_output)
        if axis.position_output is not None:
            position_si = self.plant.get_output(name=axis.position_output)
            if speed_si is None:
                previous = self._position_actual_exact * self.config.position_unit_si
                speed_si = (position_si - previous) / dt_s if dt_s > 0.0 else 0.0
        else:
            # No position truth from the plant: integrate the speed (trapezoid).
            previous_speed_si = self._velocity_actual * self.config.velocity_unit_si
            position_si = (
                self._position_actual_exact * self.config.position_unit_si
                + 0.5 * ((speed_si or 0.0) + previous_speed_si) * dt_s
            )
        self._position_actual_exact = position_si / self.config.position_unit_si
        self._position_actual = wrap_int32(self._position_actual_exact)
        if not self._frozen_velocity:
            self._velocity_actual = clamp_int32((speed_si or 0.0) / self.config.velocity_unit_si)

    def _profile(self, *, dt_s: float, now_s: float) -> None:
        state = self.machine.state
        if state in (S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE):
            if self.profile.stop(dt_s=dt_s):
                if state is S.FAULT_REACTION_ACTIVE:
                    self.machine.fault_reaction_done()
                else:
                    self.machine.quick_stop_done()
                self._settle_disabled()
            return
        if state is not S.OPERATION_ENABLED or self._mode != self.config.mode:
            self._settle_disabled()
            return
        timed_out = self.profile.move(
            dt_s=dt_s,
            now_s=now_s,
            position_actual=self._position_actual_exact,
            halt=bool(self._controlword & CW_HALT),
        )
        if timed_out:
            self._trip(
                code=EMCY_FOLLOWING_ERROR,
                register=ERROR_REGISTER_GENERIC | ERROR_REGISTER_PROFILE,
                now_s=now_s,
            )

    def _command_plant(self, *, now_s: float) -> None:
        command = self.profile.velocity_command(
            position_actual=self._position_actual_exact,
            enabled=self.machine.state is S.OPERATION_ENABLED,
        )
        self.plant.set_input(
            name=self.config.axis.speed_cmd_input, value=command * self.config.velocity_unit_si
        )

    @property
    def state(self) -> State402:
        """The CiA 402 state."""
        return self.machine.state

    @property
    def statusword(self) -> int:
        """0x6041 as the drive reports it now (state bits, remote, internal limit, and
        the mode's bits while OPERATION ENABLED: see :meth:`MotionProfile.status_bits`)."""
        state = self.machine.state
        word = state.statusword_bits | SW_REMOTE
        if self.profile.internal_limit:
            word |= SW_INTERNAL_LIMIT
        if state is S.OPERATION_ENABLED:
            word |= self.profile.status_bits(
                velocity_actual=self._velocity_actual,
                position_actual=self._position_actual_exact,
                new_set_point=bool(self._controlword & CW_NEW_SET_POINT),
            )
        return word

    @property
    def target_position(self) -> float:
        """The set-point being moved to (singulator), drive units."""
        return self.profile.target_position

    @property
    def set_points_accepted(self) -> int:
        """Set-points taken since power-up (0x2001 on the singulator)."""
        return self.profile.set_points_accepted

    # --- TPDOs ---------------------------------------------------------------------

    def _after_change(self, *, now_s: float) -> None:
        if self._network is not None:
            self._transmit_due(now_s=now_s, changed_only=True)

    def _transmit_due(self, *, now_s: float, changed_only: bool) -> None:
        if self.nmt_state is not NmtState.OPERATIONAL:
            return
        for tpdo in self._tpdos:
            pdo_map = tpdo.map
            trans_type = pdo_map.trans_type
            if trans_type is None or trans_type < 254:
                continue
            inhibit_s = (pdo_map.inhibit_time or 0) / 10_000.0  # 100 us units
            if now_s - tpdo.last_sent_at_s < inhibit_s - TIMER_EPSILON_S:
                continue
            timer_s = (pdo_map.event_timer or 0) / 1000.0
            timer_due = (
                not changed_only
                and timer_s > 0.0
                and now_s - tpdo.last_sent_at_s >= timer_s - TIMER_EPSILON_S
            )
            # Type 255 (device profile): timer and change of content; 254: timer only,
            # so its content is not even read between timer instants.
            if not timer_due and trans_type != 255:
                continue
            data = self._fill(tpdo)
            if timer_due or data != tpdo.last_data:
                self._transmit(tpdo, now_s=now_s, data=data)

    def _fill(self, tpdo: _Tpdo) -> bytes:
        """The TPDO's content now (also left in its map's ``data``, as canopen's fill
        leaves it). For byte-aligned mappings it is built here: for each object the live
        value this drive reports (:meth:`_on_sdo_read`, the node's only read callback)
        encoded by its OD entry, or the node's stored data, put at its bytes, which is
        what ``LocalNode.get_data`` and ``PdoVariable.set_data`` do (tests/canbus/
        test_drive.py compares the two); once per tick per TPDO, canopen's own path cost
        a third of a drive tick."""
        slices = tpdo.slices
        if slices is None or self.node._read_callbacks != [self._on_sdo_read]:
            return self._fill_by_canopen(tpdo)
        data = tpdo.map.data
        for index, subindex, od, start in slices:
            value = self._on_sdo_read(index=index, subindex=subindex, od=od)
            raw = self.node.get_data(index, subindex) if value is None else od.encode_raw(value)
            data[start : start + len(raw)] = raw
        tpdo.map.update()  # what set_data ends with (a periodic task's data; none here)
        return bytes(data)

    def _fill_by_canopen(self, tpdo: _Tpdo) -> bytes:
        """The TPDO's content through canopen's own calls (any mapping)."""
        for variable in tpdo.map:
            variable.set_data(self.node.get_data(variable.index, variable.subindex))
        return bytes(tpdo.map.data)

    def _transmit(self, tpdo: _Tpdo, *, now_s: float, data: bytes | None = None) -> None:
        payload = self._fill(tpdo) if data is None else data
        tpdo.last_data = payload
        tpdo.last_sent_at_s = now_s
        self._send(tpdo.map.cob_id, payload)


def build_rig_drives(*, plant: PlantPort, clock: Clock) -> list[Cia402Drive]:
    """The three drives of docs/architecture.md (nodes 1, 2, 3) on one plant."""
    return [Cia402Drive(config=config, plant=plant, clock=clock) for config in RIG_DRIVES]


def emcy_payload(*, code: int, register: int) -> bytes:
    """An EMCY frame's data (CiA 301: u16 LE code, error register, 5 zero bytes)."""
    return struct.pack("<HB5s", code, register, b"")
