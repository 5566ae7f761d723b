"""The BLF record of a stream run reads back with python-can's own BLF reader (the
neighbour tool's view): every frame, its identifier, data and epoch stamp; and it is
several times smaller than the ASC text of the same frames."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from emulators.canbus.asc_recorder import CanRecorder
from emulators.canbus.blf_recorder import BlfRecorder
from emulators.canbus.hub import CanFrame

EPOCH_OFFSET_S = 1_797_000_000.0


def _frames(n: int) -> list[CanFrame]:
    return [
        CanFrame(
            can_id=0x181 + (i % 3),
            data=bytes([(i * 7 + j) % 256 for j in range(8)][: 2 + i % 7]),
            is_extended_id=False,
            received_at_s=10.0 + i * 0.0013,
            delivered_at_s=10.0 + i * 0.0013,
            sender="127.0.0.1:1",
        )
        for i in range(n)
    ]


def test_blf_reads_back_frame_for_frame(tmp_path: Path) -> None:
    frames = _frames(5000)
    with BlfRecorder(path=tmp_path / "can.blf", epoch_offset_s=EPOCH_OFFSET_S) as rec:
        rec.mark_origin(clock_s=10.0)  # nothing to write; must not fail
        for f in frames:
            rec(f)
    read = list(can.BLFReader(str(tmp_path / "can.blf")))
    assert len(read) == len(frames)
    for got, sent in zip(read, frames, strict=True):
        assert got.arbitration_id == sent.can_id
        assert bytes(got.data) == sent.data
        assert got.timestamp == pytest.approx(sent.delivered_at_s + EPOCH_OFFSET_S, abs=1e-5)


def test_blf_is_smaller_than_asc(tmp_path: Path) -> None:
    frames = _frames(5000)
    with (
        BlfRecorder(path=tmp_path / "can.blf") as blf,
        CanRecorder(path=tmp_path / "can.asc") as asc,
    ):
        for f in frames:
            blf(f)
            asc(f)
    assert (tmp_path / "can.blf").stat().st_size * 3 < (tmp_path / "can.asc").stat().st_size
