"""A record's hand-spelled JSON line equals json's encoding of its document."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from rig.records.schema import CanRecord, ModbusRecord


@pytest.mark.parametrize(
    "record",
    [
        CanRecord(clock_s=0.00011, can_id=0x701, data=b"\x00", sender="drives (in-process)"),
        CanRecord(clock_s=0.6600000000000005, can_id=0x181, data=b"\x37\x06\x03", sender="x"),
        CanRecord(clock_s=12.345678901234567, can_id=0x1FFFFFFF, data=b"", sender="127.0.0.1:5"),
        CanRecord(clock_s=1e-20, can_id=0, data=bytes(range(8)), sender='quote " and \\ é'),
        CanRecord(clock_s=123456789.0, can_id=5, data=b"\xff" * 8, sender=""),
        CanRecord(clock_s=-0.0, can_id=5, data=b"\x01", sender="a"),
        CanRecord(clock_s=math.inf, can_id=5, data=b"\x01", sender="a"),
        CanRecord(clock_s=math.nan, can_id=5, data=b"\x01", sender="a"),
    ],
)
def test_can_line_is_json_of_its_document(record: CanRecord) -> None:
    assert record.to_line() == json.dumps(record.to_json(), separators=(",", ":"))


def test_can_line_over_many_instants() -> None:
    # sums of floats like the rig's instants: every repr the clock can produce
    t = 0.0
    for k in range(20_000):
        t += 0.000222 if k % 3 else 0.002
        record = CanRecord(clock_s=t, can_id=0x180 + k % 4, data=bytes([k % 256]), sender="d")
        assert record.to_line() == json.dumps(record.to_json(), separators=(",", ":"))


def _modbus_doc_by_asdict(record: ModbusRecord) -> dict[str, object]:
    """What ModbusRecord.to_json gave before it read its fields itself."""
    doc = dataclasses.asdict(record)
    for key, value in doc.items():
        if isinstance(value, tuple):
            doc[key] = list(value)
    return {k: v for k, v in doc.items() if v is not None and v != ""}


@pytest.mark.parametrize(
    "record",
    [
        ModbusRecord(clock_s=0.154, kind="connect", client="127.0.0.1:3", answered_clock_s=0.154),
        ModbusRecord(
            clock_s=1.0,
            kind="request",
            client="c",
            transaction_id=7,
            unit_id=1,
            function_code=3,
            address=0,
            count=3,
            values=(0, 65535, 12),
            response="ok",
            answered_clock_s=1.001,
        ),
        ModbusRecord(
            clock_s=2.0,
            kind="request",
            client="c",
            function_code=23,
            address=0,
            count=2,
            values=(),
            write_address=0x0800,
            written=(1,),
            response="exception",
            exception_code=2,
            detail="illegal address",
            answered_clock_s=2.001,
        ),
    ],
)
def test_modbus_document_is_that_of_its_fields(record: ModbusRecord) -> None:
    assert record.to_json() == _modbus_doc_by_asdict(record)
    assert ModbusRecord.from_json(record.to_json()) == record
