"""The `hilrig` command line as a user meets it: --version, ``python -m rig``, the exit
codes, ``hilrig schema`` and the shipped files' schema lines, "did you mean", -k and
--seed, and the one progress display. Most run the command as a subprocess; a run that
must really start uses a copy of the smoke scenario."""

from __future__ import annotations

import importlib
import io
import json
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from emulators.bl20.station import StationError, parse_station
from rig.cli import schema as schema_cli
from rig.run.progress import Progress

REPO = Path(__file__).resolve().parents[2]
SMOKE = Path(__file__).parent / "data" / "smoke.yaml"
# the module, not the function rig.cli re-exports under the same name
cli_main = importlib.import_module("rig.cli.main")
CLI_TIMEOUT_S = 120.0  # interpreter start and imports take 3 s here, more when loaded


def hilrig(*args: str, module: str = "rig.cli") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        check=False,
        cwd=REPO,
    )


def smoke(tmp_path: Path, name: str, **changes: Any) -> Path:
    """A copy of the smoke scenario named ``name`` with ``changes`` to its fields."""
    data = yaml.safe_load(SMOKE.read_text(encoding="utf-8"))
    data.update(name=name, **changes)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


# ------------------------------------------------------------------ --version, -m rig


def test_version_of_hilrig_python_m_rig_and_the_controller() -> None:
    from importlib.metadata import version

    expected = version("conveyor-hil")
    assert hilrig("--version").stdout.strip() == f"hilrig {expected}"
    assert hilrig("--version", module="rig").stdout.strip() == f"hilrig {expected}"
    controller = hilrig("--version", module="controller.main")
    assert controller.returncode == 0, controller.stderr
    # argparse's version action runs before --config's "required" check
    assert controller.stdout.strip() == f"singulator-controller {expected}"


def test_python_m_rig_is_hilrig() -> None:
    via_rig = hilrig("schema", "station", module="rig")
    assert via_rig.returncode == 0, via_rig.stderr
    assert via_rig.stdout == schema_cli.schema_text("station")

    def commands(text: str) -> list[str]:
        return re.findall(r"^    (\w+) {2,}\S", text, re.MULTILINE)

    listed = commands(hilrig("--help", module="rig").stdout)
    assert listed == commands(hilrig("--help").stdout)
    assert {
        "fmu",
        "plant",
        "run",
        "fat",
        "report",
        "campaign",
        "gateway",
        "canbus",
        "schema",
    } <= set(listed)


# ------------------------------------------------------------------------ exit codes


def test_usage_errors_exit_2() -> None:
    assert hilrig("run").returncode == 2  # missing argument
    assert hilrig("no-such-command").returncode == 2
    assert hilrig("schema", "no-such-kind").returncode == 2


def test_a_scenario_file_that_does_not_validate_exits_2_with_a_hint(tmp_path: Path) -> None:
    path = smoke(tmp_path, "typo")
    text = path.read_text(encoding="utf-8").replace("duration_s:", "duraton_s:")
    path.write_text(text, encoding="utf-8")
    result = hilrig("run", str(path), "--dry-run")
    assert result.returncode == 2, result.stdout + result.stderr
    line = next(i for i, t in enumerate(text.splitlines(), start=1) if "duraton_s" in t)
    assert f"{path}:{line}: duraton_s: Extra inputs are not permitted" in result.stderr
    assert "(did you mean 'duration_s'?)" in result.stderr


def test_a_failing_scenario_exits_1(tmp_path: Path) -> None:
    # one box in 1.5 s cannot make three presentations
    path = smoke(
        tmp_path, "impossible", duration_s=1.5, expect=[{"kind": "all_presented", "count": 3}]
    )
    result = hilrig(
        "run", str(path), "--time", "virtual", "--no-progress", "--out", str(tmp_path / "o")
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert "objects presented" in result.stdout


def test_the_rig_breaking_exits_3_not_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(args: object) -> int:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(schema_cli, "print_schema", broken)
    assert cli_main.main(["schema", "station"]) == cli_main.EXIT_INTERNAL == 3
    err = capsys.readouterr().err
    assert "ZeroDivisionError: a bug" in err
    assert "internal error" in err


def _run_state(out: Path) -> str | None:
    """run.json's state (written atomically), None before it exists."""
    try:
        return str(json.loads((out / "run.json").read_text(encoding="utf-8"))["state"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return None


def test_sigint_during_a_run_exits_130_and_the_run_keeps_the_seed(tmp_path: Path) -> None:
    path = smoke(tmp_path, "long", duration_s=30.0)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig.cli", "run", str(path), "--time", "real", "--seed", "7",
         "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )  # fmt: skip
    try:
        # interrupted once the run is under way: waiting for the controller or running
        # (on a loaded machine the controller may take long to come up; either will do)
        deadline = time.monotonic() + CLI_TIMEOUT_S
        while _run_state(out) not in ("waiting_for_controller", "running"):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, f"run.json state {_run_state(out)!r}"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)  # our own child, by PID
        _stdout, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert _run_state(out) == "cut_short"
    assert json.loads((out / "run.json").read_text(encoding="utf-8"))["reason"] == "interrupted"
    plan = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    assert plan["scenario"]["seed"] == 7  # --seed reached the run (the smoke file says 0)


# ------------------------------------------------------------------- -k, --seed, fat


def test_fat_k_selects_and_seed_overrides(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in ("drive_a", "drive_b", "modbus_c"):
        smoke(suite, name, seed=1)
    result = hilrig("fat", str(suite), "--out", str(tmp_path / "o"), "-k", "drive", "--dry-run")
    assert result.returncode == 0, result.stderr
    listed = re.findall(r"^(\w+): \w+ time, seed (\d+)", result.stdout, re.MULTILINE)
    assert listed == [("drive_a", "1"), ("drive_b", "1")]
    result = hilrig(
        "fat", str(suite), "--out", str(tmp_path / "o"), "-k", "*_c", "--seed", "42", "--dry-run"
    )
    assert result.returncode == 0, result.stderr
    assert re.findall(r"^(\w+): \w+ time, seed (\d+)", result.stdout, re.MULTILINE) == [
        ("modbus_c", "42")
    ]
    nothing = hilrig("fat", str(suite), "--out", str(tmp_path / "o"), "-k", "zzz", "--dry-run")
    assert nothing.returncode == 2
    assert "no scenario matches -k 'zzz'" in nothing.stderr
    assert not (tmp_path / "o" / "junit.xml").exists()  # a dry run runs nothing


def test_run_k_selects_variants() -> None:
    result = hilrig("run", "scenarios/paper/example2_platform.yaml", "-k", "145", "--dry-run")
    assert result.returncode == 0, result.stderr
    assert re.findall(r"^(\w+):", result.stdout, re.MULTILINE) == ["example2_x0_145mm"]


def test_fat_help_documents_its_arguments() -> None:
    text = hilrig("fat", "--help").stdout
    for part in ("SUITE", "--out", "-k PATTERN", "--seed N", "--time", "--dry-run", "exit codes"):
        assert part in text


# ---------------------------------------------------------------------------- schema

SHIPPED = {
    "scenario": [
        p for p in sorted((REPO / "scenarios").rglob("*.yaml")) if "stations" not in p.parts
    ],
    "controller": sorted((REPO / "controller" / "config").glob("*.yaml")),
    "station": sorted((REPO / "emulators" / "bl20" / "stations").glob("*.yaml"))
    + sorted((REPO / "scenarios").rglob("stations/*.yaml")),
    "campaign": sorted((REPO / "campaigns").glob("*.yaml")),
}


@pytest.mark.parametrize("kind", sorted(SHIPPED))
def test_committed_schema_is_what_the_command_prints(kind: str) -> None:
    result = hilrig("schema", kind)
    assert result.returncode == 0, result.stderr
    committed = (REPO / "docs" / "schemas" / f"{kind}.schema.json").read_text(encoding="utf-8")
    assert result.stdout == committed, (
        f"run: hilrig schema {kind} > docs/schemas/{kind}.schema.json"
    )
    jsonschema.Draft202012Validator.check_schema(json.loads(result.stdout))


@pytest.mark.parametrize("kind", sorted(SHIPPED))
def test_every_shipped_yaml_names_its_schema_and_validates(kind: str) -> None:
    schema = json.loads((REPO / "docs" / "schemas" / f"{kind}.schema.json").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    assert SHIPPED[kind]
    for path in SHIPPED[kind]:
        first = path.read_text(encoding="utf-8").splitlines()[0]
        match = re.fullmatch(r"# yaml-language-server: \$schema=(\S+)", first)
        assert match, f"{path}: first line {first!r}"
        target = (path.parent / match[1]).resolve()
        assert target == (REPO / "docs" / "schemas" / f"{kind}.schema.json").resolve(), path
        errors = [e.message for e in validator.iter_errors(yaml.safe_load(path.read_text()))]
        assert errors == [], path


def test_the_schema_rejects_a_typo_and_a_wrong_type() -> None:
    validator = jsonschema.Draft202012Validator(schema_cli.schema_of("scenario"))
    data = yaml.safe_load(SMOKE.read_text(encoding="utf-8"))
    assert list(validator.iter_errors(data)) == []
    bad = {**data, "duraton_s": 1.0}
    assert any("duraton_s" in e.message for e in validator.iter_errors(bad))
    wrong = {**data, "plant": {"objects": [{"mu_k": "high"}]}}
    assert any(e.json_path == "$.plant.objects[0].mu_k" for e in validator.iter_errors(wrong))
    variants = {**data, "variants": [{"name": "v", "sede": 1}]}
    assert list(validator.iter_errors(variants)) != []


# ---------------------------------------------------------------------- did you mean


def test_did_you_mean_inside_a_fault_and_an_expectation(tmp_path: Path) -> None:
    from rig.plan.plan import load_plans
    from rig.plan.yaml_source import YamlValidationError

    path = smoke(
        tmp_path,
        "typos",
        faults=[{"kind": "wire_break", "signal": "lah1_leading_mA", "at_s": 1.0, "duraton_s": 1}],
        expect=[{"kind": "cycle_time", "target_s": 1.0, "max_error_s": 0.2, "wyh": "x"}],
    )
    with pytest.raises(YamlValidationError) as caught:
        load_plans(path)
    text = str(caught.value)
    assert "faults[0].duraton_s: Extra inputs are not permitted (did you mean 'duration_s'" in text
    assert "expect[0].wyh: Extra inputs are not permitted (did you mean 'why'?)" in text


def test_did_you_mean_in_a_controller_override(tmp_path: Path) -> None:
    from rig.plan.plan import load_plans
    from rig.plan.yaml_source import YamlValidationError

    path = smoke(tmp_path, "override", controller={"gateway": {"pol_period_s": 0.04}})
    with pytest.raises(YamlValidationError) as caught:
        load_plans(path)
    assert "controller.gateway.pol_period_s: Extra inputs are not permitted (did you mean " in str(
        caught.value
    )
    assert "'poll_period_s'" in str(caught.value)


def test_did_you_mean_in_the_controller_config(tmp_path: Path) -> None:
    from controller.config import PACKAGED_PLANT_CONFIG

    path = tmp_path / "plant.yaml"
    path.write_text(PACKAGED_PLANT_CONFIG.read_text().replace("poll_period_s:", "pol_period_s:"))
    result = hilrig("--config", str(path), "--check-config", module="controller.main")
    assert result.returncode == 2
    assert (
        "gateway.pol_period_s: Extra inputs are not permitted (did you mean 'poll_period_s'?)"
        in (result.stderr)
    )


def test_did_you_mean_in_a_station() -> None:
    data = yaml.safe_load((REPO / "emulators/bl20/stations/default.yaml").read_text())
    data["gatway"] = data.pop("gateway")
    with pytest.raises(StationError, match=r"gatway: .*\(did you mean 'gateway'\?\)"):
        parse_station(data, source="default.yaml")


def test_no_hint_when_nothing_is_close(tmp_path: Path) -> None:
    from rig.plan.plan import load_plans
    from rig.plan.yaml_source import YamlValidationError

    path = smoke(tmp_path, "far", zzzzzz=1)
    with pytest.raises(YamlValidationError) as caught:
        load_plans(path)
    assert "zzzzzz: Extra inputs are not permitted" in str(caught.value)
    assert "did you mean" not in str(caught.value)


# -------------------------------------------------------------------------- progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_in_place_on_a_terminal_and_lines_otherwise(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for stream, tty in ((_Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr(sys, "stderr", stream)
        show = Progress(duration_s=2.0, enabled=True)
        show.show(plant_time_s=1.0, phase="running")
        show.end()
        text = stream.getvalue()
        assert "1.00 / 2.00 s  running" in text
        if tty:
            assert text.startswith("\r")
            assert text.endswith("\n")
            assert text.count("\n") == 1
        else:
            assert "\r" not in text
            assert text.endswith("\n")


def test_plant_simulate_uses_the_same_progress_display(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rig.plant.setups import SETUPS

    assert cli_main.main(["plant", "simulate", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    stop_s = SETUPS["example1"]().stop_time_s
    # not a terminal: whole lines, the run's own format
    line = rf"^  \[[#.]{{30}}\] +\d+\.\d\d / {stop_s:.2f} s  simulating"
    assert re.search(line, err, re.MULTILINE), err
    assert "\r" not in err


def test_gateway_serves_the_default_station_without_station() -> None:
    result = hilrig("gateway", "--port", "0", "--duration-s", "0.3")
    assert result.returncode == 0, result.stderr
    assert re.search(r"station 'default' on 127\.0\.0\.1:\d+", result.stdout), result.stdout


def test_fat_jobs_runs_virtual_plans_side_by_side_as_one_at_a_time_would(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in ("jobs_a", "jobs_b", "jobs_c"):
        smoke(suite, name, seed=1)
    one, two = tmp_path / "one", tmp_path / "two"
    serial = hilrig("fat", str(suite), "--out", str(one), "--time", "virtual", "--no-progress")
    assert serial.returncode == 0, serial.stdout + serial.stderr
    side = hilrig(
        "fat", str(suite), "--out", str(two), "--time", "virtual", "--jobs", "2", "--no-progress"
    )
    assert side.returncode == 0, side.stdout + side.stderr
    assert "3 of 3 scenarios passed" in side.stdout
    for name in ("jobs_a", "jobs_b", "jobs_c"):
        # virtual time: the same metrics whatever ran beside the run
        a = json.loads((one / name / "metrics.json").read_text())
        b = json.loads((two / name / "metrics.json").read_text())
        for doc in (a, b):
            doc.pop("provenance")
            doc.pop("plant_time_origin")
        assert a == b
    junit = ET.parse(two / "junit.xml").getroot()
    assert [c.get("name") for c in junit.iter("testcase")] == ["jobs_a", "jobs_b", "jobs_c"]


def test_fat_jobs_refuses_real_time_and_a_bad_count(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    smoke(suite, "jobs_real", seed=1)
    real = hilrig("fat", str(suite), "--out", str(tmp_path / "o"), "--time", "real", "--jobs", "2")
    assert real.returncode == 2, real.stdout + real.stderr
    assert "--jobs 2 runs only virtual-time plans" in real.stderr
    assert "jobs_real" in real.stderr
    zero = hilrig("fat", str(suite), "--out", str(tmp_path / "o"), "--jobs", "0")
    assert zero.returncode == 2
    assert "--jobs must be within 1..32" in zero.stderr
    assert not (tmp_path / "o" / "junit.xml").exists()  # nothing ran
