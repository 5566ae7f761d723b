"""Records every frame the hub carries to a Vector BLF file with python-can's BLF writer.

BLF (Binary Logging Format) is the compact one of python-can's formats: frames are
packed in zlib-compressed containers, about a fifth of the ASC text for the rig's
traffic. The rig writes it instead of ``can.asc`` for stream runs, which may last an
hour (docs/scenarios.md, "Streams"). Vector's CANalyzer and CANoe read it, and so do
python-can's ``can.BLFReader`` and ``python -m can.logconvert`` (to ASC, for instance).

Stamps are as in ``can.asc``: the hub's delivery instant plus ``epoch_offset_s``
(epoch seconds). BLF has no place for comment lines: what the stamps are and the
plant-time origin are in ``run.json`` (``clock_epoch_offset_s``, ``origin_epoch_s``).
The writer keeps the container it is filling in memory (128 KiB of frames, about a
second of the rig's bus): a rig that is killed loses at most that much of the file,
and the file's header (its frame count and end time) is written when it is closed.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import can

from emulators.canbus.asc_recorder import CanRecorderError, frame_to_message
from emulators.canbus.hub import CanFrame


class BlfRecorder:
    """A hub tap that appends every frame to a BLF file; use as a context manager."""

    def __init__(self, *, path: Path, epoch_offset_s: float = 0.0) -> None:
        try:
            self._writer = can.BLFWriter(str(path))
        except OSError as exc:
            raise CanRecorderError(f"cannot open {path} for the CAN record: {exc}") from exc
        self.path = path
        self.epoch_offset_s = epoch_offset_s
        self.frames_recorded = 0

    def __call__(self, frame: CanFrame) -> None:
        """Record ``frame`` (the hub calls this for every delivered frame)."""
        self._writer.on_message_received(
            frame_to_message(frame, epoch_offset_s=self.epoch_offset_s)
        )
        self.frames_recorded += 1

    def mark_origin(self, *, clock_s: float) -> None:
        """Nothing to write: BLF carries no comments (the origin is in run.json)."""

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self._writer.stop()

    def __enter__(self) -> BlfRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
