"""Leak checks shared by the test folders: no thread, socket or child process may
outlive a test (STYLE.md: leak checks as autouse fixtures)."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator


def socket_fds() -> set[str]:
    """This process's open sockets (their ``socket:[inode]`` names)."""
    fds = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:"):
            fds.add(target)
    return fds


def children() -> set[int]:
    """Live (not zombie) child processes of this process."""
    me = os.getpid()
    kids = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == me and fields[0] != "Z":
            kids.add(int(entry))
    return kids


@contextlib.contextmanager
def no_leaks(*, grace_s: float) -> Iterator[None]:
    """Fail if the body leaves a thread, a socket or a child process behind, once
    ``grace_s`` has passed for the libraries' own clean-up (a notifier thread joining,
    a server task closing its socket)."""
    threads_before = set(threading.enumerate())
    sockets_before = socket_fds()
    children_before = children()
    yield
    deadline = time.monotonic() + grace_s
    while True:
        threads = {t for t in set(threading.enumerate()) - threads_before if t.is_alive()}
        sockets = socket_fds() - sockets_before
        kids = children() - children_before
        if not (threads or sockets or kids) or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert not threads, f"threads leaked: {sorted(t.name for t in threads)}"
    assert not sockets, f"sockets leaked: {sorted(sockets)}"
    assert not kids, f"child processes leaked: {sorted(kids)}"
