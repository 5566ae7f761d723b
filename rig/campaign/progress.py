"""The progress line of a campaign, in the style of a run's (rig.run.progress): in place
on a terminal, a line every 2 s otherwise."""

from __future__ import annotations

import time
from collections.abc import Callable

from rig.run.progress import ProgressLine


class CampaignProgress(ProgressLine):
    def __init__(self, *, total: int, enabled: bool) -> None:
        super().__init__(enabled=enabled)
        self.total = total
        # wall time paces the display and the ETA only; nothing measured depends on it
        self.started = time.monotonic()

    def eta_s(self, *, done: int) -> float | None:
        """The rest at the pace so far (runs ended per wall second); None before the first."""
        if done <= 0 or done >= self.total:
            return None if done <= 0 else 0.0
        elapsed = time.monotonic() - self.started
        return elapsed / done * (self.total - done)

    def show(
        self, *, done: int, running: Callable[[], int], failed: int, force: bool = False
    ) -> None:
        """``running``: asked only when a line is shown (it asks the scheduler)."""
        if not self.due(force=force):
            return
        bar = self.bar(done / max(1, self.total))
        eta = self.eta_s(done=done)
        eta_text = "--" if eta is None else f"{eta:.0f} s"
        self.write(
            f"  [{bar}] {done}/{self.total} runs  running {running()}, failed {failed}, "
            f"ETA {eta_text}"
        )
