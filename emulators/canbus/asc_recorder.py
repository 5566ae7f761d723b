"""Records every frame the hub carries to a Vector ASC file with python-can's ASC writer.

The file is the run's ``can.asc`` (docs/architecture.md, "Runs, files and names"). A
frame's instant is the hub's clock when the frame went onto the bus (after any delay
fault); the file stamps it in wall-clock epoch seconds, ``clock + epoch_offset_s``, so
that the trigger block carries the run's date and an ASC reader's absolute timestamps
are epoch seconds. The writer makes the stamps in the body relative to the trigger
block's start (a whole millisecond, see :class:`_AscWriter`). The header's comment lines
say what the stamps are and, once :meth:`CanRecorder.mark_origin` is called, the
plant-time origin on the same scale. Frames lost to a bus fault never reached the bus
and are not recorded (the hub counts them instead).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from types import TracebackType
from typing import Any

import can

from common.errors import RigError
from emulators.canbus.hub import CanFrame

# The plant-time origin's header line is written as a placeholder of this width and
# overwritten in place when the origin is known: the header stays at the top of a file
# that is written as the run goes (and readable when a run is cut short).
ORIGIN_LINE_WIDTH = 100
ORIGIN_PENDING = "// plant time origin: not reached"


class CanRecorderError(RigError):
    """The ASC file could not be written."""


def frame_to_message(frame: CanFrame, *, epoch_offset_s: float = 0.0) -> can.Message:
    """The python-can message for a hub frame (timestamp: the delivery instant, s, plus
    ``epoch_offset_s``)."""
    return can.Message(
        timestamp=frame.delivered_at_s + epoch_offset_s,
        arbitration_id=frame.can_id,
        is_extended_id=frame.is_extended_id,
        is_error_frame=frame.is_error_frame,
        data=frame.data,
        dlc=len(frame.data),
        is_rx=True,
        channel=0,
    )


class _AscWriter(can.ASCWriter):
    """The seam over python-can 4.6's ASC writer, for two things it gets wrong:

    - its dates carry the milliseconds without leading zeros (5 ms as ``.5``), which its
      own reader (and any ``%f`` parser) reads as 500 ms: here they have three digits;
    - its trigger block starts at the first frame's exact instant but states that instant
      to the millisecond only, so an absolute reading is up to 1 ms early: here the block
      starts at the whole millisecond at or before the first frame, and absolute stamps
      read back are the recorded ones.

    It relies on the writer's ``started``, ``last_timestamp`` and ``header_written``
    (python-can 4.6, pinned in pyproject.toml)."""

    def _format_header_datetime(self, dt: datetime) -> str:
        return dt.strftime(f"%a %b %d %H:%M:%S.{dt.microsecond // 1000:03d} %Y")

    def log_event(self, message: str, timestamp: float | None = None) -> None:
        if not self.header_written and message:
            start_s = math.floor((timestamp or 0.0) * 1000.0) / 1000.0
            self.started = self.last_timestamp = start_s
            date = self._format_header_datetime(datetime.fromtimestamp(start_s))
            self.file.write(f"Begin Triggerblock {date}\n")
            self.header_written = True
            super().log_event("Start of measurement")
        super().log_event(message, timestamp)


class CanRecorder:
    """A hub tap that appends every frame to an ASC file; use as a context manager.

    ``epoch_offset_s`` turns the hub's clock into epoch seconds (0: the file carries the
    hub's clock as it is); ``notes`` are written as comment lines in the header (what the
    stamps mean in this run)."""

    def __init__(
        self, *, path: Path, epoch_offset_s: float = 0.0, notes: Sequence[str] = ()
    ) -> None:
        try:
            self._writer = _AscWriter(str(path))
            self._file: Any = self._writer.file
            for note in (
                f"epoch_s = hub clock_s + {epoch_offset_s:.6f} (stamps below, absolute)",
                *notes,
            ):
                self._file.write(f"// {note}\n")
            self._file.flush()
            self._origin_at = self._file.tell()
            self._file.write(ORIGIN_PENDING.ljust(ORIGIN_LINE_WIDTH) + "\n")
        except OSError as exc:
            raise CanRecorderError(f"cannot open {path} for the CAN record: {exc}") from exc
        self.path = path
        self.epoch_offset_s = epoch_offset_s
        self.frames_recorded = 0

    def __call__(self, frame: CanFrame) -> None:
        """Record ``frame`` (the hub calls this for every delivered frame).

        A data frame's line is built here from python-can's own format
        (``FORMAT_MESSAGE``), as its ``on_message_received`` builds it for the message
        :func:`frame_to_message` makes (channel 0 written as 1, received, a data frame
        of ``len(data)`` bytes), without making that message: it is once per frame
        (tests/canbus/test_asc_recorder.py compares the two files). Error frames take
        python-can's path."""
        if frame.is_error_frame:
            self._writer.on_message_received(
                frame_to_message(frame, epoch_offset_s=self.epoch_offset_s)
            )
        else:
            data = frame.data
            arb_id = f"{frame.can_id:X}x" if frame.is_extended_id else f"{frame.can_id:X}"
            line = self._writer.FORMAT_MESSAGE.format(
                channel=1, id=arb_id, dir="Rx", dtype=f"d {len(data):x}", data=data.hex(" ").upper()
            )
            self._writer.log_event(line, frame.delivered_at_s + self.epoch_offset_s)
        self.frames_recorded += 1

    def mark_origin(self, *, clock_s: float) -> None:
        """Write the plant-time origin (plant time 0 at ``clock_s`` on the hub's clock)
        into its header line. Raises CanRecorderError when the file is closed."""
        line = (
            f"// plant time origin: epoch {clock_s + self.epoch_offset_s:.6f} s "
            f"(hub clock {clock_s:.6f} s)"
        )
        if len(line) > ORIGIN_LINE_WIDTH:
            raise CanRecorderError(f"the origin line is too long for its place: {line!r}")
        if self._file.closed:
            raise CanRecorderError(f"{self.path} is closed: cannot mark the origin")
        end = self._file.tell()
        self._file.seek(self._origin_at)
        self._file.write(line.ljust(ORIGIN_LINE_WIDTH))
        self._file.seek(end)

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self._writer.stop()

    def __enter__(self) -> CanRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
