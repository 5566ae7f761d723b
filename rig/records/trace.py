"""Crash-safe recording of the plant trace.

Rows are buffered and written as Arrow record batches to an IPC *stream* file
(``trace.arrows``) every ``flush_rows`` rows: a stream stays readable up to its last
complete batch when the process is killed mid-run, which a Parquet file without its
footer does not. :meth:`TraceRecorder.close` then writes ``trace.parquet`` from it.
:func:`recover` reads whatever a cut-short run left.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from pyarrow import ipc

Value = float | int | bool


@dataclass(frozen=True, kw_only=True)
class Recovered:
    table: pa.Table
    complete: bool  # False when the run was cut short (no parquet was written)


def _arrow_type(value: Value) -> pa.DataType:
    if isinstance(value, bool):
        return pa.bool_()
    if isinstance(value, int):
        return pa.int32()
    return pa.float64()


# The trace's schema metadata (docs/scenarios.md, "trace.parquet"): each key's value is
# a JSON document. Each column's own metadata holds its unit under UNIT_KEY.
PROVENANCE_KEY = "provenance"  # rig.records.provenance.Provenance
ORIGIN_KEY = "plant_time_origin"  # {"clock_s", "epoch_s"}: plant time 0
UNITS_KEY = "units"  # {column: unit or null}
UNIT_KEY = b"unit"


class TraceRecorder:
    """Records rows of ``{column: value}`` with a fixed set of columns.

    The schema is taken from the first row (a bool column is Arrow's bool). ``rig_time_s``
    and ``plant_time_s`` are expected among the columns (the rig's clock and the plant
    clock). ``units`` gives the columns' units (the FMU's model description; a column
    not named has none); ``metadata`` the schema's JSON documents, which
    :meth:`set_metadata` can add to until the first row.
    """

    def __init__(
        self,
        folder: Path,
        *,
        flush_rows: int = 250,
        units: Mapping[str, str | None] | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        self.units = dict(units or {})
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.stream_path = self.folder / "trace.arrows"
        self.parquet_path = self.folder / "trace.parquet"
        self.flush_rows = flush_rows
        self._columns: list[str] | None = None
        self._schema: pa.Schema | None = None
        self._rows: dict[str, list[Value]] = {}
        self._buffered = 0
        self._sink: pa.OSFile | None = None
        self._writer: ipc.RecordBatchStreamWriter | None = None

    def append(self, row: Mapping[str, Value]) -> None:
        if self._columns is None:
            self._columns = list(row)
            self._schema = self._make_schema(row)
            self._rows = {n: [] for n in self._columns}
            self._sink = pa.OSFile(str(self.stream_path), "wb")
            self._writer = ipc.new_stream(self._sink, self._schema)
        if list(row) != self._columns:
            raise ValueError(
                f"trace row has columns {sorted(row)}, expected {sorted(self._columns)}"
            )
        for name, value in row.items():
            self._rows[name].append(value)
        self._buffered += 1
        if self._buffered >= self.flush_rows:
            self.flush()

    def set_metadata(self, key: str, doc: Any) -> None:
        """Add a JSON document to the schema's metadata. Raises ValueError after the
        first row (the stream's schema is written then)."""
        if self._schema is not None:
            raise ValueError(f"the trace's schema is written: too late to add {key!r}")
        self.metadata[key] = doc

    def _make_schema(self, row: Mapping[str, Value]) -> pa.Schema:
        units = {n: self.units.get(n) for n in row}
        fields = [
            pa.field(n, _arrow_type(v), metadata=None if units[n] is None else {UNIT_KEY: units[n]})
            for n, v in row.items()
        ]
        docs = {**self.metadata, UNITS_KEY: units}
        return pa.schema(fields, metadata={k: json.dumps(v) for k, v in docs.items()})

    def flush(self) -> None:
        if self._writer is None or self._buffered == 0:
            return
        assert self._schema is not None
        assert self._sink is not None
        batch = pa.record_batch(
            [pa.array(self._rows[f.name], type=f.type) for f in self._schema], schema=self._schema
        )
        self._writer.write_batch(batch)
        self._sink.flush()
        self._rows = {n: [] for n in self._rows}
        self._buffered = 0

    def close(self) -> Path | None:
        """Flush, close the stream and write trace.parquet; returns its path."""
        if self._writer is None:
            return None
        self.flush()
        self._writer.close()
        assert self._sink is not None
        self._sink.close()
        self._writer = None
        table = read_stream(self.stream_path)
        partial = self.parquet_path.with_suffix(".parquet.partial")
        pq.write_table(table, partial)
        partial.replace(self.parquet_path)
        return self.parquet_path


def read_stream(path: Path) -> pa.Table:
    """All complete record batches of an IPC stream, even one cut short."""
    batches: list[pa.RecordBatch] = []
    with pa.OSFile(str(path), "rb") as source:
        try:
            reader = ipc.open_stream(source)
        except pa.ArrowInvalid:
            return pa.table({})
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):
                break  # a batch cut short by a crash: keep what came before
    return pa.Table.from_batches(batches, schema=schema)


def recover(folder: Path) -> Recovered:
    """The trace of a run: trace.parquet if the run closed it, else the stream's batches."""
    folder = Path(folder)
    parquet = folder / "trace.parquet"
    if parquet.is_file():
        return Recovered(table=pq.read_table(parquet), complete=True)
    return Recovered(table=read_stream(folder / "trace.arrows"), complete=False)
