"""Whose connection is it? The gateway sees a TCP peer (``127.0.0.1:PORT``); the rig
asks the kernel (Linux ``/proc``) which process holds the other end, so that what the
rig judges as the controller's polls and writes are the controller's own, not those of
a second client (an HMI, a test tool) on the same station.

That needs the controller's PID: it holds only for the rig's own subprocess. A
controller the rig did not start (``--controller external``, possibly on another host
or in another network namespace, whose sockets this kernel table does not show) is told
by the station's one-writer rule instead, from its polls and writes
(rig/run/external.py)."""

from __future__ import annotations

import os
from pathlib import Path

PROC = Path("/proc")


def process_tree(pid: int) -> set[int]:
    """``pid`` and its descendants (from each task's ``children``), as far as /proc shows."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        if p in found:
            continue
        found.add(p)
        for children in (PROC / str(p) / "task").glob("*/children"):
            try:
                todo += [int(c) for c in children.read_text().split()]
            except OSError:
                continue
    return found


def _socket_inodes(pids: set[int]) -> set[int]:
    inodes = set()
    for p in pids:
        fd_dir = PROC / str(p) / "fd"
        try:
            names = os.listdir(fd_dir)
        except OSError:
            continue
        for name in names:
            try:
                target = os.readlink(fd_dir / name)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(int(target[8:-1]))
    return inodes


def _tcp_inode(*, local_port: int, remote_port: int) -> int | None:
    """The inode of the TCP socket with that local and remote port (IPv4 or IPv6)."""
    for table in ("net/tcp", "net/tcp6"):
        try:
            lines = (PROC / table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            local, remote, inode = fields[1], fields[2], fields[9]
            if int(local.rsplit(":", 1)[1], 16) == local_port and (
                int(remote.rsplit(":", 1)[1], 16) == remote_port
            ):
                return int(inode)
    return None


def peer_belongs_to(pid: int, *, peer: str, server_port: int) -> bool | None:
    """Whether the peer ``HOST:PORT`` of a connection to ``server_port`` is a socket of
    ``pid`` or its descendants. None when /proc cannot tell (not Linux, or the
    connection already closed)."""
    try:
        peer_port = int(peer.rsplit(":", 1)[1])
    except (IndexError, ValueError):
        return None
    inode = _tcp_inode(local_port=peer_port, remote_port=server_port)
    if inode is None:
        return None
    return inode in _socket_inodes(process_tree(pid))
