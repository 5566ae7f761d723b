"""Busy processes beside the controller: the ``host_load`` fault's port.

Each is a Python process of its own (so it competes for a core, not for the rig's GIL),
at the priority it inherits (the controller's, unless ``process.realtime_priority`` set
the controller's higher), busy for ``duty`` of every 10 ms and asleep for the rest. It
ends when the fault ends (the rig ends it by its PID), when the rig process goes (it
watches its parent every period), and in any case after ``MAX_LIFETIME_S`` of wall time:
a run cut short by a kill leaves no busy loop behind for long.

With ``share_cpu_with`` (the controller's PID) the busy processes and every thread of
the controller are pinned to one CPU, the last the controller may run on, for the
fault's duration: the controller's host is busy, as a cabinet's IPC shared with other
software is, while the rig, which stands in for the plant, the gateway and the drives
(hardware of their own on a real line), keeps the other cores. Without it, on a 2-core
machine a busy loop slows the emulated gateway as much as the controller, and the
controller's Modbus timeouts then measure the rig. The controller's threads get their
CPU sets back at the end.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Callable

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


def _threads(pid: int) -> list[int]:
    """The thread ids of process ``pid`` (empty when it is gone)."""
    try:
        return [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return []


class BusyProcesses:
    """Starts and ends the busy processes of one run (every one by its PID).

    ``share_cpu_with``: gives the PID whose CPU the busy processes share (None: no
    pinning; the scheduler places them).
    """

    def __init__(self, share_cpu_with: Callable[[], int | None] | None = None) -> None:
        self._running: list[subprocess.Popen[bytes]] = []
        self._share_cpu_with = share_cpu_with

    @property
    def pids(self) -> tuple[int, ...]:
        """The PIDs of the busy processes running now."""
        return tuple(p.pid for p in self._running if p.poll() is None)

    def start(self, *, processes: int, duty: float, share_cpu: bool = False) -> Undo:
        """Start ``processes`` busy processes (``duty`` of every 10 ms busy), with
        ``share_cpu`` pinned with the shared PID to its last CPU; returns what ends
        them."""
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
        restore = self._pin(started) if share_cpu else (lambda: None)

        def end() -> None:
            self._end(started)
            restore()

        return end

    def _pin(self, started: list[subprocess.Popen[bytes]]) -> Callable[[], None]:
        """Pin ``started`` and the shared PID's threads to its last CPU; returns what
        gives those threads their CPU sets back."""
        pid = None if self._share_cpu_with is None else self._share_cpu_with()
        if pid is None:
            return lambda: None
        try:
            cpu = {max(os.sched_getaffinity(pid))}
        except OSError:
            return lambda: None  # gone already: nothing to share
        saved: dict[int, set[int]] = {}
        for tid in _threads(pid):
            try:
                saved[tid] = os.sched_getaffinity(tid)
                os.sched_setaffinity(tid, cpu)
            except OSError:
                saved.pop(tid, None)  # the thread ended meanwhile
        for process in started:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(process.pid, cpu)

        def restore() -> None:
            # threads started meanwhile inherited the one CPU: give them the process's
            # first thread's old set too
            every = saved.get(pid, set(range(os.cpu_count() or 1)))
            for tid in _threads(pid):
                with contextlib.suppress(OSError):
                    os.sched_setaffinity(tid, saved.get(tid, every))

        return restore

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
