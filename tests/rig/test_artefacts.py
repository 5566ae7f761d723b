"""A suite's files read by the tools next door: can.asc by python-can's ASCReader,
trace.parquet by pyarrow, metrics.json by a JSON Schema validator (jsonschema, against
docs/metrics.schema.json), junit.xml by junitparser; and report.html's provenance and
numbers. Every expected value is taken from outside the code under test: the FMU's
model description through fmpy, its digest through hashlib, the versions through
importlib.metadata, the commit through git.

One suite, run once for the module (`hilrig fat` in virtual time, in-process): the smoke
scenario (passes), the same scenario with an expectation it cannot meet (a failure), and
one whose controller hangs before it comes up (a run that cannot be set up: an error)."""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from datetime import datetime
from html.parser import HTMLParser
from importlib import metadata
from pathlib import Path
from typing import Any

import can
import jsonschema
import junitparser
import pyarrow.parquet as pq
import pytest
import yaml
from fmpy import read_model_description

from rig.plant.simulate import ensure_fmu
from rig.records.provenance import PACKAGES
from rig.records.schema import read_records
from rig.report.pages import RunSummary, write_junit
from rig.run import runner
from tests.schemas import validate_metrics

REPO = Path(__file__).resolve().parents[2]
SMOKE = Path(__file__).parent / "data" / "smoke.yaml"
SEED = 4711  # not the default seed: the provenance must carry the scenario's own
HUNG = "c_hung"


def _hung(config_path: Path) -> list[str]:
    return [sys.executable, "-m", "tests.rig.hung_controller", "--config", str(config_path)]


@dataclass(frozen=True)
class Suite:
    source: Path
    out: Path
    exit_code: int
    started_epoch_s: float
    ended_epoch_s: float

    @property
    def smoke(self) -> Path:
        return self.out / "smoke"


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Suite:
    from rig.cli.main import main

    root = tmp_path_factory.mktemp("artefacts")
    source = root / "suite"
    source.mkdir()
    smoke = yaml.safe_load(SMOKE.read_text())
    smoke["seed"] = SEED
    (source / "a_smoke.yaml").write_text(yaml.safe_dump(smoke))
    impossible = copy.deepcopy(smoke)
    impossible["name"] = "b_impossible"
    impossible["expect"] = [{"kind": "all_presented", "count": 6}]  # one box: cannot pass
    (source / "b_impossible.yaml").write_text(yaml.safe_dump(impossible))
    hung = copy.deepcopy(smoke)
    hung["name"] = HUNG
    (source / "c_hung.yaml").write_text(yaml.safe_dump(hung))
    real_run = runner.run_plan_blocking

    def run_plan_blocking(plan: Any, **kwargs: Any) -> runner.RunResult:
        if plan.name == HUNG:
            kwargs["command"] = _hung
        return real_run(plan, **kwargs)

    out = root / "fat"
    started = datetime.now().timestamp()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("rig.cli.execute.run_plan_blocking", run_plan_blocking)
        code = main(["fat", str(source), "--out", str(out), "--time", "virtual", "--no-progress"])
    return Suite(
        source=source,
        out=out,
        exit_code=code,
        started_epoch_s=started,
        ended_epoch_s=datetime.now().timestamp(),
    )


@functools.cache
def _fmu() -> tuple[Path, Any]:
    path = ensure_fmu()
    return path, read_model_description(str(path))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _head() -> str | None:
    if not (REPO / ".git").exists() or shutil.which("git") is None:
        return None
    done = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
        timeout=10,
    )
    return done.stdout.strip()


def _assert_provenance(prov: dict[str, Any], *, scenario: str) -> None:
    """A run's provenance against what the tools outside the rig say."""
    fmu_path, description = _fmu()
    assert prov["project"] == "conveyor-hil"
    assert prov["project_version"] == metadata.version("conveyor-hil")
    assert prov["commit"] == _head()
    assert prov["packages"] == {name: metadata.version(name) for name in PACKAGES}
    assert set(prov["packages"]) >= {"pymodbus", "python-can", "canopen", "fmpy", "numpy"}
    assert prov["scenario"] == scenario
    assert (
        Path(prov["scenario_file"]).name == f"{'a_smoke' if scenario == 'smoke' else scenario}.yaml"
    )
    assert prov["seed"] == SEED
    assert prov["time_mode"] == "virtual"
    assert prov["fmu_guid"] == description.guid
    assert prov["fmu_sha256"] == _sha256(fmu_path)
    assert prov["hostname"]
    assert prov["machine"]
    datetime.fromisoformat(prov["started_wall_time"])


def _run_json(folder: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / "run.json").read_text())
    return doc


def test_the_suite_ran_as_planned(suite: Suite) -> None:
    assert suite.exit_code == 1  # one failure, one error
    assert _run_json(suite.smoke)["state"] == "complete"
    assert _run_json(suite.out / HUNG)["state"] == "cut_short"


# ---------------------------------------------------------------- can.asc


def test_can_asc_stamps_are_dated_epoch_seconds_with_the_origin_in_the_header(
    suite: Suite,
) -> None:
    path = suite.smoke / "can.asc"
    info = _run_json(suite.smoke)
    offset_s = info["clock_epoch_offset_s"]
    with can.ASCReader(str(path), relative_timestamp=False) as reader:
        frames = list(reader)
    recorded = read_records(suite.smoke).can  # the same frames, on the rig clock
    assert len(frames) == len(recorded) > 1000
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps)
    # the reader's absolute stamps are the rig clock put on the epoch (1 us in the file)
    for message, record in zip(frames, recorded, strict=True):
        assert message.arbitration_id == record.can_id
        assert message.timestamp == pytest.approx(record.clock_s + offset_s, abs=2e-6)
    # dated within the run (virtual time: its start plus virtual time, seconds of it)
    assert suite.started_epoch_s - 1.0 <= stamps[0] <= suite.ended_epoch_s
    assert stamps[-1] - stamps[0] < 60.0
    assert datetime.fromtimestamp(stamps[0]).year >= 2024
    text = path.read_text()
    begin = re.search(r"^Begin Triggerblock \w+ (.+)$", text, re.M)
    assert begin is not None
    assert str(datetime.fromtimestamp(stamps[0]).year) in begin.group(1)
    header = text[: begin.start()]
    origin = re.search(
        r"^// plant time origin: epoch ([0-9.]+) s \(hub clock ([0-9.]+) s\)", header, re.M
    )
    assert origin is not None, header
    assert float(origin.group(1)) == pytest.approx(info["origin_epoch_s"], abs=1e-6)
    assert float(origin.group(2)) == pytest.approx(info["origin_clock_s"], abs=1e-6)
    assert info["origin_epoch_s"] == pytest.approx(info["origin_clock_s"] + offset_s)
    assert "// time virtual:" in header


# ---------------------------------------------------------------- trace.parquet


def test_trace_parquet_carries_units_origin_provenance_and_booleans(suite: Suite) -> None:
    table = pq.read_table(suite.smoke / "trace.parquet")
    schema = table.schema
    meta = {k.decode(): json.loads(v) for k, v in (schema.metadata or {}).items()}
    _fmu_path, description = _fmu()
    variables = {v.name: v for v in description.modelVariables}
    plant_columns = [n for n in schema.names if n in variables]
    assert len(plant_columns) >= 20
    for name in plant_columns:
        field = schema.field(name)
        var = variables[name]
        unit = None if field.metadata is None else field.metadata.get(b"unit", b"").decode()
        assert unit == var.unit, name  # None where the model declares no unit
        assert meta["units"][name] == var.unit
        expected = {"Boolean": "bool", "Integer": "int32", "Real": "double"}[var.type]
        assert str(field.type) == expected, name
    assert any(variables[n].type == "Boolean" for n in plant_columns)  # obj1_slipping ...
    assert table.column("obj1_slipping").type == "bool"
    for clock in ("plant_time_s", "rig_time_s"):
        assert schema.field(clock).metadata == {b"unit": b"s"}
    info = _run_json(suite.smoke)
    assert meta["plant_time_origin"] == {
        "clock_s": info["origin_clock_s"],
        "epoch_s": info["origin_epoch_s"],
    }
    _assert_provenance(meta["provenance"], scenario="smoke")
    assert meta["provenance"] == info["provenance"]


# ---------------------------------------------------------------- metrics.json


def test_every_metrics_json_validates_against_the_published_schema(suite: Suite) -> None:
    files = sorted(suite.out.glob("*/metrics.json"))
    assert [p.parent.name for p in files] == ["b_impossible", "smoke"]  # the hung: no run
    for path in files:
        doc = json.loads(path.read_text())
        validate_metrics(doc)
        assert doc["schema_version"] == 2
        assert doc["time"] == "virtual"
        info = _run_json(path.parent)
        assert doc["provenance"] == info["provenance"]
        _assert_provenance(doc["provenance"], scenario=doc["scenario"])
        assert doc["plant_time_origin"]["epoch_s"] == info["origin_epoch_s"]
        for judgement in doc["expectations"]:
            for meas in judgement["measurements"]:
                assert meas["unit"] in {"s", "m", "kg", "N s/m", "1"}
    failed = json.loads((suite.out / "b_impossible" / "metrics.json").read_text())
    presented = next(e for e in failed["expectations"] if e["kind"] == "all_presented")
    assert not presented["passed"]
    assert presented["measurements"][0]["limits"] == {"min": 6}


def test_the_schema_refuses_what_is_not_a_metrics_json(suite: Suite) -> None:
    doc = json.loads((suite.smoke / "metrics.json").read_text())
    broken: list[dict[str, Any]] = []
    no_unit = copy.deepcopy(doc)
    del no_unit["expectations"][0]["measurements"][0]["unit"]
    broken.append(no_unit)
    text_value = copy.deepcopy(doc)
    text_value["expectations"][0]["measurements"][0]["value"] = "2.8 mm"
    broken.append(text_value)
    old_version = copy.deepcopy(doc)
    old_version["schema_version"] = 1
    broken.append(old_version)
    no_seed = copy.deepcopy(doc)
    del no_seed["provenance"]["seed"]
    broken.append(no_seed)
    for bad in broken:
        with pytest.raises(jsonschema.ValidationError):
            validate_metrics(bad)


# ---------------------------------------------------------------- junit.xml


def _properties(element: Any) -> dict[str, str]:
    props = element.child(junitparser.Properties)
    assert props is not None
    return {p.name: p.value for p in props}


def test_junit_xml_has_timestamp_time_hostname_properties_failure_and_error(
    suite: Suite,
) -> None:
    xml = junitparser.JUnitXml.fromfile(str(suite.out / "junit.xml"))
    (ts,) = list(xml)
    assert ts.name == "suite"
    assert ts.tests == 3
    assert ts.failures == 1
    assert ts.errors == 1
    started = datetime.fromisoformat(ts.timestamp)
    assert started.tzinfo is not None
    assert suite.started_epoch_s - 1.0 <= started.timestamp() <= suite.ended_epoch_s
    smoke_info = _run_json(suite.smoke)
    assert ts.hostname == smoke_info["provenance"]["hostname"]
    cases = {c.name: c for c in ts}
    assert set(cases) == {"smoke", "b_impossible", HUNG}
    assert ts.time == pytest.approx(sum(c.time for c in cases.values()), abs=0.01)
    for case in cases.values():
        assert case.time > 0.0
        props = _properties(case)
        prov = _run_json(suite.out / case.name)["provenance"]
        assert props == {
            "scenario_file": prov["scenario_file"],
            "seed": str(SEED),
            "fmu_guid": _fmu()[1].guid,
            "time_mode": "virtual",
        }
    assert cases["smoke"].is_passed
    (failure,) = cases["b_impossible"].result
    assert isinstance(failure, junitparser.Failure)
    assert "objects presented" in (failure.message or "")
    (error,) = cases[HUNG].result
    assert isinstance(error, junitparser.Error)
    assert "did not ask for time" in (error.message or "")
    suite_props = _properties(ts)
    assert suite_props["fmu_sha256"] == _sha256(_fmu()[0])
    assert suite_props["package.python-can"] == metadata.version("python-can")
    assert suite_props["project_version"] == metadata.version("conveyor-hil")


def test_junit_calls_a_run_cut_short_after_its_start_an_error(tmp_path: Path, suite: Suite) -> None:
    folder = tmp_path / "cut"
    shutil.copytree(suite.smoke, folder)
    info = _run_json(folder)
    info.update(state="cut_short", complete=False, reason="controller exited early with code 3")
    (folder / "run.json").write_text(json.dumps(info))
    summary = RunSummary(
        name="cut", folder=folder, passed=False, judgements=[], duration_s=1.5, complete=False
    )
    path = write_junit(tmp_path / "junit.xml", [summary], suite="one")
    (ts,) = list(junitparser.JUnitXml.fromfile(str(path)))
    assert (ts.errors, ts.failures) == (1, 0)
    (case,) = list(ts)
    (error,) = case.result
    assert isinstance(error, junitparser.Error)
    assert "controller exited early with code 3" in (error.message or "")


# ---------------------------------------------------------------- report.html


class _Tables(HTMLParser):
    """The rows of each table of a page, by the table's class: a list of cell texts."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "table":
            self._table = dict(attrs).get("class") or ""
            self.tables.setdefault(self._table, [])
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._table is not None:
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._table is not None:
            self.tables[self._table][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def test_report_html_shows_provenance_and_every_verdicts_numbers(suite: Suite) -> None:
    for name in ("smoke", "b_impossible"):
        page = _Tables()
        page.feed((suite.out / name / "report.html").read_text())
        prov = _run_json(suite.out / name)["provenance"]
        shown = {row[0]: row[1] for row in page.tables["provenance"]}
        assert shown["commit"].startswith(str(prov["commit"] or "not a git checkout"))
        assert shown["FMU SHA-256"] == _sha256(_fmu()[0])
        assert shown["FMU GUID"] == _fmu()[1].guid
        assert shown["seed"] == str(SEED)
        assert shown["time mode"] == "virtual"
        assert prov["hostname"] in shown["machine"]
        for package in PACKAGES:
            assert f"{package} {metadata.version(package)}" in shown["packages"]
        assert metadata.version("conveyor-hil") in shown["project"]
        metrics = json.loads((suite.out / name / "metrics.json").read_text())
        rows = page.tables["numbers"][1:]  # after the header row
        expected = [
            (e["kind"], m["name"], m["unit"], m["value"], m["passed"])
            for e in metrics["expectations"]
            for m in e["measurements"]
        ]
        assert len(rows) == len(expected) >= 3
        for row, (kind, meas, unit, value, passed) in zip(rows, expected, strict=True):
            assert row[:2] == [kind, meas]
            assert row[3] == unit
            assert row[5] == ("PASS" if passed else "FAIL")
            assert value is None or math.isclose(float(row[2]), value, rel_tol=1e-5, abs_tol=1e-9)
