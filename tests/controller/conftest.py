"""Leak checks for the controller tests: no thread, socket or child process outlives a test."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator

import pytest

# A test's own clean-up may need a moment (a notifier thread joining, a server task
# closing its socket); 3 s is generous on the noisy 2-core machine and still short.
LEAK_GRACE_S = 3.0


def _socket_inodes() -> set[str]:
    inodes: set[str] = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:"):
            inodes.add(target)
    return inodes


def _children() -> set[int]:
    pids: set[int] = set()
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/children") as fh:
                pids.update(int(p) for p in fh.read().split())
        except OSError:
            continue
    return pids


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail the test if it leaves threads, sockets or child processes behind."""
    threads_before = set(threading.enumerate())
    sockets_before = _socket_inodes()
    children_before = _children()
    yield
    deadline = time.monotonic() + LEAK_GRACE_S
    while True:
        threads = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        sockets = _socket_inodes() - sockets_before
        children = _children() - children_before
        if not (threads or sockets or children) or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert not threads, f"leaked threads: {[t.name for t in threads]}"
    assert not sockets, f"leaked sockets: {sorted(sockets)}"
    assert not children, f"leaked child processes: {sorted(children)}"
