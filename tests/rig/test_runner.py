"""Closed-loop runs end to end: every file written, nothing left running, and a run cut
short (controller killed, rig interrupted, rig killed) leaves readable files that say so.

These start the real controller as a subprocess against the emulated plant, a few
seconds of real time each."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from rig.cli.execute import execute
from rig.plan.plan import load_plan
from rig.records.schema import read_records
from rig.records.trace import recover

SMOKE = Path(__file__).parent / "data" / "smoke.yaml"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (not yet reaped by a parent that is gone) counts as ended
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def _wait_state(path: Path, state: str, timeout_s: float) -> dict[str, object]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            run = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            run = {}
        if run.get("state") == state:
            return run
        time.sleep(0.05)
    raise AssertionError(f"{path} never reached state {state!r}")


def _gone(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_run_writes_every_file_and_leaves_nothing_running(tmp_path: Path) -> None:
    out = tmp_path / "run"
    outcome = execute(load_plan(SMOKE), out=out, progress=False)
    assert outcome.error is None, outcome.error
    for name in (
        "run.json",
        "plan.json",
        "metrics.json",
        "trace.parquet",
        "modbus.jsonl",
        "can.asc",
        "can.jsonl",
        "outputs.jsonl",
        "events.jsonl",
        "controller.yaml",
        "controller.log",
        "report.html",
        "plot_motion.png",
    ):
        assert (out / name).is_file(), name
    run = json.loads((out / "run.json").read_text())
    assert run["state"] == "complete"
    assert not _alive(int(run["controller_pid"]))
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["schema_version"] == 2
    assert [e["kind"] for e in metrics["expectations"]] == [
        "rig_real_time",
        "run_complete",
        "all_presented",
    ]
    presented = metrics["expectations"][2]["measurements"][0]
    assert presented["unit"] == "1"
    assert presented["limits"] == {"min": 1}
    assert presented["value"] == len(metrics["facts"]["presentations_at_s"]) >= 1
    trace = pq.read_table(out / "trace.parquet")
    # 4 s of plant time recorded (ticks may be skipped under load, not the end)
    assert trace.column("plant_time_s").to_pylist()[-1] >= 4.0
    requests = [json.loads(line) for line in (out / "modbus.jsonl").read_text().splitlines()]
    polls = [r for r in requests if r.get("function_code") == 3]
    # 25 polls a second for 4 s: at least half of them even on a loaded machine
    assert len(polls) >= 50
    # the controller wrote its running lamp (do2) into the output image
    outputs = [json.loads(line) for line in (out / "outputs.jsonl").read_text().splitlines()]
    assert any(o["channel"] == 2 and o["value"] for o in outputs)
    # the bus was recorded (the drives' TPDOs alone are hundreds of frames a second)
    assert (out / "can.asc").stat().st_size > 10_000
    assert "plot_motion.png" in (out / "report.html").read_text()


def test_ports_are_released_after_a_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    execute(load_plan(SMOKE), out=out, progress=False)
    config = (out / "controller.yaml").read_text()
    port = int(config.split("port: ")[1].split()[0])
    with socket.socket() as s, pytest.raises(ConnectionRefusedError):
        s.connect(("127.0.0.1", port))


def test_killed_controller_cuts_the_run_short(tmp_path: Path) -> None:
    out = tmp_path / "run"

    def kill_controller() -> None:
        run = _wait_state(out / "run.json", "running", 60.0)
        time.sleep(1.0)
        os.kill(int(run["controller_pid"]), signal.SIGKILL)  # the PID this run started

    killer = threading.Thread(target=kill_controller)
    killer.start()
    outcome = execute(load_plan(SMOKE), out=out, progress=False)
    killer.join(timeout=60)
    run = json.loads((out / "run.json").read_text())
    assert run["state"] == "cut_short"
    assert "controller exited early" in run["reason"]
    assert not outcome.passed
    verdicts = {j.kind: j for j in outcome.judgements}
    assert not verdicts["run_complete"].passed
    assert "controller exited early" in verdicts["run_complete"].note
    trace = recover(out)
    assert trace.table.num_rows > 100


def _start_rig(out: Path, scenario: Path = SMOKE) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "rig.cli", "run", str(scenario), "--out", str(out), "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_interrupted_rig_stops_the_controller_and_says_so(
    tmp_path: Path, signum: signal.Signals
) -> None:
    out = tmp_path / "run"
    # a fault that switches on at 0.2 s and off at 0.4 s, well before the interrupt
    scenario = yaml.safe_load(SMOKE.read_text())
    scenario["faults"] = [
        {"kind": "noise", "signals": ["lav_trailing"], "rms": 0.01, "at_s": 0.2, "duration_s": 0.2}
    ]
    path = tmp_path / "smoke_fault.yaml"
    path.write_text(yaml.safe_dump(scenario))
    rig = _start_rig(out, path)
    try:
        run = _wait_state(out / "run.json", "running", 60.0)
        time.sleep(1.0)
        rig.send_signal(signum)
        assert rig.wait(timeout=30) == 130
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    assert _gone(int(run["controller_pid"]), 10.0)
    final = json.loads((out / "run.json").read_text())
    assert final["state"] == "cut_short"
    assert final["reason"] == "interrupted"
    assert recover(out).table.num_rows > 0
    # the fault's switches were written when they happened, not at the end of the run
    switched = [(f.fault, f.action) for f in read_records(out).faults]
    assert switched == [("noise", "on"), ("noise", "off")]
    # judged as far as it got: a run cut short never passes
    metrics = json.loads((out / "metrics.json").read_text())
    assert not metrics["passed"]
    kinds = {j["kind"]: j for j in metrics["expectations"]}
    assert not kinds["run_complete"]["passed"]
    assert kinds["run_set_up"]["note"] == "interrupted"
    assert (out / "report.html").is_file()


# real time: the rig must flush its first trace batch within a second of running (under
# -n 2 at load 9 it had not); ci/check runs it one at a time
@pytest.mark.realtime
def test_killed_rig_takes_the_controller_with_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    rig = _start_rig(out)
    try:
        run = _wait_state(out / "run.json", "running", 60.0)
        time.sleep(1.0)
        rig.kill()  # SIGKILL: no clean-up at all
        rig.wait(timeout=30)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    # PR_SET_PDEATHSIG (rig.run.child) kills the controller with the rig; 10 s is for the
    # kernel and a loaded machine to get there
    assert _gone(int(run["controller_pid"]), 10.0)
    trace = recover(out)
    assert not trace.complete  # no trace.parquet: the stream's batches are what is left
    assert trace.table.num_rows >= 250  # at least the first flushed batch (250 ticks)
    assert json.loads((out / "run.json").read_text())["state"] == "running"
