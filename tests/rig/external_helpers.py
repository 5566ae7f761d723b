"""What the external-controller tests share: the rig started by hand as a new user
would (`python -m rig.cli.main run ... --controller external`), waiting for its
endpoints, and ending only the processes the test started, by their PIDs."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WAITING = "waiting_for_external_controller"


def env() -> dict[str, str]:
    """This worktree's code first, in every process the test starts."""
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def start_rig(args: list[str], *, log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as sink:
        return subprocess.Popen(
            [sys.executable, "-m", "rig.cli.main", "run", *args, "--no-progress"],
            stdout=sink,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env(),
            cwd=ROOT,
        )


def wait_for_endpoints(out: Path, rig: subprocess.Popen[bytes], *, timeout_s: float) -> None:
    """Until the rig has written controller.yaml and waits for a controller (its
    ``waiting_for_external_controller`` event). Raises AssertionError if the rig ends
    first or the time runs out."""
    deadline = time.monotonic() + timeout_s
    events = out / "events.jsonl"
    while time.monotonic() < deadline:
        assert rig.poll() is None, f"the rig ended first with {rig.returncode}"
        if events.is_file() and WAITING in events.read_text(encoding="utf-8"):
            assert (out / "controller.yaml").is_file()
            return
        time.sleep(0.1)
    raise AssertionError(f"the rig did not wait for a controller within {timeout_s} s")


def end(proc: subprocess.Popen[bytes] | None, *, grace_s: float = 10.0) -> None:
    """End one process the test started, by its PID: SIGTERM, then SIGKILL."""
    if proc is None or proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=grace_s)


def json_lines(path: Path) -> list[dict[str, object]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line]


def peer_hosts(out: Path) -> set[str]:
    """Every peer address the gateway and the hub saw in the run: the gateway's
    clients (modbus.jsonl) and the senders of the frames on the hub (can.jsonl)."""
    hosts = {str(r["client"]).rpartition(":")[0] for r in json_lines(out / "modbus.jsonl")}
    hosts |= {str(r["sender"]).rpartition(":")[0] for r in json_lines(out / "can.jsonl")}
    return hosts - {""}
