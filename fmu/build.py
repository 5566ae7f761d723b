"""Generate, compile and pack the ConveyorPlant FMU (FMI 2.0 Co-Simulation).

From the one declaration in :mod:`fmu.variables` this writes ``model_variables.h``
(value-reference macros), ``model_tables.h`` (names, causalities, start values) and
``modelDescription.xml``; it compiles ``fmu/src/*.c`` with the machine's C compiler
against fmpy's copy of the FMI 2.0 headers and packs binary, sources and description
into ``build/fmu/ConveyorPlant.fmu``. A digest of every input is kept beside the FMU so
that an unchanged model is not rebuilt.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmu.variables import BOOLEAN_BASE, INTEGER_BASE, ScalarVariable, expand

MODEL_IDENTIFIER = "ConveyorPlant"
SOURCE_DIR = Path(__file__).resolve().parent / "src"
DEFAULT_OUTPUT = Path("build") / "fmu" / f"{MODEL_IDENTIFIER}.fmu"
CFLAGS = (
    "-std=c99",
    "-O2",
    "-fPIC",
    "-shared",
    # Only the FMI API leaves the binary: fmi2Functions.h marks each fmi2* function
    # visibility("default") (FMI2_Export), everything else (model_do_step, object_step,
    # ...) stays inside, so it cannot clash with a symbol of the importer or another FMU.
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Werror",
)
GENERATED = ("model_variables.h", "model_tables.h")


class FmuBuildError(Exception):
    """The FMU could not be generated, compiled or packed; the message says what to do."""


@dataclass(frozen=True, kw_only=True)
class BuildResult:
    fmu_path: Path
    rebuilt: bool
    digest: str


def _macro(var: ScalarVariable) -> str:
    prefix = {"Real": "R_", "Integer": "I_", "Boolean": "B_"}[var.type]
    return prefix + var.name.upper()


def _group_macro(var: ScalarVariable) -> tuple[str, str] | None:
    """For the first member of an object/array group: (group macro, first member macro)."""
    if var.index != 0 or ("{k}" not in var.group and "{a}" not in var.group):
        return None
    prefix = {"Real": "R_", "Integer": "I_", "Boolean": "B_"}[var.type]
    group = var.group.replace("obj{k}", "obj").replace("{a}", "arr")
    return prefix + group.upper(), _macro(var)


def _c_literal(var: ScalarVariable) -> str:
    if var.type == "Real":
        return repr(float(var.start))
    return str(int(var.start))


def _index(var: ScalarVariable) -> int:
    base = {"Real": 0, "Integer": INTEGER_BASE, "Boolean": BOOLEAN_BASE}[var.type]
    return var.value_reference - base


def model_guid(variables: list[ScalarVariable], sources: dict[str, bytes]) -> str:
    """A GUID derived from the declaration and the sources, stable across rebuilds."""
    h = hashlib.sha256()
    for var in variables:
        h.update(repr(var).encode())
    for name in sorted(sources):
        h.update(name.encode())
        h.update(sources[name])
    return "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"


def generate_header(variables: list[ScalarVariable], guid: str) -> str:
    counts = {t: sum(1 for v in variables if v.type == t) for t in ("Real", "Integer", "Boolean")}
    lines = [
        "/* GENERATED from fmu/variables.py by fmu/build.py: do not edit. */",
        "#ifndef CONVEYOR_PLANT_MODEL_VARIABLES_H",
        "#define CONVEYOR_PLANT_MODEL_VARIABLES_H",
        f'#define MODEL_GUID "{guid}"',
        f"#define MODEL_STATE_TAG 0x{int(guid[1:9], 16):08x}u",
        f"#define NUM_REALS {counts['Real']}",
        f"#define NUM_INTEGERS {counts['Integer']}",
        f"#define NUM_BOOLEANS {counts['Boolean']}",
        f"#define INTEGER_BASE {INTEGER_BASE}",
        f"#define BOOLEAN_BASE {BOOLEAN_BASE}",
        "/* indices into ModelState.r / .i / .b */",
    ]
    for var in variables:
        lines.append(f"#define {_macro(var)} {_index(var)}")
        group = _group_macro(var)
        if group:
            lines.append(f"#define {group[0]}(n) ({group[1]} + (n))")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def generate_tables(variables: list[ScalarVariable]) -> str:
    causality = {"parameter": 0, "input": 1, "output": 2}
    lines = [
        "/* GENERATED from fmu/variables.py by fmu/build.py: do not edit. */",
        "#ifndef CONVEYOR_PLANT_MODEL_TABLES_H",
        "#define CONVEYOR_PLANT_MODEL_TABLES_H",
        '#include "model_variables.h"',
    ]
    for kind, ctype, label in (
        ("Real", "double", "REAL"),
        ("Integer", "int", "INTEGER"),
        ("Boolean", "int", "BOOLEAN"),
    ):
        group = [v for v in variables if v.type == kind]
        names = ", ".join(f'"{v.name}"' for v in group)
        starts = ", ".join(_c_literal(v) for v in group)
        causes = ", ".join(str(causality[v.causality]) for v in group)
        lines.append(f"static const char *const {label}_NAMES[NUM_{label}S] = {{{names}}};")
        lines.append(f"static const {ctype} {label}_STARTS[NUM_{label}S] = {{{starts}}};")
        lines.append(f"static const unsigned char {label}_CAUSALITY[NUM_{label}S] = {{{causes}}};")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _xml_start(var: ScalarVariable) -> str:
    if var.type == "Boolean":
        return "true" if var.start else "false"
    if var.type == "Integer":
        return str(int(var.start))
    return repr(float(var.start))


def generate_model_description(
    variables: list[ScalarVariable], guid: str, source_files: list[str]
) -> str:
    units = sorted({v.unit for v in variables if v.unit})
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{MODEL_IDENTIFIER}"',
        f'  guid="{guid}"',
        '  description="Conveyors, spring platform, objects with stick-slip friction, '
        'singulator drum and line arrays (Lee and Foong 2010)"',
        '  generationTool="conveyor-hil fmu/build.py"',
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}"',
        '    canHandleVariableCommunicationStepSize="true"',
        '    canGetAndSetFMUstate="true" canSerializeFMUstate="true"',
        '    canNotUseMemoryManagementFunctions="false">',
        "    <SourceFiles>",
        *[f'      <File name="{name}"/>' for name in source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
        *[f"    <Unit name={quoteattr(u)}/>" for u in units],
        "  </UnitDefinitions>",
        "  <LogCategories>",
        '    <Category name="logStatusError" description="Refused calls and invalid values"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>',
        "  <ModelVariables>",
    ]
    outputs: list[int] = []
    for position, var in enumerate(variables, start=1):
        if var.causality == "parameter":
            attrs = 'causality="parameter" variability="fixed"'
        elif var.causality == "input":
            variability = "continuous" if var.type == "Real" else "discrete"
            attrs = f'causality="input" variability="{variability}"'
        else:
            variability = "continuous" if var.type == "Real" else "discrete"
            attrs = f'causality="output" variability="{variability}"'
            outputs.append(position)
        out.append(
            f"    <ScalarVariable name={quoteattr(var.name)} "
            f'valueReference="{var.value_reference}" {attrs} '
            f"description={quoteattr(var.description)}>"
        )
        type_attrs = []
        if var.causality != "output":
            type_attrs.append(f'start="{_xml_start(var)}"')
        if var.unit and var.type == "Real":
            type_attrs.append(f"unit={quoteattr(var.unit)}")
        out.append(f"      <{var.type} {' '.join(type_attrs)}/>".replace(" />", "/>"))
        out.append("    </ScalarVariable>")
    out += [
        "  </ModelVariables>",
        "  <ModelStructure>",
        "    <Outputs>",
        *[f'      <Unknown index="{i}"/>' for i in outputs],
        "    </Outputs>",
        "    <InitialUnknowns>",
        *[f'      <Unknown index="{i}"/>' for i in outputs],
        "    </InitialUnknowns>",
        "  </ModelStructure>",
        "</fmiModelDescription>",
    ]
    return "\n".join(out) + "\n"


def find_compiler() -> str:
    """The C compiler to use: $CC, else cc, gcc or clang on PATH.

    Raises FmuBuildError naming what is missing when there is none.
    """
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    raise FmuBuildError(
        f"no C compiler found (looked for {', '.join(candidates)} on PATH): the plant FMU is "
        "built from C sources. Install one (Debian: apt-get install gcc libc6-dev) or set CC."
    )


def fmi_header_dir() -> Path:
    """fmpy's copy of the FMI 2.0 headers, the ones `fmpy compile` builds against too."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise FmuBuildError(f"fmpy's FMI headers are missing: {path}/fmi2Functions.h")
    return path


def platform_dir() -> str:
    """FMI 2.0 binaries folder name for this machine."""
    if sys.platform.startswith("linux"):
        return "linux64" if platform.architecture()[0] == "64bit" else "linux32"
    if sys.platform == "darwin":
        return "darwin64"
    return "win64"


def _sources() -> dict[str, bytes]:
    files = sorted(p for p in SOURCE_DIR.iterdir() if p.suffix in (".c", ".h"))
    return {p.name: p.read_bytes() for p in files if p.name not in GENERATED}


def build_fmu(*, output: Path = DEFAULT_OUTPUT, force: bool = False) -> BuildResult:
    """Build the FMU at ``output`` unless an identical build is already there.

    Raises FmuBuildError when no compiler is found or compilation fails.
    """
    variables = expand()
    sources = _sources()
    guid = model_guid(variables, sources)
    c_files = [name for name in sources if name.endswith(".c")]
    header = generate_header(variables, guid)
    tables = generate_tables(variables)
    description = generate_model_description(variables, guid, c_files)
    compiler = find_compiler()
    digest = hashlib.sha256(
        "\n".join([guid, compiler, " ".join(CFLAGS), header, tables, description]).encode()
    ).hexdigest()
    output = Path(output)
    digest_file = output.with_name(output.name + ".digest")
    if (
        not force
        and output.is_file()
        and digest_file.is_file()
        and digest_file.read_text().strip() == digest
    ):
        return BuildResult(fmu_path=output, rebuilt=False, digest=digest)

    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fmu-build-") as tmp:
        work = Path(tmp)
        src = work / "sources"
        src.mkdir()
        for name, content in sources.items():
            (src / name).write_bytes(content)
        (src / "model_variables.h").write_text(header)
        (src / "model_tables.h").write_text(tables)
        binary_dir = work / "binaries" / platform_dir()
        binary_dir.mkdir(parents=True)
        suffix = {"darwin64": ".dylib", "win64": ".dll"}.get(platform_dir(), ".so")
        binary = binary_dir / f"{MODEL_IDENTIFIER}{suffix}"
        command = [
            compiler,
            *CFLAGS,
            f"-I{src}",
            f"-I{fmi_header_dir()}",
            *[str(src / name) for name in c_files],
            "-o",
            str(binary),
            "-lm",
        ]
        result = subprocess.run(command, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise FmuBuildError(
                f"compiling the plant failed ({' '.join(command[:2])} ...):\n{result.stderr}"
            )
        (work / "modelDescription.xml").write_text(description)
        partial = output.with_name(f"{output.name}.{os.getpid()}.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(work / "modelDescription.xml", "modelDescription.xml")
            zf.write(binary, f"binaries/{platform_dir()}/{binary.name}")
            for path in sorted(src.iterdir()):
                zf.write(path, f"sources/{path.name}")
        # rename last: a crash mid-build never leaves a half-written FMU behind
        partial.replace(output)
    digest_file.write_text(digest + "\n")
    return BuildResult(fmu_path=output, rebuilt=True, digest=digest)
