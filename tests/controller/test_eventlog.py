"""The JSON lines event log."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from controller.errors import ControllerError
from controller.eventlog import EventLog


def test_one_json_object_per_line_and_unknown_types_as_text(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    log = EventLog(path=path)
    log.write({"event": "a", "at_s": 1.5})
    log.write({"event": "b", "at_s": 2.0, "path": tmp_path})
    log.close()
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert lines == [
        {"event": "a", "at_s": 1.5},
        {"event": "b", "at_s": 2.0, "path": str(tmp_path)},
    ]


def test_concurrent_writers_do_not_interleave_lines(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    log = EventLog(path=path)

    def writer(n: int) -> None:
        for i in range(200):
            log.write({"event": "w", "at_s": float(i), "writer": n, "pad": "x" * 200})

    threads = [threading.Thread(target=writer, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10.0)
    log.close()
    lines = path.read_text().splitlines()
    assert len(lines) == 800
    assert all(json.loads(line)["event"] == "w" for line in lines)


def test_unwritable_path_is_a_controller_error(tmp_path: Path) -> None:
    with pytest.raises(ControllerError, match="cannot open event log"):
        EventLog(path=tmp_path / "missing-dir" / "events.jsonl")
