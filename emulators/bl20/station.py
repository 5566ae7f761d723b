"""Station description: the YAML that says which modules sit in which slot.

A station is data (docs/architecture.md): the slots in module-bus order, each with its module
type and, per channel, the range, the data format and the plant signal that feeds it.
Facts not confirmed in Turck's own documents ([A]/[I] in docs/hardware.md) are station data too,
so a commissioning engineer can correct them against the real station without touching
code. The YAML reference is docs/gateway.md; the default station is
``emulators/bl20/stations/default.yaml``.

Loading validates everything and raises :class:`StationError` naming the file, the slot
and the field, e.g. ``station.yaml: slot 2: field channels[1].signal: duplicate signal
'lav_leading_V' (already on slot 2 channel 0)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from common.errors import RigError
from common.field_hints import extra_key_hint
from common.signals import SIGNALS
from emulators.bl20.bl20_4ai import CHANNEL_COUNT as AI_CHANNELS
from emulators.bl20.bl20_4ai import AiFormat, AiRange
from emulators.bl20.bl20_4do import CHANNEL_COUNT as DO_CHANNELS

DEFAULT_STATION_PATH = Path(__file__).with_name("stations") / "default.yaml"
"""The default station of docs/architecture.md."""

PLANT_SIGNALS: Mapping[str, str] = {s.fmu_variable: s.unit for s in SIGNALS}
"""The plant's analog outputs (FMU output variable names, docs/architecture.md) and their unit,
from the one declaration in :mod:`common.signals`."""

SIGNAL_OFF = "off"

AI_MODULE = "BL20-4AI-U/I"
DO_MODULE = "BL20-4DO-24VDC-0.5A-P"
MODULE_TYPES = (AI_MODULE, DO_MODULE)


class StationError(RigError):
    """The station description is missing, unreadable or invalid; the message names the
    file, the slot and the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class AiChannelSpec(_Strict):
    """One analog input channel: ``channel`` 0..3, ``range``, ``format``, ``signal``.

    ``wire_break_raw``: the 16-bit value reported on wire break (undocumented, [I]).
    """

    channel: int
    ai_range: AiRange = Field(default=AiRange.MA_4_20, alias="range")
    data_format: AiFormat = Field(default=AiFormat.STANDARD_16BIT, alias="format")
    signal: str = SIGNAL_OFF
    wire_break_raw: int = Field(default=0x8000, ge=0, le=0xFFFF)

    @field_validator("signal", mode="before")
    @classmethod
    def _yaml_off(cls, value: object) -> object:
        # YAML 1.1 (PyYAML) reads a bare `off` as the boolean False.
        return SIGNAL_OFF if value is False else value


class AiSlotSpec(_Strict):
    """A BL20-4AI-U/I slot. ``conversion_period_s``: ADC update period (undocumented; a
    BL67 sibling: 4.5 ms). ``filter_cutoff_Hz``: -3 dB of the input filter, None = off."""

    slot: int
    module: Literal["BL20-4AI-U/I"]
    conversion_period_s: float = Field(default=0.0045, ge=0.0, le=1.0)
    filter_cutoff_Hz: float | None = Field(default=20.0, gt=0.0)
    channels: tuple[AiChannelSpec, ...] = ()


class DoOutputSpec(_Strict):
    """One digital output: ``channel`` 0..3 and its ``name`` in logs and the rig."""

    channel: int
    name: str


class DoSlotSpec(_Strict):
    """A BL20-4DO-24VDC-0.5A-P slot."""

    slot: int
    module: Literal["BL20-4DO-24VDC-0.5A-P"]
    outputs: tuple[DoOutputSpec, ...] = ()


SlotSpec = Annotated[AiSlotSpec | DoSlotSpec, Field(discriminator="module")]

_DEFAULT_IDENTIFIER = (0x424C, 0x3230, 0x2D50, 0x472D, 0x454E, 0x0000, 0x0000)  # "BL20-PG-EN"


class GatewaySpec(_Strict):
    """Gateway-level data: connection limit [V], unit ids [I], supplies, identifier [A],
    and the power-on values of the watchdog, connection mode and timeout registers."""

    max_connections: int = Field(default=8, ge=1, le=8)
    unit_ids: tuple[int, ...] | None = None
    usys_mV: int = Field(default=24000, ge=0, le=0xFFFF)
    ul_mV: int = Field(default=24000, ge=0, le=0xFFFF)
    identifier: tuple[int, ...] = Field(default=_DEFAULT_IDENTIFIER, min_length=7, max_length=7)
    watchdog_ms: int = Field(default=0, ge=0, le=0xFFFF)
    connection_mode: int = Field(default=0, ge=0, le=3)
    connection_timeout_s: int = Field(default=0, ge=0, le=0xFFFF)

    @field_validator("identifier")
    @classmethod
    def _words(cls, value: tuple[int, ...]) -> tuple[int, ...]:
        if any(not 0 <= word <= 0xFFFF for word in value):
            raise ValueError("identifier words must be 0..0xFFFF")
        return value

    @field_validator("unit_ids")
    @classmethod
    def _unit_ids(cls, value: tuple[int, ...] | None) -> tuple[int, ...] | None:
        if value is not None and any(not 0 <= uid <= 255 for uid in value):
            raise ValueError("unit ids must be 0..255")
        return value


class StationSpec(_Strict):
    """A whole station: ``name``, gateway data and the slots in module-bus order."""

    name: str = Field(alias="station")
    gateway: GatewaySpec = GatewaySpec()
    slots: tuple[SlotSpec, ...]


def load_station(path: Path | str) -> StationSpec:
    """Read and validate a station YAML file.

    Raises StationError (file, slot, field named) if the file cannot be read or parsed or
    the description is invalid.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise StationError(f"{path}: cannot read station file: {exc.strerror}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise StationError(f"{path}: not valid YAML: {exc}") from exc
    return parse_station(data, source=str(path))


def parse_station(data: object, *, source: str) -> StationSpec:
    """Validate a station description already loaded from YAML; ``source`` names it in
    errors. Raises StationError."""
    if not isinstance(data, dict):
        raise StationError(f"{source}: a station is a mapping with 'station' and 'slots'")
    try:
        spec = StationSpec.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise StationError(_describe(source=source, data=data, error=first)) from exc
    _check(spec, source=source)
    return spec


def _describe(*, source: str, data: Mapping[str, Any], error: Mapping[str, Any]) -> str:
    loc = tuple(error["loc"])
    message = str(error["msg"]) + extra_key_hint(StationSpec, error)
    if len(loc) >= 2 and loc[0] == "slots" and isinstance(loc[1], int):
        raw_slots = data.get("slots")
        slot_label = f"slots[{loc[1]}]"
        if isinstance(raw_slots, list) and loc[1] < len(raw_slots):
            raw = raw_slots[loc[1]]
            if isinstance(raw, dict) and "slot" in raw:
                slot_label = str(raw["slot"])
        rest = [part for part in loc[2:] if part not in MODULE_TYPES]
        if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
            field = "module"
            message = f"unknown module (known: {', '.join(MODULE_TYPES)}); {message}"
        else:
            field = _path(rest) or "slot"
        return f"{source}: slot {slot_label}: field {field}: {message}"
    return f"{source}: field {_path(loc) or '(top level)'}: {message}"


def _path(parts: tuple[Any, ...] | list[Any]) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _check(spec: StationSpec, *, source: str) -> None:
    def fail(slot: int, field: str, message: str) -> StationError:
        return StationError(f"{source}: slot {slot}: field {field}: {message}")

    signals: dict[str, tuple[int, int]] = {}
    for index, slot in enumerate(spec.slots):
        if slot.slot != index + 1:
            raise fail(
                slot.slot,
                "slot",
                f"slots must be numbered 1, 2, ... in order; expected {index + 1}",
            )
        if isinstance(slot, AiSlotSpec):
            seen: set[int] = set()
            for i, ch in enumerate(slot.channels):
                if not 0 <= ch.channel < AI_CHANNELS:
                    raise fail(
                        slot.slot,
                        f"channels[{i}].channel",
                        f"channel {ch.channel} out of range 0..{AI_CHANNELS - 1}",
                    )
                if ch.channel in seen:
                    raise fail(
                        slot.slot, f"channels[{i}].channel", f"duplicate channel {ch.channel}"
                    )
                seen.add(ch.channel)
                if ch.signal == SIGNAL_OFF:
                    continue
                unit = PLANT_SIGNALS.get(ch.signal)
                if unit is None:
                    raise fail(
                        slot.slot,
                        f"channels[{i}].signal",
                        f"unknown signal {ch.signal!r} (known: {', '.join(PLANT_SIGNALS)}, off)",
                    )
                if unit != ch.ai_range.unit:
                    raise fail(
                        slot.slot,
                        f"channels[{i}].signal",
                        f"signal {ch.signal!r} is in {unit} but range {ch.ai_range.value} "
                        f"measures {ch.ai_range.unit}",
                    )
                if ch.signal in signals:
                    other_slot, other_channel = signals[ch.signal]
                    raise fail(
                        slot.slot,
                        f"channels[{i}].signal",
                        f"duplicate signal {ch.signal!r} (already on slot {other_slot} "
                        f"channel {other_channel})",
                    )
                signals[ch.signal] = (slot.slot, ch.channel)
        else:
            seen_out: set[int] = set()
            for i, out in enumerate(slot.outputs):
                if not 0 <= out.channel < DO_CHANNELS:
                    raise fail(
                        slot.slot,
                        f"outputs[{i}].channel",
                        f"channel {out.channel} out of range 0..{DO_CHANNELS - 1}",
                    )
                if out.channel in seen_out:
                    raise fail(
                        slot.slot, f"outputs[{i}].channel", f"duplicate channel {out.channel}"
                    )
                seen_out.add(out.channel)
