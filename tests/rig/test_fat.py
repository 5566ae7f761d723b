"""`hilrig fat` and `hilrig report` on a two-scenario suite: one that passes, one whose
expectation cannot be met; and the rig's controller config against plant.yaml."""

from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from controller.config import PACKAGED_PLANT_CONFIG, endpoint_free, load_config

SMOKE = Path(__file__).parent / "data" / "smoke.yaml"


def _hilrig(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rig.cli", *args],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


# real time, judged by the rig's real-time health (plant lag p99 7.5 ms against 5 ms
# beside other tests under load); ci/check runs it one at a time
@pytest.mark.realtime
def test_fat_writes_junit_and_a_summary_and_report_rebuilds_it(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(SMOKE, suite / "a_smoke.yaml")
    impossible = yaml.safe_load(SMOKE.read_text())
    impossible["name"] = "b_impossible"
    # one box cannot make six presentations: this expectation must fail
    impossible["expect"] = [{"kind": "all_presented", "count": 6}]
    (suite / "b_impossible.yaml").write_text(yaml.safe_dump(impossible))
    out = tmp_path / "fat"
    result = _hilrig("fat", str(suite), "--out", str(out), "--no-progress")
    assert result.returncode == 1, result.stdout + result.stderr
    assert "1 of 2 scenarios passed" in result.stdout
    junit = ET.parse(out / "junit.xml").getroot()
    cases = {c.get("name"): c for c in junit.iter("testcase")}
    assert set(cases) == {"smoke", "b_impossible"}
    assert cases["smoke"].find("failure") is None
    failure = cases["b_impossible"].find("failure")
    assert failure is not None
    assert "objects presented" in (failure.get("message") or "")
    summary = (out / "report.html").read_text()
    assert "1 of 2 scenarios passed" in summary
    assert "smoke/report.html" in summary
    # rebuild from the recorded files alone: same verdicts
    (out / "report.html").unlink()
    (out / "smoke" / "metrics.json").unlink()
    rebuilt = _hilrig("report", str(out))
    assert rebuilt.returncode == 1, rebuilt.stderr
    assert (out / "report.html").is_file()
    assert (out / "smoke" / "metrics.json").is_file()
    assert "1 of 2 scenarios passed" in (out / "report.html").read_text()


def test_rig_config_differs_from_plant_yaml_only_in_endpoints(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = _hilrig("run", str(SMOKE), "--out", str(out), "--no-progress")
    assert (out / "controller.yaml").is_file(), result.stderr
    rig_config = load_config(out / "controller.yaml")
    plant = load_config(PACKAGED_PLANT_CONFIG)
    assert endpoint_free(rig_config) == endpoint_free(plant)
    assert rig_config.gateway.host == "127.0.0.1"
    assert rig_config.can.interface == "socketcand"
    assert plant.gateway.host != rig_config.gateway.host
