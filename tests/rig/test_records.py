"""A record's hand-spelled JSON line equals json's encoding of its document."""

from __future__ import annotations

import json
import math

import pytest

from rig.records.schema import CanRecord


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
