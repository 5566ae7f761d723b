"""The progress line of a run: in place on a terminal, a line every 2 s otherwise."""

from __future__ import annotations

import sys
import time

BAR_WIDTH = 30


class ProgressLine:
    """One line on standard error, rewritten in place on a terminal (at most every
    0.2 s), a new line every 2 s otherwise; wall time paces the display only."""

    def __init__(self, *, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self._last_print = -1.0

    def due(self, *, force: bool = False) -> bool:
        """Whether a line may be shown now (and, if so, the pacing restarts)."""
        if not self.enabled:
            return False
        now = time.monotonic()
        if not force and now - self._last_print < (0.2 if self.tty else 2.0):
            return False
        self._last_print = now
        return True

    @staticmethod
    def bar(fraction: float) -> str:
        done = min(BAR_WIDTH, int(BAR_WIDTH * fraction))
        return "#" * done + "." * (BAR_WIDTH - done)

    def write(self, line: str) -> None:
        if self.tty:
            sys.stderr.write("\r" + line.ljust(78))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def end(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")


class Progress(ProgressLine):
    def __init__(self, *, duration_s: float, enabled: bool) -> None:
        super().__init__(enabled=enabled)
        self.duration_s = duration_s

    def show(self, *, plant_time_s: float, phase: str, extra: str = "") -> None:
        if not self.due():
            return
        bar = self.bar(plant_time_s / self.duration_s)
        self.write(f"  [{bar}] {plant_time_s:6.2f} / {self.duration_s:.2f} s  {phase} {extra}")
