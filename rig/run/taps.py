"""The run's taps on the emulators: every Modbus event, output-image change and CAN
frame becomes its typed record (:mod:`rig.records.schema`) the moment it happens, and so
does every rig event and fault switch."""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.clock import Clock
from emulators.bl20.bl20_4do import DoChange
from emulators.bl20.modbus_server import ModbusEvent
from emulators.canbus.hub import CanFrame
from rig.faults.scheduler import FaultLogEntry
from rig.records.schema import (
    CanRecord,
    FaultEvent,
    ModbusRecord,
    OutputChange,
    RecordWriter,
    RunEvent,
)

_MODBUS_EVENT_FIELDS = dataclasses.fields(ModbusEvent)


class InterfaceTaps:
    """Callbacks for the gateway server, the gateway's outputs, the CAN hub and the fault
    scheduler, writing through one :class:`RecordWriter`. Counts what the settle phase
    waits for (output writes) and what the progress line shows (requests)."""

    def __init__(self, folder: Path, *, clock: Clock) -> None:
        self.clock = clock
        self.writer = RecordWriter(folder)
        self.writes_by_client: Counter[str] = Counter()
        self.requests = 0
        # called with the peer of each new gateway connection (the runner asks whose)
        self.on_connect: Callable[[str], None] | None = None
        # called with every Modbus record as it is written (an external controller's
        # connections are told by their polls and writes: rig/run/external.py)
        self.observers: list[Callable[[ModbusRecord], None]] = []

    def modbus_event(self, event: ModbusEvent) -> None:
        # shallow: its fields are numbers, strings and tuples of ints (asdict would copy
        # each tuple element by element, a tenth of a Modbus request's handling)
        fields = {f.name: getattr(event, f.name) for f in _MODBUS_EVENT_FIELDS}
        fields.pop("at_s")
        for key in ("values", "written"):
            if fields[key] is not None:
                fields[key] = tuple(fields[key])
        # the tap is called once the request is answered: the gateway's response time
        record = ModbusRecord(clock_s=event.at_s, answered_clock_s=self.clock.now_s(), **fields)
        if record.is_request:
            self.requests += 1
            self.writes_by_client[record.client] += record.writes
        self.writer.write(record)
        for observer in self.observers:
            observer(record)
        if record.kind == "connect" and self.on_connect is not None:
            self.on_connect(record.client)

    def output_change(self, change: DoChange) -> None:
        self.writer.write(
            OutputChange(
                clock_s=change.at_s, slot=change.slot, channel=change.channel, value=change.value
            )
        )

    def can_frame(self, frame: CanFrame) -> None:
        self.writer.write(
            CanRecord(
                clock_s=frame.delivered_at_s,
                can_id=frame.can_id,
                data=bytes(frame.data),
                sender=frame.sender,
            )
        )

    def event(self, kind: str, **detail: Any) -> None:
        self.writer.write(RunEvent(clock_s=self.clock.now_s(), event=kind, detail=detail))

    def fault(self, entry: FaultLogEntry) -> None:
        self.writer.write(
            FaultEvent(
                clock_s=self.clock.now_s(),
                index=entry.index,
                fault=entry.kind,
                action=entry.action,
                plant_time_s=entry.plant_time_s,
                detail=entry.detail,
            )
        )

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
