"""The ASC recorder's own line for a data frame equals python-can's for the same frame."""

from __future__ import annotations

import random
from pathlib import Path

from emulators.canbus.asc_recorder import CanRecorder, frame_to_message
from emulators.canbus.hub import CanFrame


class _ByPythonCan(CanRecorder):
    """The recorder as it was: every frame through python-can's on_message_received."""

    def __call__(self, frame: CanFrame) -> None:
        self._writer.on_message_received(
            frame_to_message(frame, epoch_offset_s=self.epoch_offset_s)
        )
        self.frames_recorded += 1


def _frames() -> list[CanFrame]:
    rng = random.Random(7)
    frames = []
    t_s = 0.00011
    for k in range(3000):
        extended = k % 97 == 5
        can_id = rng.randrange(0x20000000 if extended else 0x800)
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
        t_s += rng.choice((0.000111, 0.000222, 0.002, 0.0))
        frames.append(
            CanFrame(
                can_id=can_id,
                data=data,
                is_extended_id=extended,
                received_at_s=t_s,
                delivered_at_s=t_s,
                sender="x",
                is_error_frame=k % 501 == 300,
            )
        )
    return frames


def test_the_file_is_python_cans_byte_for_byte(tmp_path: Path) -> None:
    frames = _frames()
    assert any(f.is_extended_id for f in frames)
    assert any(not f.data for f in frames)
    assert any(f.is_error_frame for f in frames)
    for name, kind in (("own.asc", CanRecorder), ("python-can.asc", _ByPythonCan)):
        with kind(path=tmp_path / name, epoch_offset_s=1797795723.1440678, notes=("n",)) as rec:
            rec.mark_origin(clock_s=0.66)
            for frame in frames:
                rec(frame)
        assert rec.frames_recorded == len(frames)
    # the header's first line is the wall-clock date the file was opened
    own = (tmp_path / "own.asc").read_text().partition("\n")[2]
    theirs = (tmp_path / "python-can.asc").read_text().partition("\n")[2]
    assert own.count("\n") > len(frames)
    assert own == theirs
