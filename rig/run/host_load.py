"""Busy processes beside the controller: the ``host_load`` fault's port.

Each is a Python process of its own (so it competes for a core, not for the rig's GIL),
at the priority it inherits (the controller's, unless ``process.realtime_priority`` set
the controller's higher), busy for ``duty`` of every 10 ms and asleep for the rest. It
ends when the fault ends (the rig ends it by its PID), when the rig process goes (it
watches its parent every period), and in any case after ``MAX_LIFETIME_S`` of wall time:
a run cut short by a kill leaves no busy loop behind for long.
"""

from __future__ import annotations

import os
import subprocess
import sys

from rig.faults.targets import Undo

MAX_LIFETIME_S = 600.0
"""Wall-clock bound of one busy process (s): longer than any run's fault window."""

_PERIOD_S = 0.01

# The child: no imports of the project, so it starts in tens of milliseconds.
_BUSY = f"""
import os, sys, time
duty, parent, life = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
period = {_PERIOD_S}
end = time.monotonic() + life
while time.monotonic() < end and os.getppid() == parent:
    start = time.monotonic()
    while time.monotonic() - start < duty * period:
        pass
    rest = period - (time.monotonic() - start)
    if rest > 0:
        time.sleep(rest)
"""


class BusyProcesses:
    """Starts and ends the busy processes of one run (every one by its PID)."""

    def __init__(self) -> None:
        self._running: list[subprocess.Popen[bytes]] = []

    @property
    def pids(self) -> tuple[int, ...]:
        """The PIDs of the busy processes running now."""
        return tuple(p.pid for p in self._running if p.poll() is None)

    def start(self, *, processes: int, duty: float) -> Undo:
        """Start ``processes`` busy processes (``duty`` of every 10 ms busy); returns
        what ends them."""
        if not 0.0 < duty <= 1.0:
            raise ValueError(f"duty must be in (0, 1], got {duty}")
        started = [
            subprocess.Popen(
                [sys.executable, "-c", _BUSY, str(duty), str(os.getpid()), str(MAX_LIFETIME_S)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(processes)
        ]
        self._running.extend(started)

        def end() -> None:
            self._end(started)

        return end

    def close(self) -> None:
        """End every busy process still running (the run's end, or its teardown)."""
        self._end(list(self._running))

    def _end(self, processes: list[subprocess.Popen[bytes]]) -> None:
        for process in processes:
            if process.poll() is None:
                process.terminate()
        for process in processes:
            try:
                process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=2.0)
            if process in self._running:
                self._running.remove(process)
