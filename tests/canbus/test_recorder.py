"""The hub taps every frame it carries to an ASC file that python-can reads back."""

from __future__ import annotations

import math
import time
from datetime import date, datetime
from pathlib import Path

import can
import pytest

from emulators.canbus.asc_recorder import CanRecorder
from emulators.canbus.bus_faults import BusFaults
from emulators.canbus.hub import CanFrame
from tests.canbus.conftest import start_hub, stop_hub
from tests.canbus.helpers import recv_all, stock_bus


def test_every_carried_frame_is_in_the_asc_file_in_order(tmp_path: Path) -> None:
    path = tmp_path / "can.asc"
    faults = BusFaults()
    handle = start_hub(faults=faults)
    recorder = CanRecorder(path=path)
    handle.call(lambda: handle.hub.add_tap(recorder))
    sent = [
        (0x181, False, b"\x37\x06\x03"),
        (0x701, False, b"\x05"),
        (0x12345678, True, b"\x01\x02\x03\x04\x05\x06\x07\x08"),
        (0x000, False, b"\x01\x00"),
    ]
    try:
        with stock_bus(handle.port) as a, stock_bus(handle.port) as b:
            for can_id, extended, data in sent:
                a.send(can.Message(arbitration_id=can_id, is_extended_id=extended, data=data))
            assert len(recv_all(b, count=len(sent), timeout_s=5.0)) == len(sent)
            handle.call(lambda: faults.drop_frames(can_ids=[0x222]))
            a.send(can.Message(arbitration_id=0x222, is_extended_id=False, data=b"\x09"))
            b.send(can.Message(arbitration_id=0x581, is_extended_id=False, data=b"\x60"))
            assert len(recv_all(a, count=1, timeout_s=5.0)) == 1
    finally:
        stop_hub(handle)
        recorder.close()
    with can.ASCReader(str(path)) as reader:
        read = [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in reader]
    # The dropped 0x222 never reached the bus and is not in the record.
    assert read == [*sent, (0x581, False, b"\x60")]
    assert recorder.frames_recorded == 5


def _frame(can_id: int, at_s: float) -> CanFrame:
    return CanFrame(
        can_id=can_id,
        data=bytes([can_id & 0xFF]),
        is_extended_id=False,
        received_at_s=at_s,
        delivered_at_s=at_s,
        sender="test",
    )


def test_stamps_are_epoch_seconds_with_the_date_and_the_origin_in_the_header(
    tmp_path: Path,
) -> None:
    path = tmp_path / "can.asc"
    # a hub clock of a few seconds (a virtual one starts at 0), put on today's epoch;
    # the first frame falls 5.7 ms after a whole second: python-can 4.6 alone would
    # date the trigger block ".5" (read back as 500 ms) and start it 0.7 ms early
    offset_s = math.floor(time.time()) + 0.0057 - 2.0
    stamps_s = [2.0, 2.000335, 2.25, 3.5, 3.5, 7.123456]
    with CanRecorder(path=path, epoch_offset_s=offset_s, notes=("time virtual: a note",)) as rec:
        for k, at_s in enumerate(stamps_s[:3]):
            rec(_frame(0x181 + k, at_s))
        rec.mark_origin(clock_s=2.6)
        for k, at_s in enumerate(stamps_s[3:]):
            rec(_frame(0x281 + k, at_s))
    lines = path.read_text().splitlines()
    header = lines[: lines.index(next(ln for ln in lines if ln.startswith("Begin Triggerblock")))]
    assert "// time virtual: a note" in header
    origin = next(ln for ln in header if ln.startswith("// plant time origin"))
    assert f"epoch {2.6 + offset_s:.6f} s" in origin
    assert "hub clock 2.600000 s" in origin
    with can.ASCReader(str(path), relative_timestamp=False) as reader:
        read = list(reader)
    assert [m.arbitration_id for m in read] == [0x181, 0x182, 0x183, 0x281, 0x282, 0x283]
    # absolute stamps read back are the epoch instants recorded (to the file's 1 us)
    for message, at_s in zip(read, stamps_s, strict=True):
        assert message.timestamp == pytest.approx(at_s + offset_s, abs=2e-6)
    first = datetime.fromtimestamp(read[0].timestamp)
    assert first.date() == date.today() or (date.today() - first.date()).days == 1
    with can.ASCReader(str(path)) as reader:
        relative = [m.timestamp for m in reader]
    assert relative == sorted(relative)  # in order, from the trigger block's start


def test_without_an_origin_the_header_says_it_was_not_reached(tmp_path: Path) -> None:
    path = tmp_path / "can.asc"
    with CanRecorder(path=path, epoch_offset_s=1e9) as rec:
        rec(_frame(0x701, 1.0))
    text = path.read_text()
    assert "// plant time origin: not reached" in text
    with can.ASCReader(str(path), relative_timestamp=False) as reader:
        (message,) = list(reader)
    assert message.timestamp == pytest.approx(1e9 + 1.0, abs=2e-6)
