"""The recorded-run schema: one typed record per kind of thing a run writes, each with
its file, one writer and one reader.

| record | file | what |
|---|---|---|
| :class:`ModbusRecord` | ``modbus.jsonl`` | every Modbus event at the gateway |
| :class:`OutputChange` | ``outputs.jsonl`` | every change of a DO channel of the output image |
| :class:`CanRecord` | ``can.jsonl`` | every CAN frame the hub delivered |
| :class:`RunEvent` | ``events.jsonl`` | the rig's own events (controller started, origin) |
| :class:`FaultEvent` | ``events.jsonl`` | a scheduled fault switched on or off |

Times are the rig clock's (``clock_s``); the run's origin (plant time 0 on that clock) is
in ``run.json`` (:class:`RunInfo`). The truth trace has its own writer and reader
(:mod:`rig.records.trace`). Everything that reads a run goes through :func:`read_records`;
nobody parses these files with string keys of their own.
"""

from __future__ import annotations

import gzip
import json
import math
import shutil
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import IO, Any, ClassVar

_SENDER_JSON: dict[str, str] = {}
"""A CAN sender's name as JSON (a handful of names, each encoded once)."""

MODBUS_FILE = "modbus.jsonl"
OUTPUTS_FILE = "outputs.jsonl"
CAN_FILE = "can.jsonl"
EVENTS_FILE = "events.jsonl"
RUN_FILE = "run.json"

# Function codes that write the output image (FC 5, 6, 15, 16, 23).
WRITE_FUNCTION_CODES = frozenset({5, 6, 15, 16, 23})
READ_REGISTER_FUNCTION_CODES = frozenset({3, 4})


@dataclass(frozen=True, kw_only=True)
class ModbusRecord:
    """One event at the gateway's Modbus interface (the server's ``ModbusEvent``) with
    the instant it was answered. ``kind``: request, connect, disconnect, refused,
    framing_error, reset; ``response``: ok, exception, dropped (requests)."""

    FILE: ClassVar[str] = MODBUS_FILE

    clock_s: float
    kind: str
    client: str = ""
    answered_clock_s: float | None = None
    transaction_id: int | None = None
    unit_id: int | None = None
    function_code: int | None = None
    address: int | None = None
    count: int | None = None
    values: tuple[int, ...] | None = None
    response: str | None = None
    exception_code: int | None = None
    write_address: int | None = None
    written: tuple[int, ...] | None = None
    detail: str = ""

    @property
    def is_request(self) -> bool:
        return self.kind == "request"

    def reads_registers_at(self, address: int) -> bool:
        """A holding/input register read (FC 3 or 4) starting at ``address``."""
        return (
            self.is_request
            and self.function_code in READ_REGISTER_FUNCTION_CODES
            and self.address == address
        )

    @property
    def writes(self) -> bool:
        return self.is_request and self.function_code in WRITE_FUNCTION_CODES

    def to_json(self) -> dict[str, Any]:
        # its fields are numbers, strings and tuples of ints: read them one level deep
        # (asdict copies each tuple element by element, a Modbus record's whole cost)
        doc: dict[str, Any] = {}
        for f in _MODBUS_RECORD_FIELDS:
            value = getattr(self, f.name)
            if value is not None and value != "":
                doc[f.name] = list(value) if isinstance(value, tuple) else value
        return doc

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ModbusRecord:
        doc = dict(doc)
        for key in ("values", "written"):
            if doc.get(key) is not None:
                doc[key] = tuple(doc[key])
        return cls(**doc)


_MODBUS_RECORD_FIELDS = fields(ModbusRecord)


@dataclass(frozen=True, kw_only=True)
class OutputChange:
    """A DO channel of the output image changed (the gateway's record of it)."""

    FILE: ClassVar[str] = OUTPUTS_FILE

    clock_s: float
    slot: int
    channel: int
    value: bool

    def to_json(self) -> dict[str, Any]:
        return _plain(self)

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> OutputChange:
        return cls(
            clock_s=doc["clock_s"], slot=doc["slot"], channel=doc["channel"], value=doc["value"]
        )


@dataclass(frozen=True, kw_only=True)
class CanRecord:
    """A CAN frame as the hub delivered it; ``sender`` is the hub's name of the client."""

    FILE: ClassVar[str] = CAN_FILE

    clock_s: float
    can_id: int
    data: bytes
    sender: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "clock_s": self.clock_s,
            "id": self.can_id,
            "data": self.data.hex(),
            "sender": self.sender,
        }

    def to_line(self) -> str:
        """``json.dumps(self.to_json(), separators=(",", ":"))``, the line of can.jsonl,
        spelled out: it is written for every frame (tests/rig/test_records.py compares
        the two). A finite float's JSON is its repr; anything else takes json's path."""
        clock_s = self.clock_s
        sender = _SENDER_JSON.get(self.sender)
        if sender is None:
            if len(_SENDER_JSON) >= 256:
                _SENDER_JSON.clear()  # a long suite's many client names: kept bounded
            sender = _SENDER_JSON[self.sender] = json.dumps(self.sender)
        if type(clock_s) is not float or not math.isfinite(clock_s) or type(self.can_id) is not int:
            return json.dumps(self.to_json(), separators=(",", ":"))
        return (
            f'{{"clock_s":{clock_s!r},"id":{self.can_id},"data":"{self.data.hex()}",'
            f'"sender":{sender}}}'
        )

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> CanRecord:
        return cls(
            clock_s=doc["clock_s"],
            can_id=doc["id"],
            data=bytes.fromhex(doc["data"]),
            sender=doc.get("sender", ""),
        )


@dataclass(frozen=True, kw_only=True)
class RunEvent:
    """One of the rig's own events: ``controller_started``, ``controller_up``,
    ``origin``...; ``detail`` holds its JSON-ready particulars."""

    FILE: ClassVar[str] = EVENTS_FILE

    clock_s: float
    event: str
    detail: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"clock_s": self.clock_s, "event": self.event, **self.detail}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> RunEvent:
        rest = {k: v for k, v in doc.items() if k not in ("clock_s", "event")}
        return cls(clock_s=doc["clock_s"], event=doc["event"], detail=rest)


@dataclass(frozen=True, kw_only=True)
class FaultEvent:
    """A scheduled fault switched ``on`` or ``off`` at ``plant_time_s`` (``index``: its
    place in the scenario's list; ``detail``: its fields, for ``on``)."""

    FILE: ClassVar[str] = EVENTS_FILE
    EVENT: ClassVar[str] = "fault"

    clock_s: float
    index: int
    fault: str
    action: str
    plant_time_s: float
    detail: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"event": self.EVENT, **_plain(self)}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> FaultEvent:
        return cls(
            clock_s=doc["clock_s"],
            index=doc["index"],
            fault=doc["fault"],
            action=doc["action"],
            plant_time_s=doc["plant_time_s"],
            detail=doc.get("detail", {}),
        )


def _plain(record: Any) -> dict[str, Any]:
    doc = asdict(record)
    for key, value in doc.items():
        if isinstance(value, tuple):
            doc[key] = list(value)
    return doc


# ---------------------------------------------------------------- writing


class JsonLinesWriter:
    """An append-only JSON-lines file; :meth:`flush` pushes what is buffered to the OS.
    A record written after :meth:`close` (a late callback during shutdown) is dropped."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: IO[str] | None = path.open("w", encoding="utf-8")

    def write(self, doc: dict[str, Any]) -> None:
        if self._file is not None:
            self._file.write(json.dumps(doc, separators=(",", ":")) + "\n")

    def write_line(self, line: str) -> None:
        """One line already encoded (a record's ``to_line``)."""
        if self._file is not None:
            self._file.write(line + "\n")

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class RecordWriter:
    """The one writer of a run's JSON-lines files. Events and fault events are flushed
    at once (rare and telling: a run killed at any instant keeps them); the rest when
    :meth:`flush` is called (the plant ticker does, every 50 ms)."""

    def __init__(self, folder: Path) -> None:
        self._files = {
            name: JsonLinesWriter(folder / name)
            for name in (MODBUS_FILE, OUTPUTS_FILE, CAN_FILE, EVENTS_FILE)
        }

    def write(
        self, record: ModbusRecord | OutputChange | CanRecord | RunEvent | FaultEvent
    ) -> None:
        sink = self._files[record.FILE]
        if isinstance(record, CanRecord):
            sink.write_line(record.to_line())
            return
        sink.write(record.to_json())
        if record.FILE == EVENTS_FILE:
            sink.flush()

    def flush(self) -> None:
        for sink in self._files.values():
            sink.flush()

    def close(self) -> None:
        for sink in self._files.values():
            sink.close()


# ---------------------------------------------------------------- reading


def gzip_file(path: Path) -> Path | None:
    """Compress ``path`` to ``path.gz`` (gzip, as ``gzip`` the program does) and remove
    it: a long run's bus record shrinks about tenfold, and ``zcat``, ``jq`` or pandas
    read it as they are. The readers here read either. None when there is no file."""
    if not path.is_file():
        return None
    target = path.with_name(path.name + ".gz")
    partial = path.with_name(path.name + ".gz.partial")
    with path.open("rb") as source, gzip.open(partial, "wb", compresslevel=6) as sink:
        shutil.copyfileobj(source, sink, length=1 << 20)
    partial.replace(target)
    path.unlink()
    return target


def read_json_lines(path: Path) -> Iterator[dict[str, Any]]:
    """The complete lines of a JSON-lines file (or of its gzip copy, ``path.gz``); a
    last line cut by a crash ends it."""
    packed = path.with_name(path.name + ".gz")
    if not path.is_file() and packed.is_file():
        with gzip.open(packed, "rt", encoding="utf-8") as f:
            yield from _json_lines(f)
        return
    if not path.is_file():
        return
    with path.open(encoding="utf-8") as f:
        yield from _json_lines(f)


def _json_lines(f: IO[str]) -> Iterator[dict[str, Any]]:
    for line in f:
        try:
            yield json.loads(line)
        except json.JSONDecodeError:
            return


# The rig's events that the evaluation reads (events.jsonl).
CONTROLLER_CONNECTION = "controller_connection"  # detail: client, the peer HOST:PORT
STOP_REQUESTED = "stop_requested"  # the rig is about to ask the controller to stop


@dataclass(frozen=True, kw_only=True)
class Records:
    """Everything a run's JSON-lines files hold, typed, in the order written."""

    modbus: tuple[ModbusRecord, ...]
    outputs: tuple[OutputChange, ...]
    can: tuple[CanRecord, ...]
    events: tuple[RunEvent, ...]
    faults: tuple[FaultEvent, ...]

    @property
    def controller_clients(self) -> frozenset[str]:
        """The gateway connections the rig found to be the controller's own."""
        return frozenset(
            str(e.detail["client"]) for e in self.events if e.event == CONTROLLER_CONNECTION
        )

    @property
    def stop_requested_clock_s(self) -> float | None:
        """When the rig began to stop the controller (None: it never did)."""
        return next((e.clock_s for e in self.events if e.event == STOP_REQUESTED), None)

    def before(self, clock_s: float) -> Records:
        """What the interfaces carried before ``clock_s`` (the events and faults whole)."""
        return Records(
            modbus=tuple(r for r in self.modbus if r.clock_s < clock_s),
            outputs=tuple(r for r in self.outputs if r.clock_s < clock_s),
            can=tuple(r for r in self.can if r.clock_s < clock_s),
            events=self.events,
            faults=self.faults,
        )


def read_records(folder: Path) -> Records:
    """Read a run folder's JSON-lines files (missing files read as empty)."""
    folder = Path(folder)
    events: list[RunEvent] = []
    faults: list[FaultEvent] = []
    for doc in read_json_lines(folder / EVENTS_FILE):
        if doc.get("event") == FaultEvent.EVENT:
            faults.append(FaultEvent.from_json(doc))
        else:
            events.append(RunEvent.from_json(doc))
    return Records(
        modbus=tuple(ModbusRecord.from_json(d) for d in read_json_lines(folder / MODBUS_FILE)),
        outputs=tuple(OutputChange.from_json(d) for d in read_json_lines(folder / OUTPUTS_FILE)),
        can=tuple(CanRecord.from_json(d) for d in read_json_lines(folder / CAN_FILE)),
        events=tuple(events),
        faults=tuple(faults),
    )


# ---------------------------------------------------------------- run.json


@dataclass(kw_only=True)
class RunInfo:
    """``run.json``: the run's state, rewritten (atomically) at every change of state,
    so that a run killed at any instant leaves one that says how far it got.

    ``state``: starting, waiting_for_controller, running, then complete or cut_short
    (a run whose file still says running was killed). ``origin_clock_s`` is plant time 0
    on the rig clock (None until the plant starts). ``clock_epoch_offset_s`` turns the
    rig clock into wall-clock epoch seconds (epoch = clock + offset: measured when the
    run started, so in virtual time it is the run's wall-clock start plus virtual time);
    ``origin_epoch_s`` is plant time 0 so expressed (can.asc's stamps are on that scale).
    ``provenance``: :class:`rig.records.provenance.Provenance` as JSON."""

    scenario: str
    scenario_path: str
    pid: int
    started_wall_time: str
    state: str = "starting"
    complete: bool = False
    origin_clock_s: float | None = None
    controller_pid: int | None = None
    reason: str | None = None
    controller_exit_code: int | None = None
    ended_wall_time: str | None = None
    health: dict[str, float | int] = field(default_factory=dict)
    drive_tick_overruns: int | None = None
    hub: dict[str, int] = field(default_factory=dict)
    time: str = "real"  # who kept time: "real" or "virtual" (docs/virtual-time.md)
    wall_s: float | None = None  # wall seconds of the run phase
    real_time_factor: float | None = None  # plant seconds per wall second of the run phase
    virtual_time: dict[str, int] = field(default_factory=dict)  # the time master's grants
    # CPU seconds of the run phase: "rig" (this process) and "controller" (its process)
    cpu_s: dict[str, float] = field(default_factory=dict)
    clock_epoch_offset_s: float | None = None
    origin_epoch_s: float | None = None
    provenance: dict[str, Any] = field(default_factory=dict)

    def write(self, folder: Path) -> None:
        partial = Path(folder) / (RUN_FILE + ".partial")
        partial.write_text(json.dumps(asdict(self), indent=2), encoding="utf-8")
        partial.replace(Path(folder) / RUN_FILE)

    @classmethod
    def read(cls, folder: Path) -> RunInfo:
        """Raises FileNotFoundError for a folder without run.json."""
        doc = json.loads((Path(folder) / RUN_FILE).read_text(encoding="utf-8"))
        return cls(**doc)

    def cut_short_reason(self) -> str:
        """Why the run did not complete, also for a rig that was killed (run.json left as
        it was while running)."""
        if self.reason:
            return self.reason
        return f"the rig stopped without finishing (run.json left in state {self.state!r})"
