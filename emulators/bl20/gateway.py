"""Turck BL20-PG-EN gateway: register map and behaviour, as a pure device model.

No sockets and no clock: every call takes the instant (``at_s`` / ``now_s``, seconds on
the rig's monotonic clock). :mod:`emulators.bl20.modbus_server` puts it on the wire.

Register map: :data:`emulators.bl20.register_map.REGISTER_MAP` declares every register
and area with its access and confidence mark; the gateway serves those rows and no other
address, and dispatches each row's reads and writes by the row's name.

Coils (FC 1, 5, 15) address the bits of the packed output image, coil n = bit n % 16 of
0x0800 + n // 16; discrete inputs (FC 2) the bits of the packed input image [A]. FC 3 and
FC 4 read the same register space [A]. An address outside the map, or a write to a
read-only register, raises :class:`Bl20ModbusError` with exception 02; registers inside a
block that hold nothing read 0 and ignore writes [A].

Watchdog [A]: with a preset > 0, the outputs drop to 0 when no request arrives within the
preset; the next request re-arms it and later output writes take effect again [I: no
latch]. Reboot (the "offline" protocol fault): outputs 0, written parameters fall back to
the last save.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from emulators.bl20.bl20_4ai import AiChannelConfig, Bl20Ai4, Bl20Ai4Config
from emulators.bl20.bl20_4do import Bl20Do4, Bl20Do4Config, DoChange
from emulators.bl20.register_map import (
    GROUP_DIAGNOSTICS_WORDS,
    INPUT_IMAGE,
    INPUT_IMAGE_WORDS,
    MODULE_AREA_WORDS,
    OUTPUT_IMAGE,
    OUTPUT_IMAGE_WORDS,
    REGISTER_MAP,
    RESTORE_DEFAULTS,
    SAVE,
    Access,
    RegisterArea,
    RegisterMapError,
)
from emulators.bl20.station import (
    PLANT_SIGNALS,
    SIGNAL_OFF,
    AiSlotSpec,
    DoSlotSpec,
    StationSpec,
)
from emulators.bl20.wiring import ChannelKey, Wiring, WiringError, WiringFault

MAPPING_REVISION_VALUE = 1
"""What 0x1017 reads [A]."""

RESTORE_KEY = (0x6C6F, 0x6164)  # "lo", "ad"
SAVE_KEY = (0x7361, 0x7665)  # "sa", "ve"

CONNECTION_MODE_SINGLE_WRITER = 0x0001
CONNECTION_MODE_GRANT_AT_CONNECT = 0x0002

STATUS_DIAGNOSTICS = 1 << 0
STATUS_CONFIG_CHANGED = 1 << 3
STATUS_ISYS_OVERCURRENT = 1 << 5
STATUS_UL_OVERVOLTAGE = 1 << 6
STATUS_UL_UNDERVOLTAGE = 1 << 7
STATUS_USYS_LOW = 1 << 9
STATUS_MODULE_BUS_FAULT = 1 << 10
STATUS_CONFIG_ERROR = 1 << 11
STATUS_FORCE_MODE = 1 << 14

USYS_LOW_BELOW_MV = 18000
"""Usys below 18 V sets status bit 9 [A]."""
UL_UNDERVOLTAGE_BELOW_MV = 18000
"""UL below 18 V sets status bit 7 [I: 24 V -25 %]."""
UL_OVERVOLTAGE_ABOVE_MV = 30000
"""UL above 30 V sets status bit 6 [I: 24 V +25 %]."""

COIL_COUNT = OUTPUT_IMAGE_WORDS * 16
DISCRETE_INPUT_COUNT = INPUT_IMAGE_WORDS * 16


class ExcCode(enum.IntEnum):
    """Modbus exception codes the gateway answers with (Modbus Application Protocol 1.1b3)."""

    ILLEGAL_FUNCTION = 0x01
    ILLEGAL_DATA_ADDRESS = 0x02
    ILLEGAL_DATA_VALUE = 0x03
    SERVER_DEVICE_FAILURE = 0x04
    GATEWAY_TARGET_FAILED = 0x0B


class Bl20ModbusError(Exception):
    """A request the gateway refuses; ``code`` is the Modbus exception code to answer."""

    def __init__(self, code: ExcCode, message: str) -> None:
        super().__init__(f"exception {code:02X} ({code.name}): {message}")
        self.code = code


class GatewayError(ValueError):
    """The rig addressed a signal, slot or channel the station does not have."""


@dataclass(frozen=True, kw_only=True)
class _Parameters:
    """What a save keeps over a reboot and a restore resets."""

    watchdog_ms: int
    connection_mode: int
    connection_timeout_s: int
    ai_channels: tuple[tuple[int, tuple[AiChannelConfig, ...]], ...]


_Module = Bl20Ai4 | Bl20Do4
_Reader = Callable[[int, int], list[int]]  # (offset in the area, count) -> words
_Writer = Callable[[int, Sequence[int], int], None]  # (offset, values, connection id)


@dataclass(frozen=True, kw_only=True)
class _Served:
    """One row of the register map as this station serves it: addresses
    ``first <= a < stop``, read by ``read``, written by ``write`` (None: read-only)."""

    area: RegisterArea
    first: int
    stop: int
    read: _Reader
    write: _Writer | None


class Bl20Gateway:
    """A BL20-PG-EN station built from a :class:`~emulators.bl20.station.StationSpec`.

    Plant side: :meth:`feed` analog values by signal name, :meth:`advance_to` an instant,
    :meth:`set_wiring_faults`. Rig side: :attr:`output_changes` (every digital output
    change with its instant), ``on_output_change`` callback, :meth:`outputs`.
    Modbus side (called by the server, one request at a time): :meth:`begin_request`,
    :meth:`read_registers`, :meth:`write_registers`, :meth:`read_coils`,
    :meth:`read_discrete_inputs`, :meth:`write_coils`, :meth:`connect`,
    :meth:`disconnect`. Faults: :meth:`freeze_inputs`, :meth:`reboot`, :meth:`set_supply`.
    """

    def __init__(
        self,
        *,
        station: StationSpec,
        start_at_s: float = 0.0,
        on_output_change: Callable[[DoChange], None] | None = None,
    ) -> None:
        self.station = station
        self._now_s = start_at_s
        self._on_output_change = on_output_change
        self.output_changes: list[DoChange] = []
        self.modules: dict[int, _Module] = {}
        self._signal_channels: dict[str, ChannelKey] = {}
        wiring_keys: list[ChannelKey] = []
        for slot in station.slots:
            if isinstance(slot, AiSlotSpec):
                self.modules[slot.slot] = self._ai_module(slot, wiring_keys=wiring_keys)
            else:
                assert isinstance(slot, DoSlotSpec)
                self.modules[slot.slot] = self._do_module(slot)
        self.wiring = Wiring(channels=wiring_keys)
        self._plant_values: dict[ChannelKey, float] = {}
        # what _apply_wire last put on each channel's module input (see feed)
        self._on_wire: dict[ChannelKey, float] = {}
        self._fed = False
        # Packed image layout: word-oriented input modules first, then digital inputs
        # (none of the supported modules has any), then status copy and group diagnostics.
        self._ai_slots = [s for s, m in self.modules.items() if isinstance(m, Bl20Ai4)]
        self._do_slots = [s for s, m in self.modules.items() if isinstance(m, Bl20Do4)]
        self._input_words = sum(self.modules[s].input_words for s in self._ai_slots)
        self._group_words = max(1, math.ceil(len(self.modules) / 16))
        self._do_bits = 4 * len(self._do_slots)
        self._output_words = math.ceil(self._do_bits / 16)
        gw = station.gateway
        self._usys_mV = gw.usys_mV
        self._ul_mV = gw.ul_mV
        self._defaults = _Parameters(
            watchdog_ms=gw.watchdog_ms,
            connection_mode=gw.connection_mode,
            connection_timeout_s=gw.connection_timeout_s,
            ai_channels=self._ai_channel_configs(),
        )
        self._saved = self._defaults
        self._apply_parameters(self._defaults)
        self._last_request_at_s = start_at_s
        self._watchdog_actual_ms = 0
        self._watchdog_expired = False
        self._writer: int | None = None
        self._connections: list[int] = []
        self._pending_key: tuple[int, int] | None = None  # (address, first key word)
        self._frozen_inputs: list[int] | None = None
        self._frozen_module_inputs: dict[int, list[int]] | None = None
        self._served: tuple[_Served, ...] = self._serve_map()

    def _ai_module(self, slot: AiSlotSpec, *, wiring_keys: list[ChannelKey]) -> Bl20Ai4:
        """A 4AI module for ``slot``; its wired channels go to the signal map and
        ``wiring_keys``. Channels the station does not list are off."""
        channels = [AiChannelConfig(enabled=False) for _ in range(4)]
        for ch in slot.channels:
            channels[ch.channel] = AiChannelConfig(
                ai_range=ch.ai_range,
                data_format=ch.data_format,
                wire_break_raw=ch.wire_break_raw,
                enabled=ch.signal != SIGNAL_OFF,
            )
            if ch.signal != SIGNAL_OFF:
                key = ChannelKey(slot=slot.slot, channel=ch.channel)
                self._signal_channels[ch.signal] = key
                wiring_keys.append(key)
        return Bl20Ai4(
            config=Bl20Ai4Config(
                channels=tuple(channels),
                conversion_period_s=slot.conversion_period_s,
                filter_cutoff_Hz=slot.filter_cutoff_Hz,
            ),
            start_at_s=self._now_s,
        )

    def _do_module(self, slot: DoSlotSpec) -> Bl20Do4:
        """A 4DO module for ``slot``; outputs the station does not name are do0..do3."""
        names = ["do0", "do1", "do2", "do3"]
        for out in slot.outputs:
            names[out.channel] = out.name
        return Bl20Do4(
            slot=slot.slot,
            config=Bl20Do4Config(names=tuple(names)),
            on_change=self._record_change,
        )

    # ------------------------------------------------------------------ plant side
    @property
    def now_s(self) -> float:
        """The instant the station has been advanced to, s."""
        return self._now_s

    @property
    def signals(self) -> Mapping[str, ChannelKey]:
        """Plant signal name -> the channel it feeds (only signals this station uses)."""
        return dict(self._signal_channels)

    def feed(self, *, values: Mapping[str, float], at_s: float) -> None:
        """Apply plant values (mA or V by signal name, e.g. ``lah1_leading_mA``) from
        ``at_s`` on, after advancing every module to ``at_s`` with the previous values.

        Signals of the plant contract that this station does not wire are ignored; an
        unknown name raises GatewayError. The first feed settles the filters (the station
        has been powered with these inputs for long).
        """
        self.advance_to(at_s)
        on_wire = self._on_wire
        faulted = self.wiring.faulted
        for name, value in values.items():
            key = self._signal_channels.get(name)
            if key is None:
                if name in PLANT_SIGNALS:
                    continue
                raise GatewayError(f"unknown plant signal {name!r}")
            if on_wire.get(key) == value and key not in faulted:
                # the module's input holds this value already and no fault acts on it:
                # setting it again would change nothing (every module is at at_s now),
                # and most signals hold still between one 2 ms feed and the next
                continue
            self._plant_values[key] = value
            self._apply_wire(key=key, at_s=at_s)
        if not self._fed:
            self._fed = True
            for slot in self._ai_slots:
                module = self.modules[slot]
                assert isinstance(module, Bl20Ai4)
                module.prime()

    def _apply_wire(self, *, key: ChannelKey, at_s: float) -> None:
        module = self.modules[key.slot]
        assert isinstance(module, Bl20Ai4)
        value = self._plant_values.get(key, 0.0)
        measured = self.wiring.apply(key=key, value=value, at_s=at_s)
        module.set_input(channel=key.channel, value=measured, at_s=max(at_s, self._now_s))
        self._on_wire[key] = measured

    def advance_to(self, now_s: float) -> None:
        """Advance filters, conversions and the watchdog to ``now_s`` (s). Earlier instants
        than the present one are ignored (a request stamped before the last tick)."""
        if now_s <= self._now_s:
            return
        preset_ms = self._watchdog_ms
        if preset_ms > 0 and not self._watchdog_expired:
            expires_at_s = self._last_request_at_s + preset_ms / 1000.0
            if expires_at_s <= now_s:
                self._watchdog_expired = True
                for slot in self._do_slots:
                    module = self.modules[slot]
                    assert isinstance(module, Bl20Do4)
                    module.set_outputs(bits=0, at_s=max(expires_at_s, self._now_s))
        for slot in self._ai_slots:
            self.modules[slot].advance_to(now_s)  # type: ignore[union-attr]
        self._now_s = now_s

    def set_wiring_faults(
        self,
        *,
        faults: Sequence[WiringFault],
        at_s: float,
        signal: str | None = None,
        slot: int | None = None,
        channel: int | None = None,
    ) -> None:
        """Switch electrical faults on (or off with ``faults=()``) for the channel fed by
        ``signal`` or at ``slot``/``channel``, acting from ``at_s`` on the plant value last
        fed. Raises GatewayError for an unknown target."""
        if signal is not None:
            key = self._signal_channels.get(signal)
            if key is None:
                raise GatewayError(f"signal {signal!r} feeds no channel of this station")
        elif slot is not None and channel is not None:
            key = ChannelKey(slot=slot, channel=channel)
        else:
            raise GatewayError("name a signal, or a slot and a channel")
        try:
            self.wiring.set_faults(key=key, faults=faults, at_s=at_s)
        except WiringError as exc:
            raise GatewayError(str(exc)) from exc
        # The fault acts from its instant on, on the plant value now on the wire.
        self.advance_to(at_s)
        self._apply_wire(key=key, at_s=at_s)

    def measured_values(self, slot: int) -> tuple[float, ...]:
        """Converted (filtered) value of each channel of an analog slot, mA or V."""
        module = self.modules.get(slot)
        if not isinstance(module, Bl20Ai4):
            raise GatewayError(f"slot {slot} is not an analog input module")
        return module.measured_values()

    # ------------------------------------------------------------------ rig side
    def outputs(self, slot: int) -> tuple[bool, ...]:
        """Present state of do0..do3 of a digital output slot (e.g. slot 3)."""
        module = self.modules.get(slot)
        if not isinstance(module, Bl20Do4):
            raise GatewayError(f"slot {slot} is not a digital output module")
        return module.outputs

    def _record_change(self, change: DoChange) -> None:
        self.output_changes.append(change)
        if self._on_output_change is not None:
            self._on_output_change(change)

    def set_supply(self, *, usys_mV: int | None = None, ul_mV: int | None = None) -> None:
        """Change the supply voltages read at 0x2400/0x2401 (and the status bits they raise)."""
        if usys_mV is not None:
            self._usys_mV = usys_mV
        if ul_mV is not None:
            self._ul_mV = ul_mV

    def freeze_inputs(self, *, frozen: bool) -> None:
        """Freeze (or release) the packed input image and the module input areas at their
        present content: a protocol fault, the gateway keeps answering stale inputs."""
        if frozen:
            self._frozen_inputs = self._packed_inputs_live()
            self._frozen_module_inputs = {s: self._module_inputs_live(s) for s in self.modules}
        else:
            self._frozen_inputs = None
            self._frozen_module_inputs = None

    @property
    def inputs_frozen(self) -> bool:
        """True while the input image is frozen."""
        return self._frozen_inputs is not None

    def reboot(self, *, at_s: float) -> None:
        """Power-cycle the gateway: outputs drop to 0 at ``at_s``, written parameters fall
        back to the last save, connections and write permission are forgotten."""
        self.advance_to(at_s)
        for slot in self._do_slots:
            module = self.modules[slot]
            assert isinstance(module, Bl20Do4)
            module.set_outputs(bits=0, at_s=at_s)
        self._apply_parameters(self._saved)
        self._connections.clear()
        self._writer = None
        self._pending_key = None
        self._watchdog_expired = False
        self._last_request_at_s = at_s
        self.freeze_inputs(frozen=False)

    # ------------------------------------------------------------------ connections
    @property
    def connection_timeout_s(self) -> int:
        """Present value of 0x1131: idle connections are closed after this many s; 0 never."""
        return self._connection_timeout_s

    @property
    def max_connections(self) -> int:
        """Simultaneous Modbus TCP connections the station accepts [V: 8]."""
        return self.station.gateway.max_connections

    def connect(self, *, connection_id: int) -> None:
        """A client connected; with mode bits 0 and 1 set it gets write permission if no
        one holds it."""
        self._connections.append(connection_id)
        if (
            self._connection_mode & CONNECTION_MODE_SINGLE_WRITER
            and self._connection_mode & CONNECTION_MODE_GRANT_AT_CONNECT
            and self._writer is None
        ):
            self._writer = connection_id

    def disconnect(self, *, connection_id: int) -> None:
        """A client disconnected; it loses write permission."""
        if connection_id in self._connections:
            self._connections.remove(connection_id)
        if self._writer == connection_id:
            self._writer = None

    # ------------------------------------------------------------------ Modbus side
    def begin_request(self, *, now_s: float) -> None:
        """A request arrived at ``now_s``: advance, then re-arm the watchdog (0x1020 then
        reads the time since the previous request)."""
        self.advance_to(now_s)
        now_s = max(now_s, self._now_s)
        elapsed_ms = (now_s - self._last_request_at_s) * 1000.0
        self._watchdog_actual_ms = min(0xFFFF, max(0, round(elapsed_ms)))
        self._last_request_at_s = now_s
        self._watchdog_expired = False

    def read_registers(self, *, address: int, count: int) -> list[int]:
        """Words ``address .. address + count - 1`` (FC 3, FC 4, FC 23's read).

        Raises Bl20ModbusError(02) if any address is outside the map.
        """
        words: list[int] = []
        end = address + count
        while address < end:
            served = self._served_at(address)
            n = min(end, served.stop) - address
            words.extend(served.read(address - served.first, n))
            address += n
        return words

    def write_registers(self, *, address: int, values: Sequence[int], connection_id: int) -> None:
        """Write ``values`` from ``address`` on (FC 6, FC 16, FC 23's write).

        Raises Bl20ModbusError 01 (no write permission, connection mode 0x1130), 02 (an
        address outside the map or read-only) or 03 (a value a register refuses). The
        whole range is checked before anything is written.
        """
        self._check_write_permission(connection_id)
        end = address + len(values)
        spans: list[tuple[int, int, _Served, _Writer]] = []
        a = address
        while a < end:
            served = self._served_at(a)
            if served.write is None:
                raise Bl20ModbusError(
                    ExcCode.ILLEGAL_DATA_ADDRESS, f"register 0x{a:04X} is read-only"
                )
            n = min(end, served.stop) - a
            spans.append((a, n, served, served.write))
            a += n
        for a, n, served, writer in spans:
            offset = a - address
            writer(a - served.first, values[offset : offset + n], connection_id)

    def read_coils(self, *, address: int, count: int) -> list[bool]:
        """Coils = bits of the packed output image (FC 1). Raises Bl20ModbusError(02)."""
        self._check_bits(address=address, count=count, limit=COIL_COUNT)
        words = self.read_registers(
            address=OUTPUT_IMAGE + address // 16, count=(address % 16 + count + 15) // 16
        )
        return _bits(words, first=address % 16, count=count)

    def read_discrete_inputs(self, *, address: int, count: int) -> list[bool]:
        """Discrete inputs = bits of the packed input image (FC 2). Raises Bl20ModbusError(02)."""
        self._check_bits(address=address, count=count, limit=DISCRETE_INPUT_COUNT)
        words = self.read_registers(
            address=INPUT_IMAGE + address // 16, count=(address % 16 + count + 15) // 16
        )
        return _bits(words, first=address % 16, count=count)

    def write_coils(self, *, address: int, values: Sequence[bool], connection_id: int) -> None:
        """Set coils (FC 5, FC 15) in the packed output image. Raises Bl20ModbusError 01/02."""
        self._check_write_permission(connection_id)
        self._check_bits(address=address, count=len(values), limit=COIL_COUNT)
        image = self._output_image()
        for i, value in enumerate(values):
            bit = address + i
            word, shift = divmod(bit, 16)
            if word < len(image):
                image[word] = image[word] | (1 << shift) if value else image[word] & ~(1 << shift)
        self._set_output_image(image)

    @staticmethod
    def _check_bits(*, address: int, count: int, limit: int) -> None:
        if address + count > limit:
            raise Bl20ModbusError(
                ExcCode.ILLEGAL_DATA_ADDRESS,
                f"bits {address}..{address + count - 1} beyond {limit - 1}",
            )

    def _check_write_permission(self, connection_id: int) -> None:
        if not self._connection_mode & CONNECTION_MODE_SINGLE_WRITER:
            return
        if self._writer is None and not self._connection_mode & CONNECTION_MODE_GRANT_AT_CONNECT:
            self._writer = connection_id
        if self._writer != connection_id:
            raise Bl20ModbusError(
                ExcCode.ILLEGAL_FUNCTION,
                "connection mode 0x1130: another connection holds write permission",
            )

    def _served_at(self, address: int) -> _Served:
        for served in self._served:
            if served.first <= address < served.stop:
                return served
        raise Bl20ModbusError(
            ExcCode.ILLEGAL_DATA_ADDRESS, f"register 0x{address:04X} is not in the map"
        )

    # ------------------------------------------------------------------ images
    def _packed_inputs_live(self) -> list[int]:
        words: list[int] = []
        for slot in self._ai_slots:
            words.extend(self.modules[slot].process_values())  # type: ignore[union-attr]
        words.append(self.status_word())
        words.extend(self._group_diagnostics()[: self._group_words])
        return words

    def packed_inputs(self) -> list[int]:
        """The used part of the packed input image (analog words, status copy, group
        diagnostics); frozen content while :meth:`freeze_inputs` is on."""
        if self._frozen_inputs is not None:
            return list(self._frozen_inputs)
        return self._packed_inputs_live()

    def _output_image(self) -> list[int]:
        bits = 0
        for i, slot in enumerate(self._do_slots):
            module = self.modules[slot]
            assert isinstance(module, Bl20Do4)
            bits |= module.output_bits_value() << (4 * i)
        return [(bits >> (16 * w)) & 0xFFFF for w in range(self._output_words)]

    def _set_output_image(self, image: Sequence[int]) -> None:
        bits = 0
        for w, word in enumerate(image[: self._output_words]):
            bits |= (word & 0xFFFF) << (16 * w)
        for i, slot in enumerate(self._do_slots):
            module = self.modules[slot]
            assert isinstance(module, Bl20Do4)
            module.set_outputs(bits=bits >> (4 * i) & 0x0F, at_s=self._now_s)

    def status_word(self) -> int:
        """The gateway status word 0x100C (``STATUS_*`` bits); 0 on a healthy station [I]."""
        status = 0
        if any(m.has_diagnostics() for m in self.modules.values()):
            status |= STATUS_DIAGNOSTICS
        if self._usys_mV < USYS_LOW_BELOW_MV:
            status |= STATUS_USYS_LOW
        if self._ul_mV < UL_UNDERVOLTAGE_BELOW_MV:
            status |= STATUS_UL_UNDERVOLTAGE
        if self._ul_mV > UL_OVERVOLTAGE_ABOVE_MV:
            status |= STATUS_UL_OVERVOLTAGE
        return status

    def _group_diagnostics(self) -> list[int]:
        words = [0] * GROUP_DIAGNOSTICS_WORDS
        for slot, module in self.modules.items():
            if module.has_diagnostics():
                words[(slot - 1) // 16] |= 1 << ((slot - 1) % 16)
        return words

    def _module_inputs_live(self, slot: int) -> list[int]:
        module = self.modules[slot]
        if isinstance(module, Bl20Ai4):
            return module.process_values()
        return []

    # ------------------------------------------------------------------ parameters
    def _ai_channel_configs(self) -> tuple[tuple[int, tuple[AiChannelConfig, ...]], ...]:
        return tuple(
            (s, m.config.channels) for s, m in self.modules.items() if isinstance(m, Bl20Ai4)
        )

    def _current_parameters(self) -> _Parameters:
        return _Parameters(
            watchdog_ms=self._watchdog_ms,
            connection_mode=self._connection_mode,
            connection_timeout_s=self._connection_timeout_s,
            ai_channels=self._ai_channel_configs(),
        )

    def _apply_parameters(self, params: _Parameters) -> None:
        self._watchdog_ms = params.watchdog_ms
        self._connection_mode = params.connection_mode
        self._connection_timeout_s = params.connection_timeout_s
        for slot, channels in params.ai_channels:
            module = self.modules[slot]
            assert isinstance(module, Bl20Ai4)
            for channel, config in enumerate(channels):
                module.set_channel_config(channel=channel, config=config)

    # ------------------------------------------------------------------ the map
    def _serve_map(self) -> tuple[_Served, ...]:
        """Every row of REGISTER_MAP with this station's reader and writer of its name;
        a per-module row spans 32 registers per module of the station.

        Raises:
            RegisterMapError: a row without a reader, an ``rw`` row without a writer or an
                ``ro`` row with one.
        """
        words = self._area_words()
        module_words = self._module_area_words()
        writers = self._area_writers()
        served: list[_Served] = []
        for area in REGISTER_MAP:
            read: _Reader | None
            if area.words_per_module is not None:
                stop = area.first + area.words_per_module * len(self.modules)
                per_slot = module_words.get(area.name)
                read = None if per_slot is None else _per_module(per_slot, area.words_per_module)
            else:
                stop = area.first + area.words
                fixed = words.get(area.name)
                read = None if fixed is None else _padded(fixed)
            write = writers.get(area.name)
            if read is None or (write is None) is (area.access is Access.RW):
                raise RegisterMapError(
                    f"register map row {area.name!r} ({area.access.value}): the gateway has "
                    f"{'a' if read else 'no'} reader and {'a' if write else 'no'} writer"
                )
            served.append(_Served(area=area, first=area.first, stop=stop, read=read, write=write))
        return tuple(served)

    def _area_words(self) -> dict[str, Callable[[], list[int]]]:
        """Readers of the fixed rows, by row name: the row's words from its first address
        (words past the returned ones read 0)."""
        gw = self.station.gateway
        return {
            "input_image": self.packed_inputs,
            "output_image": self._output_image,
            "identifier": lambda: list(gw.identifier),
            "status": lambda: [self.status_word()],
            "image_lengths": self._image_lengths,
            "mapping_revision": lambda: [MAPPING_REVISION_VALUE],
            "group_diagnostics": self._group_diagnostics,
            "watchdog_actual": lambda: [self._watchdog_actual_ms],
            "watchdog_preset": lambda: [self._watchdog_ms],
            "watchdog_reset": _nothing,
            "connection_mode": lambda: [self._connection_mode],
            "connection_timeout": lambda: [self._connection_timeout_s],
            "restore_defaults": _nothing,
            "save": _nothing,
            "usys": lambda: [self._usys_mV],
            "ul": lambda: [self._ul_mV],
        }

    def _module_area_words(self) -> dict[str, Callable[[int], list[int]]]:
        """Readers of the per-module rows, by row name: one module's words, by slot."""
        return {
            "module_inputs": self._module_inputs,
            "module_outputs": self._module_outputs,
            "module_diagnostics": lambda slot: self.modules[slot].diagnostic_words(),
            "module_parameters": lambda slot: self.modules[slot].parameter_words(),
        }

    def _area_writers(self) -> dict[str, _Writer]:
        """Writers of the rw rows, by row name."""
        return {
            "output_image": self._write_output_image,
            "watchdog_preset": self._write_watchdog,
            "watchdog_reset": self._write_watchdog_reset,
            "connection_mode": self._write_connection_mode,
            "connection_timeout": self._write_connection_timeout,
            "restore_defaults": lambda offset, values, _connection_id: self._write_keys(
                first_address=RESTORE_DEFAULTS + offset, values=values
            ),
            "save": lambda offset, values, _connection_id: self._write_keys(
                first_address=SAVE + offset, values=values
            ),
            "module_outputs": self._write_module_outputs,
            "module_parameters": self._write_module_parameters,
        }

    def _image_lengths(self) -> list[int]:
        return [
            0,  # intelligent outputs: no word-oriented output module is supported
            16 * self._input_words,
            self._do_bits,
            0,  # digital inputs: no digital input module is supported
        ]

    def _module_inputs(self, slot: int) -> list[int]:
        if self._frozen_module_inputs is not None:
            return self._frozen_module_inputs[slot]
        return self._module_inputs_live(slot)

    def _module_outputs(self, slot: int) -> list[int]:
        module = self.modules[slot]
        return [module.output_bits_value()] if isinstance(module, Bl20Do4) else []

    def _write_output_image(self, offset: int, values: Sequence[int], _connection_id: int) -> None:
        image = self._output_image()
        for i, value in enumerate(values):
            if offset + i < len(image):
                image[offset + i] = value
        self._set_output_image(image)

    def _write_module_outputs(
        self, offset: int, values: Sequence[int], _connection_id: int
    ) -> None:
        for i, value in enumerate(values):
            slot, word = divmod(offset + i, MODULE_AREA_WORDS)
            module = self.modules[slot + 1]
            if isinstance(module, Bl20Do4) and word == 0:
                module.set_outputs(bits=value & 0x0F, at_s=self._now_s)

    def _write_module_parameters(
        self, offset: int, values: Sequence[int], _connection_id: int
    ) -> None:
        for i, value in enumerate(values):
            slot, word = divmod(offset + i, MODULE_AREA_WORDS)
            module = self.modules[slot + 1]
            if isinstance(module, Bl20Ai4) and word < 4:
                try:
                    module.write_parameter_words(offset=word, values=[value])
                except ValueError as exc:
                    raise Bl20ModbusError(ExcCode.ILLEGAL_DATA_VALUE, str(exc)) from exc

    def _write_watchdog(self, _offset: int, values: Sequence[int], _connection_id: int) -> None:
        self._watchdog_ms = values[-1]
        self._watchdog_expired = False

    def _write_watchdog_reset(
        self, _offset: int, values: Sequence[int], _connection_id: int
    ) -> None:
        _ = values
        self._last_request_at_s = self._now_s
        self._watchdog_expired = False

    def _write_connection_mode(
        self, _offset: int, values: Sequence[int], connection_id: int
    ) -> None:
        mode = values[-1]
        if mode & ~0x0003:
            raise Bl20ModbusError(ExcCode.ILLEGAL_DATA_VALUE, f"connection mode 0x{mode:04X}")
        self._connection_mode = mode
        if mode & CONNECTION_MODE_SINGLE_WRITER and self._writer is None:
            self._writer = connection_id
        if not mode & CONNECTION_MODE_SINGLE_WRITER:
            self._writer = None

    def _write_connection_timeout(
        self, _offset: int, values: Sequence[int], _connection_id: int
    ) -> None:
        self._connection_timeout_s = values[-1]

    def _write_keys(self, *, first_address: int, values: Sequence[int]) -> None:
        """Restore (0x113C-0x113D) or save (0x113E-0x113F) key words written from
        ``first_address`` on.

        Raises:
            Bl20ModbusError: 03 for a word that is not the expected key word, or a second
                word not right after its first.
        """
        for i, value in enumerate(values):
            address = first_address + i
            if address in (RESTORE_DEFAULTS, SAVE):
                key = RESTORE_KEY if address == RESTORE_DEFAULTS else SAVE_KEY
                if value != key[0]:
                    self._pending_key = None
                    raise Bl20ModbusError(
                        ExcCode.ILLEGAL_DATA_VALUE, f"0x{address:04X} expects 0x{key[0]:04X}"
                    )
                self._pending_key = (address, value)
                continue
            first = address - 1
            key = RESTORE_KEY if first == RESTORE_DEFAULTS else SAVE_KEY
            if self._pending_key != (first, key[0]) or value != key[1]:
                self._pending_key = None
                raise Bl20ModbusError(
                    ExcCode.ILLEGAL_DATA_VALUE,
                    f"0x{address:04X} expects 0x{key[1]:04X} right after "
                    f"0x{first:04X}=0x{key[0]:04X}",
                )
            self._pending_key = None
            if first == SAVE:
                self._saved = self._current_parameters()
            else:
                self._saved = self._defaults
                self._apply_parameters(self._defaults)


def _nothing() -> list[int]:
    return []


def _padded(words: Callable[[], list[int]]) -> _Reader:
    """A reader of ``count`` words from ``offset`` of a fixed row; words past those
    ``words()`` returns read 0 (registers that hold nothing, e.g. unused image words)."""

    def read(offset: int, count: int) -> list[int]:
        data = words()
        return [data[i] if i < len(data) else 0 for i in range(offset, offset + count)]

    return read


def _per_module(words: Callable[[int], list[int]], words_per_module: int) -> _Reader:
    """A reader of a per-module row: ``words(slot)`` for every module the span touches
    (once per read), ``words_per_module`` registers per module from slot 1 on."""

    def read(offset: int, count: int) -> list[int]:
        out: list[int] = []
        by_slot: dict[int, list[int]] = {}  # each module's words once per read
        for a in range(offset, offset + count):
            slot, i = divmod(a, words_per_module)
            if slot not in by_slot:
                by_slot[slot] = words(slot + 1)
            data = by_slot[slot]
            out.append(data[i] if i < len(data) else 0)
        return out

    return read


def _bits(words: Sequence[int], *, first: int, count: int) -> list[bool]:
    return [bool(words[(first + i) // 16] >> ((first + i) % 16) & 1) for i in range(count)]
