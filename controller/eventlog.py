"""The JSON lines event log: one JSON object per line, each with ``event`` and ``at_s``.

``at_s`` is the runtime's monotonic clock (s), the same clock as every decision; the
log never adds wall-clock time.  Values that JSON cannot hold are written with str().
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import Any, TextIO

from controller.errors import ControllerError


class EventLog:
    """Append-only JSON lines writer (thread-safe).

    Args:
        path: file to append to; ``None`` writes to standard error.

    Raises:
        ControllerError: the file cannot be opened.
    """

    def __init__(self, *, path: str | Path | None) -> None:
        self._lock = threading.Lock()
        self._own = path is not None
        try:
            self._stream: TextIO = (
                open(path, "a", encoding="utf-8") if path is not None else sys.stderr  # noqa: SIM115
            )
        except OSError as exc:
            raise ControllerError(f"cannot open event log {path}: {exc.strerror}") from exc

    def write(self, record: dict[str, Any]) -> None:
        """Write one record as a line and flush."""
        line = json.dumps(record, default=str, sort_keys=False)
        with self._lock:
            self._stream.write(line + "\n")
            self._stream.flush()

    def close(self) -> None:
        """Close the file (standard error is left open)."""
        with self._lock:
            if self._own and not self._stream.closed:
                self._stream.close()
