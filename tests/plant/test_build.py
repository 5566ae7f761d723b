"""Building the FMU: one declaration, incremental rebuilds, fmpy validate, fmpy compile,
and the signal map held against modelDescription.xml."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from common.signals import SIGNALS
from fmu import build
from fmu.variables import expand

ARCHITECTURE_NAMES = [
    "c1_speed_cmd_m_s",
    "c2_speed_cmd_m_s",
    "singulator_speed_cmd_rad_s",
    "lah1_leading_mA",
    "lah1_trailing_mA",
    "lah2_leading_mA",
    "lah2_trailing_mA",
    "lav_leading_V",
    "lav_trailing_V",
    "c1_speed_m_s",
    "c1_position_m",
    "c1_accel_m_s2",
    "c2_speed_m_s",
    "platform_position_m",
    "singulator_angle_rad",
    *[f"obj{k}_{what}" for k in range(1, 9) for what in ("front_m", "speed_m_s", "slipping")],
]


def test_fmpy_validate_reports_no_problems(fmu_path: Path) -> None:
    assert validate_fmu(str(fmu_path)) == []


def test_model_description_is_the_declaration(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    declared = {v.name: v for v in expand()}
    actual = {v.name: v for v in md.modelVariables}
    assert set(actual) == set(declared)
    for name, var in declared.items():
        assert actual[name].valueReference == var.value_reference, name
        assert actual[name].causality == var.causality, name
        assert actual[name].type == var.type, name
    assert md.coSimulation.canGetAndSetFMUstate
    assert md.coSimulation.canSerializeFMUstate


def test_architecture_contract_names_exist(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    causality = {v.name: v.causality for v in md.modelVariables}
    for name in ARCHITECTURE_NAMES:
        assert name in causality, name
    assert causality["c1_speed_cmd_m_s"] == "input"
    assert causality["obj3_slipping"] == "output"


def test_signal_map_matches_model_description(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    by_name = {v.name: v for v in md.modelVariables}
    for signal in SIGNALS:
        var = by_name[signal.fmu_variable]
        assert var.causality == "output"
        assert var.unit == signal.unit
        array = signal.array
        assert int(by_name[f"{array}_beams"].start) == signal.beams
        assert float(by_name[f"{array}_out_zero"].start) == signal.zero
        assert float(by_name[f"{array}_out_full"].start) == signal.full
    channels = [(s.slot, s.channel) for s in SIGNALS]
    assert len(set(channels)) == len(channels)


def test_fmu_carries_its_sources(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert {
        "conveyor.c",
        "contact.c",
        "platform.c",
        "line_array.c",
        "singulator.c",
        "model.c",
        "fmi2_glue.c",
    } <= set(listed)
    for name in listed:
        assert f"sources/{name}" in names
    assert {"sources/model_variables.h", "sources/model_tables.h", "sources/physics.h"} <= names


def test_rebuild_only_when_a_source_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "src"
    shutil.copytree(build.SOURCE_DIR, src)
    monkeypatch.setattr(build, "SOURCE_DIR", src)
    out = tmp_path / "Plant.fmu"
    first = build.build_fmu(output=out)
    assert first.rebuilt
    again = build.build_fmu(output=out)
    assert not again.rebuilt
    assert again.digest == first.digest
    model_c = src / "conveyor.c"
    model_c.write_text(model_c.read_text() + "\n/* changed */\n")
    changed = build.build_fmu(output=out)
    assert changed.rebuilt
    assert changed.digest != first.digest


def test_missing_compiler_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(build.FmuBuildError, match=r"no C compiler found.*no-such-cc"):
        build.build_fmu(output=tmp_path / "x.fmu", force=True)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(build.FmuBuildError, match=r"cc, gcc, clang.*apt-get install gcc"):
        build.build_fmu(output=tmp_path / "x.fmu", force=True)


def test_cli_says_what_is_missing(tmp_path: Path) -> None:
    env = dict(os.environ, CC="no-such-cc")
    result = subprocess.run(
        [sys.executable, "-m", "rig.cli", "fmu", "build", "--output", str(tmp_path / "p.fmu")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=120,
    )
    assert result.returncode == 2
    assert "no C compiler found" in result.stderr


def test_fmpy_compile_rebuilds_from_the_packed_sources(fmu_path: Path, tmp_path: Path) -> None:
    """`fmpy compile` (CMake) rebuilds the binary from the sources inside the FMU."""
    if shutil.which("cmake") is None:
        pytest.fail("cmake is needed by fmpy compile; it comes with pip's cmake package")
    copy = tmp_path / "ConveyorPlant.fmu"
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(copy, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item.filename))
    result = subprocess.run(
        [sys.executable, "-m", "fmpy", "compile", str(copy)],
        capture_output=True,
        text=True,
        check=False,
        timeout=240,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    with zipfile.ZipFile(copy) as zf:
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in zf.namelist())
    assert validate_fmu(str(copy)) == []
    from fmpy import simulate_fmu

    runs = [
        simulate_fmu(
            str(path),
            stop_time=0.5,
            start_values={"c1_initial_speed_m_s": 0.3},
            output=["obj1_front_m"],
        )
        for path in (copy, fmu_path)
    ]
    # the belt coasts from 0.3 m/s with tau = 0.25 s: the object rides 0.3 * tau (1 - e^-2)
    assert runs[0]["obj1_front_m"][-1] == pytest.approx(0.075 * (1 - 2.718281828459045**-2))
    assert runs[0]["obj1_front_m"][-1] == pytest.approx(runs[1]["obj1_front_m"][-1], abs=1e-9)


def _binary(fmu_path: Path, tmp_path: Path) -> Path:
    """The FMU's shared library, unpacked."""
    with zipfile.ZipFile(fmu_path) as zf:
        name = next(n for n in zf.namelist() if n.startswith("binaries/") and n.endswith(".so"))
        return Path(zf.extract(name, tmp_path))


def test_only_the_fmi2_functions_are_exported(fmu_path: Path, tmp_path: Path) -> None:
    nm = subprocess.run(
        ["nm", "-D", "--defined-only", str(_binary(fmu_path, tmp_path))],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    assert exported, nm
    assert {s for s in exported if not s.startswith("fmi2")} == set()
    # the API an FMI 2.0 Co-Simulation importer calls is all there
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2Terminate",
            "fmi2FreeInstance", "fmi2GetFMUstate", "fmi2SerializeFMUstate"} <= exported  # fmt: skip
    # and fmpy still loads and steps it
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu_path), stop_time=0.01, output=["c1_speed_m_s"])
    assert len(result) > 1


def test_docs_name_the_glibc_the_binary_needs(fmu_path: Path, tmp_path: Path) -> None:
    dump = subprocess.run(
        ["objdump", "-T", str(_binary(fmu_path, tmp_path))],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([\d.]+)", dump)}
    assert versions, dump
    highest = ".".join(str(x) for x in max(versions))
    docs = (Path(__file__).resolve().parents[2] / "docs" / "plant.md").read_text()
    assert f"needs glibc {highest} or later" in docs
    assert f"`GLIBC_{highest}`" in docs
