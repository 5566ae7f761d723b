"""Closed-loop runs in virtual time (docs/virtual-time.md): the same plan twice gives the
same measurements and the same recorded truth, also with busy processes beside it; a
controller that stops asking for time ends the run within seconds, with a message that
names it and nothing left behind."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from rig.cli.execute import execute
from rig.plan.plan import load_plan, load_plans
from rig.plan.scenario import TimeMode
from rig.run.runner import RunError, run_plan_blocking

REPO = Path(__file__).resolve().parents[2]
EXAMPLE3 = REPO / "scenarios" / "paper" / "example3_singulation.yaml"
SPIN = "import time\nt = time.monotonic() + 120\nwhile time.monotonic() < t: pass"
HANG_BOUND_WALL_S = 10.0  # issue 10: a hung controller ends the run within 10 s


@pytest.fixture
def busy_loops() -> Iterator[list[int]]:
    """Two processes that spin for at most 120 s, ended by their PIDs."""
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import time\nt=time.monotonic()+120\nwhile time.monotonic()<t: pass",
            ]
        )
        for _ in range(2)
    ]
    try:
        yield [p.pid for p in procs]
    finally:
        for proc in procs:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()


def _measurements(out: Path) -> dict[str, object]:
    metrics = json.loads((out / "metrics.json").read_text())
    return {
        f"{e['kind']}/{m['name']}": (m["value"], m.get("values"))
        for e in metrics["expectations"]
        for m in e["measurements"]
    }


def test_the_same_plan_twice_gives_the_same_figures_and_truth(
    tmp_path: Path, busy_loops: list[int]
) -> None:
    plan = load_plan(EXAMPLE3).with_time(TimeMode.VIRTUAL)
    first = execute(plan, out=tmp_path / "quiet", progress=False)
    assert first.evaluation is not None, first.error
    # the second run with two busy loops beside it on this 2-core machine
    del busy_loops
    second = execute(plan, out=tmp_path / "busy", progress=False)
    assert second.evaluation is not None, second.error
    a, b = _measurements(first.out), _measurements(second.out)
    assert a == b
    assert len(a) >= 5  # trigger errors, cycle times, ... not an empty comparison
    truth_a = pq.read_table(first.out / "trace.parquet")
    truth_b = pq.read_table(second.out / "trace.parquet")
    assert truth_a.num_rows > 1000
    assert truth_a.equals(truth_b)
    for out in (first.out, second.out):
        info = json.loads((out / "run.json").read_text())
        assert info["time"] == "virtual"
        assert info["real_time_factor"] > 0.0  # how fast: bench/virtual.py


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def hung(config_path: Path) -> list[str]:
    return [sys.executable, "-m", "tests.rig.hung_controller", "--config", str(config_path)]


def test_a_controller_that_stops_asking_for_time_ends_the_run(tmp_path: Path) -> None:
    plan = load_plan(EXAMPLE3).with_time(TimeMode.VIRTUAL)
    out = tmp_path / "hung"
    started = time.monotonic()
    with pytest.raises(RunError, match="did not ask for time") as caught:
        run_plan_blocking(plan, out=out, progress=False, command=hung)
    took_s = time.monotonic() - started
    assert took_s < HANG_BOUND_WALL_S, f"the run took {took_s:.1f} s to end"
    assert "the controller (pid" in str(caught.value)
    info = json.loads((out / "run.json").read_text())
    assert info["state"] == "cut_short"
    pid = info["controller_pid"]
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # no orphan: the controller's process is gone
    port = yaml.safe_load((out / "controller.yaml").read_text())["clock"]["port"]
    assert not _listening(port)  # the time service's port is closed


def test_the_command_line_chooses_virtual_time_and_run_json_says_so(tmp_path: Path) -> None:
    from rig.cli.main import main

    scenario = REPO / "scenarios" / "faults" / "drive_trip.yaml"
    out = tmp_path / "cli"
    code = main(["run", str(scenario), "--time", "virtual", "--out", str(out), "--no-progress"])
    assert code == 0
    info = json.loads((out / "run.json").read_text())
    assert info["time"] == "virtual"
    assert info["virtual_time"]["grants"] > 100  # the controller took its time from the rig
    config = yaml.safe_load((out / "controller.yaml").read_text())
    assert config["clock"]["kind"] == "served"


def test_origin_delay_ticks_moves_plant_time_0_against_the_controllers_polls(
    tmp_path: Path,
) -> None:
    smoke = yaml.safe_load((REPO / "tests" / "rig" / "data" / "smoke.yaml").read_text())
    smoke["duration_s"] = 1.0
    origins, first_polls = [], []
    for ticks in (0, 3):
        smoke["virtual_time"] = {"origin_delay_ticks": ticks}
        path = tmp_path / f"smoke_{ticks}.yaml"
        path.write_text(yaml.safe_dump(smoke))
        out = tmp_path / f"run_{ticks}"
        run_plan_blocking(load_plan(path).with_time(TimeMode.VIRTUAL), out=out, progress=False)
        origin_s = json.loads((out / "run.json").read_text())["origin_clock_s"]
        origins.append(origin_s)
        polls = [
            json.loads(line)["clock_s"]
            for line in (out / "modbus.jsonl").read_text().splitlines()
            if json.loads(line).get("function_code") in (3, 4)
        ]
        first_polls.append(min(p for p in polls if p >= origin_s) - origin_s)
    assert origins[1] - origins[0] == pytest.approx(3 * 0.002, abs=1e-12)
    # the polls keep their schedule: in plant time they come 6 ms earlier (modulo a poll)
    assert (first_polls[0] - first_polls[1]) % 0.04 == pytest.approx(0.006, abs=1e-9)


def test_example2s_short_slip_is_seen_at_the_poll_phase_that_once_missed_it(
    tmp_path: Path,
) -> None:
    # At 9 ticks (18 ms) of delay the broiler's slip at release read as one 15 mm step
    # of its edge against the platform and then held: the drift detector held the step
    # back and re-referenced the edge, and the slip was never alarmed (both of the
    # judge's slip episodes missed). tests/controller/test_velocity.py has the rule.
    scenario = yaml.safe_load((REPO / "scenarios" / "paper" / "example2_platform.yaml").read_text())
    scenario["variants"] = [v for v in scenario["variants"] if v["name"] == "x0_145mm"]
    scenario["duration_s"] = 1.0
    scenario["virtual_time"] = {"origin_delay_ticks": 9}
    path = tmp_path / "example2.yaml"
    path.write_text(yaml.safe_dump(scenario))
    (plan,) = load_plans(path)
    out = tmp_path / "run"
    execute(plan.with_time(TimeMode.VIRTUAL), out=out, progress=False)
    measured = _measurements(out)
    assert measured["slip_detected/slips"][0] == 2
    assert measured["slip_detected/missed"][0] == 0
