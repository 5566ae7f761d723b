"""The host_load fault's busy processes: busy while on, gone when off, and never left
behind by a rig that dies."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.run.host_load import BusyProcesses


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_busy_processes_burn_cpu_and_end_by_pid() -> None:
    busy = BusyProcesses()
    try:
        end = busy.start(processes=2, duty=1.0)
        pids = busy.pids
        assert len(pids) == 2
        time.sleep(0.6)
        # A busy loop on a core of its own burns ~0.6 s in 0.6 s; on a loaded 2-core
        # machine it still gets a share: 0.05 s is far above what a sleeping process uses.
        assert all(_cpu_s(pid) > 0.05 for pid in pids)
        end()
        assert busy.pids == ()
        assert all(_gone(pid) for pid in pids)
    finally:
        busy.close()


def test_busy_processes_refuse_a_duty_outside_0_to_1() -> None:
    busy = BusyProcesses()
    with pytest.raises(ValueError, match="duty"):
        busy.start(processes=1, duty=0.0)
    assert busy.pids == ()


def test_a_dead_rig_leaves_no_busy_process_behind() -> None:
    # A rig process starts two busy processes and dies without ending them (as on a kill).
    script = (
        "import os, sys\n"
        "from rig.run.host_load import BusyProcesses\n"
        "b = BusyProcesses(); b.start(processes=2, duty=0.2)\n"
        "print(' '.join(map(str, b.pids)), flush=True)\n"
        "os._exit(0)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=30, check=True
    )
    pids = [int(p) for p in out.stdout.split()]
    assert len(pids) == 2
    # each watches its parent every 10 ms; 5 s is the bound on a loaded machine
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not all(_gone(pid) for pid in pids):
        time.sleep(0.05)
    assert all(_gone(pid) for pid in pids)


def test_busy_processes_share_the_controllers_cpu_and_give_it_back() -> None:
    # a stand-in controller with a second thread (the CAN notifier's place)
    controller = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import threading, time\n"
            "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
            "time.sleep(30)\n",
        ]
    )
    busy = BusyProcesses(share_cpu_with=lambda: controller.pid)
    try:
        deadline = time.monotonic() + 10.0
        while len(os.listdir(f"/proc/{controller.pid}/task")) < 2:
            assert time.monotonic() < deadline, "the stand-in's thread did not start"
            time.sleep(0.02)
        before = os.sched_getaffinity(controller.pid)
        end = busy.start(processes=2, duty=0.2, share_cpu=True)
        cpu = {max(before)}
        tids = [int(t) for t in os.listdir(f"/proc/{controller.pid}/task")]
        assert all(os.sched_getaffinity(tid) == cpu for tid in tids)
        assert all(os.sched_getaffinity(pid) == cpu for pid in busy.pids)
        end()
        assert all(os.sched_getaffinity(tid) == before for tid in tids)
        # without share_cpu nothing is pinned
        end = busy.start(processes=1, duty=0.2)
        assert all(os.sched_getaffinity(pid) == before for pid in busy.pids)
        assert os.sched_getaffinity(controller.pid) == before
        end()
    finally:
        busy.close()
        controller.kill()
        controller.wait(timeout=10)
