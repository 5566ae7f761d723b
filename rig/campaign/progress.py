"""The progress line of a campaign, in the style of a run's (rig.run.progress): in place
on a terminal, a line every 2 s otherwise."""

from __future__ import annotations

import sys
import time


class CampaignProgress:
    def __init__(self, *, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        # wall time paces the display and the ETA only; nothing measured depends on it
        self.started = time.monotonic()
        self._last_print = -1.0

    def eta_s(self, *, done: int) -> float | None:
        """The rest at the pace so far (runs ended per wall second); None before the first."""
        if done <= 0 or done >= self.total:
            return None if done <= 0 else 0.0
        elapsed = time.monotonic() - self.started
        return elapsed / done * (self.total - done)

    def show(self, *, done: int, running: int, failed: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_print < (0.2 if self.tty else 2.0):
            return
        self._last_print = now
        width = 30
        filled = min(width, int(width * done / max(1, self.total)))
        bar = "#" * filled + "." * (width - filled)
        eta = self.eta_s(done=done)
        eta_text = "--" if eta is None else f"{eta:.0f} s"
        line = (
            f"  [{bar}] {done}/{self.total} runs  running {running}, failed {failed}, "
            f"ETA {eta_text}"
        )
        if self.tty:
            sys.stderr.write("\r" + line.ljust(78))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def end(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")
