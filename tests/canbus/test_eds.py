"""The drives' EDS files: loadable by canopen and by eds-utils, carrying the keys CiA 306
requires, honest about their vendor; and docs/canbus.md's two PDO tables (power-on, the
EDS's; after start-up, the controller's) held against the EDS and the controller."""

from __future__ import annotations

import configparser
import re
from datetime import datetime
from pathlib import Path

import canopen
import pytest
from eds_utils.core.file_io.read_eds import read_eds

from controller.drives import DriveRole, build_object_dictionary
from emulators.canbus.drive_roster import CONVEYOR_EDS, SINGULATOR_EDS

REPO = Path(__file__).resolve().parents[2]
EDS_FILES = [CONVEYOR_EDS, SINGULATOR_EDS]

# The entries CiA 306 (DS 306 v1.3, "Electronic data sheet specification for CANopen",
# sections FileInfo and DeviceInfo) lists for an EDS (LastEDS is for a DCF only).
FILE_INFO_KEYS = [
    "FileName",
    "FileVersion",
    "FileRevision",
    "EDSVersion",
    "Description",
    "CreationTime",
    "CreationDate",
    "CreatedBy",
    "ModificationTime",
    "ModificationDate",
    "ModifiedBy",
]
DEVICE_INFO_KEYS = [
    "VendorName",
    "VendorNumber",
    "ProductName",
    "ProductNumber",
    "RevisionNumber",
    "OrderCode",
    "BaudRate_10",
    "BaudRate_20",
    "BaudRate_50",
    "BaudRate_125",
    "BaudRate_250",
    "BaudRate_500",
    "BaudRate_800",
    "BaudRate_1000",
    "SimpleBootUpMaster",
    "SimpleBootUpSlave",
    "Granularity",
    "DynamicChannelsSupported",
    "GroupMessaging",
    "NrOfRXPDO",
    "NrOfTXPDO",
    "LSS_Supported",
]


def _sections(path: Path) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(path, encoding="utf-8")
    return parser


@pytest.mark.parametrize("path", EDS_FILES, ids=lambda p: p.name)
def test_eds_has_every_key_cia_306_requires(path: Path) -> None:
    eds = _sections(path)
    assert [k for k in FILE_INFO_KEYS if k not in eds["FileInfo"]] == []
    assert [k for k in DEVICE_INFO_KEYS if k not in eds["DeviceInfo"]] == []
    assert eds["FileInfo"]["FileName"] == path.name
    # CiA 306's formats: hh:mm(AM|PM), mm-dd-yyyy
    for prefix in ("Creation", "Modification"):
        stamp = f"{eds['FileInfo'][prefix + 'Date']} {eds['FileInfo'][prefix + 'Time']}"
        datetime.strptime(stamp, "%m-%d-%Y %I:%M%p")
    lines = int(eds["Comments"]["Lines"])
    assert [f"Line{i}" for i in range(1, lines + 1)] == list(eds["Comments"].keys())[1:]


@pytest.mark.parametrize("path", EDS_FILES, ids=lambda p: p.name)
def test_eds_utils_reads_it_without_a_complaint(path: Path) -> None:
    eds, errors = read_eds(str(path))
    assert errors == []
    assert eds.device_info.vendor_number == 0
    assert eds.file_info.creation_dt <= eds.file_info.modification_dt


@pytest.mark.parametrize("path", EDS_FILES, ids=lambda p: p.name)
def test_canopen_imports_it_and_the_identity_agrees(path: Path) -> None:
    od = canopen.import_od(str(path), node_id=1)
    info = od.device_information
    # no vendor ID CiA assigned: 0, and the file says why
    assert info.vendor_number == 0 == od[0x1018][1].default
    assert "emulator" in " ".join(_sections(path)["Comments"].values())
    assert info.product_number == od[0x1018][2].default
    assert info.revision_number == od[0x1018][3].default
    assert info.order_code
    assert info.allowed_baudrates == {125_000, 250_000, 500_000, 1_000_000}
    assert (info.nr_of_RXPDO, info.nr_of_TXPDO) == (2, 2)


# ------------------------------------------------------------ docs/canbus.md's tables

ROW = re.compile(r"^\| (C1, C2|drum) \| ([RT]PDO\d) \| (0x[0-9A-F]+)\+n \| ([^|]+) \| (\d+)")


def _doc_table(after: str) -> dict[tuple[str, str], tuple[int, list[tuple[int, int]], int]]:
    """(drive, PDO) -> (COB-ID base, [(index, bits)], transmission type) of the table
    that follows the line starting with ``after`` in docs/canbus.md."""
    text = (REPO / "docs" / "canbus.md").read_text(encoding="utf-8")
    block = text[text.index(after) :].split("\n\n")[1]
    rows = {}
    for line in block.splitlines():
        match = ROW.match(line)
        if match:
            mapped = [
                (int(i, 16), int(b))
                for i, b in re.findall(r"(0x[0-9A-F]{4}) [^,(]+\((\d+)\)", match[4])
            ]
            rows[(match[1], match[2])] = (int(match[3], 16), mapped, int(match[5]))
    assert rows, f"no table after {after!r}"
    return rows


def _maps(
    od: canopen.ObjectDictionary, node_id: int
) -> dict[str, tuple[int, list[tuple[int, int]], int]]:
    """Every PDO of an object dictionary: name -> (COB-ID less the node id, map, type)."""
    out = {}
    for kind, com_base, map_base in (("RPDO", 0x1400, 0x1600), ("TPDO", 0x1800, 0x1A00)):
        for k in range(4):
            if com_base + k not in od:
                continue
            cob = od[com_base + k][1].default
            cob = cob - node_id if isinstance(cob, int) and cob & 0x7F == node_id else cob
            count = od[map_base + k][0].default
            entries = [od[map_base + k][sub].default for sub in range(1, count + 1)]
            mapped = [(e >> 16, e & 0xFF) for e in entries]
            out[f"{kind}{k + 1}"] = (cob, mapped, od[com_base + k][2].default)
    return out


def test_the_power_on_table_is_the_eds() -> None:
    table = _doc_table("Power-on (the EDS defaults):")
    for drive, path in (("C1, C2", CONVEYOR_EDS), ("drum", SINGULATOR_EDS)):
        eds = _maps(canopen.import_od(str(path), node_id=5), 5)
        documented = {pdo: row for (d, pdo), row in table.items() if d == drive}
        assert documented == eds, drive


def test_the_start_up_table_is_what_the_controller_writes() -> None:
    table = _doc_table("After the controller's start-up")
    for drive, role in (("C1, C2", DriveRole.C1), ("drum", DriveRole.SINGULATOR)):
        od = build_object_dictionary(role=role, node_id=5, event_timer_ms=10)
        written = _maps(od, 5)
        documented = {pdo: row for (d, pdo), row in table.items() if d == drive}
        assert documented == written, drive
