"""Campaigns on Dask clusters, end to end through `hilrig campaign`: six short runs in
virtual time on a local cluster of two workers, interrupted by Ctrl-C and resumed; the
same six through `--scheduler` on a `dask scheduler` and two `dask worker` processes
started here (127.0.0.1, free ports), one of them killed by its PID mid-run. Each time:
six ordinary run folders (``hilrig report`` re-judges one), a campaign.parquet of six
rows whose values are each run's metrics.json, a junit.xml case per run."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from rig.campaign.results import MARKER_FILE

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "tests" / "rig" / "data" / "smoke.yaml"
RUNS = 6
# a run of the smoke scenario (2.5 s here) takes 6-14 s of wall time in virtual time on
# a loaded 2-core machine; six on two workers 20-45 s
CAMPAIGN_TIMEOUT_S = 240.0

HILRIG = (sys.executable, "-m", "rig.cli")
# `dask scheduler` and `dask worker`, by their modules: the interpreter of the tests
SCHEDULER = (sys.executable, "-m", "distributed.cli.dask_scheduler")
WORKER = (sys.executable, "-m", "distributed.cli.dask_worker")
# one run at a time; no nanny, so that the PID killed is the worker itself
WORKER_OPTIONS = ("--host", "127.0.0.1", "--nthreads", "1", "--no-nanny", "--no-dashboard")

# each test is a campaign or two: 2-4 min at a load average of 11 on 2 cores
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def write_campaign(tmp_path: Path) -> Path:
    path = tmp_path / "six.yaml"
    path.write_text(
        f"""name: six
scenarios: [{SMOKE}]
time: virtual
sweep:
  # the box is presented at 1.9 s of plant time: 2.5 s of run is enough
  - {{field: duration_s, values: [2.5]}}
  - {{name: x0_m, field: "plant.objects[0].x0_m", values: [0.9, 0.95]}}
  - {{name: length_m, field: "plant.objects[0].length_m", values: [0.18, 0.2, 0.22]}}
expect:
  - {{kind: every_run, measurement: all_presented.presented, min: 1}}
  - {{kind: pass_rate, min_fraction: 1.0}}
""",
        encoding="utf-8",
    )
    return path


def hilrig(*args: str, timeout_s: float = CAMPAIGN_TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rig.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def markers(out: Path) -> dict[str, dict[str, Any]]:
    found = {}
    for path in sorted(out.glob(f"*/{MARKER_FILE}")):
        with contextlib.suppress(OSError, ValueError):
            found[path.parent.name] = json.loads(path.read_text())
    return found


def assert_table_is_the_runs(out: Path, *, finished: int = RUNS) -> list[dict[str, Any]]:
    """campaign.parquet holds a row per planned run, and each finished row's values are
    its run folder's metrics.json, read here independently."""
    rows = pq.read_table(out / "campaign.parquet").to_pylist()
    assert len(rows) == RUNS
    done = [r for r in rows if r["status"] == "finished"]
    assert len(done) == finished
    for row in done:
        metrics = json.loads((out / row["run_id"] / "metrics.json").read_text())
        assert row["passed"] is metrics["passed"]
        assert row["complete"] is metrics["complete"]
        compared = 0
        for expectation in metrics["expectations"]:
            assert row[f"{expectation['kind']}.passed"] is expectation["passed"]
            for m in expectation["measurements"]:
                assert row[f"{expectation['kind']}.{m['name']}"] == m["value"]
                compared += 1
        assert compared >= 4  # the rig's two judgements and the scenario's presented
        plan = json.loads((out / row["run_id"] / "plan.json").read_text())
        objects = plan["scenario"]["plant"]["objects"]
        assert row["param.x0_m"] == objects[0]["x0_m"]
        assert row["param.length_m"] == objects[0]["length_m"]
    return rows


def assert_junit(out: Path) -> None:
    cases = list(ET.parse(out / "junit.xml").getroot().iter("testcase"))
    assert len(cases) == RUNS
    assert all(c.find("failure") is None and c.find("error") is None for c in cases)


def test_local_cluster_interrupted_then_resumed(tmp_path: Path) -> None:
    path = write_campaign(tmp_path)
    out = tmp_path / "out"
    args = ["campaign", str(path), "--out", str(out), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a group of its own, as a terminal's foreground job
    )
    try:
        deadline = time.monotonic() + CAMPAIGN_TIMEOUT_S
        while len(markers(out)) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, "the campaign ended before it was interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group gets it
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stdout + stderr
    assert "campaign: INTERRUPTED" in stdout
    assert "--resume" in stderr
    kept = markers(out)
    assert 2 <= len(kept) < RUNS
    rows = assert_table_is_the_runs(out, finished=len(kept))
    assert {r["status"] for r in rows} == {"finished", "missing"}
    assert (out / "report.html").is_file()
    stamps = {run_id: (out / run_id / MARKER_FILE).stat().st_mtime_ns for run_id in kept}

    # without --resume the folder is refused; with it only the rest run
    refused = hilrig(*args)
    assert refused.returncode == 2
    assert "--resume" in refused.stderr
    resumed = hilrig(*args, "--resume")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"{RUNS - len(kept)} run now, {len(kept)} finished before" in resumed.stdout
    assert set(markers(out)) == {f"{i:04d}_smoke" for i in range(RUNS)}
    for run_id, stamp in stamps.items():  # what had finished was not run again
        assert (out / run_id / MARKER_FILE).stat().st_mtime_ns == stamp
    rows = assert_table_is_the_runs(out)
    assert all(r["passed"] for r in rows)
    assert len({r["worker"] for r in rows}) >= 2
    assert_junit(out)
    # `hilrig report` on the campaign's folder re-judges its runs and rebuilds its files
    (out / "campaign.parquet").unlink()
    rebuilt = hilrig("report", str(out))
    assert rebuilt.returncode == 0, rebuilt.stdout + rebuilt.stderr
    assert "campaign: PASS" in rebuilt.stdout
    assert_table_is_the_runs(out)
    # a run folder of a campaign is an ordinary run folder
    one = out / "0003_smoke"
    (one / "metrics.json").unlink()
    report = hilrig("report", str(one), timeout_s=120)
    assert report.returncode == 0, report.stderr
    assert json.loads((one / "metrics.json").read_text())["passed"] is True


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    """Processes this test starts, each ended by its PID on the way out."""
    started: list[subprocess.Popen[bytes]] = []
    try:
        yield started
    finally:
        for proc in reversed(started):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in reversed(started):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def running_on(out: Path, pid: int) -> str | None:
    """The run that the process ``pid`` is running now (its run.json says so)."""
    for path in out.glob("*/run.json"):
        with contextlib.suppress(OSError, ValueError):
            info = json.loads(path.read_text())
            if info.get("pid") == pid and info.get("state") == "running":
                return path.parent.name
    return None


def test_scheduler_with_a_worker_killed_mid_run(tmp_path: Path) -> None:
    path = write_campaign(tmp_path)
    out = tmp_path / "out"
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    with processes() as started, contextlib.ExitStack() as files:
        scheduler_log = files.enter_context((tmp_path / "scheduler.log").open("wb"))
        started.append(
            subprocess.Popen(
                [*SCHEDULER, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                stdout=scheduler_log,
                stderr=subprocess.STDOUT,
            )
        )
        logs = []
        for i in range(2):
            logs.append(tmp_path / f"worker{i}.log")
            started.append(
                subprocess.Popen(
                    [*WORKER, address, *WORKER_OPTIONS, "--name", f"w{i}"],
                    stdout=files.enter_context(logs[-1].open("wb")),
                    stderr=subprocess.STDOUT,
                )
            )
        workers = started[1:]
        deadline = time.monotonic() + 60
        while not all("Registered to" in log.read_text() for log in logs):
            assert time.monotonic() < deadline, [log.read_text()[-500:] for log in logs]
            time.sleep(0.2)
        campaign = subprocess.Popen(
            [
                *HILRIG,
                "campaign",
                str(path),
                f"--out={out}",
                f"--scheduler={address}",
                "--no-progress",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        started.append(campaign)  # type: ignore[arg-type]
        victim = workers[0]
        killed_run = None
        deadline = time.monotonic() + CAMPAIGN_TIMEOUT_S
        while killed_run is None and campaign.poll() is None:
            assert time.monotonic() < deadline
            killed_run = running_on(out, victim.pid)
            time.sleep(0.1)
        assert killed_run is not None, "the first worker never ran a run"
        time.sleep(1.0)  # well inside the run: its files are half written
        victim.kill()  # SIGKILL by its PID: the worker dies mid-run
        victim.wait()
        stdout, stderr = campaign.communicate(timeout=CAMPAIGN_TIMEOUT_S)
        assert campaign.returncode == 0, stdout + stderr
        assert "on scheduler " + address in stderr
    done = markers(out)
    assert set(done) == {f"{i:04d}_smoke" for i in range(RUNS)}
    # the run the dead worker held was run again, to its end, by the other one
    assert done[killed_run]["pid"] == workers[1].pid
    assert json.loads((out / killed_run / "run.json").read_text())["state"] == "complete"
    rows = assert_table_is_the_runs(out)
    assert all(r["passed"] for r in rows)
    assert_junit(out)
