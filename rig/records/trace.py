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
        self._columns: tuple[str, ...] | None = None
        self._schema: pa.Schema | None = None
        # rows as they came, one tuple each: turned into columns at the flush (a row of
        # 55 values was 55 list appends, a third of the truth row's cost)
        self._rows: list[tuple[Value, ...]] = []
        self._sink: pa.OSFile | None = None
        self._writer: ipc.RecordBatchStreamWriter | None = None

    def append(self, row: Mapping[str, Value]) -> None:
        if self._columns is None:
            self._columns = tuple(row)
            self._schema = self._make_schema(row)
            self._sink = pa.OSFile(str(self.stream_path), "wb")
            self._writer = ipc.new_stream(self._sink, self._schema)
        if tuple(row) != self._columns:
            raise ValueError(
                f"trace row has columns {sorted(row)}, expected {sorted(self._columns)}"
            )
        self._rows.append(tuple(row.values()))
        if len(self._rows) >= self.flush_rows:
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
        if self._writer is None or not self._rows:
            return
        assert self._schema is not None
        assert self._sink is not None
        columns = zip(*self._rows, strict=True)
        arrays = [pa.array(c, type=f.type) for c, f in zip(columns, self._schema, strict=True)]
        batch = pa.record_batch(arrays, schema=self._schema)
        self._writer.write_batch(batch)
        self._sink.flush()
        self._rows = []

    def close(self) -> Path | None:
        """Flush, close the stream and write trace.parquet; returns its path."""
        if self._writer is None:
            return None
        self.flush()
        self._writer.close()
        assert self._sink is not None
        self._sink.close()
        self._writer = None
        partial = self.parquet_path.with_suffix(".parquet.partial")
        stream_to_parquet(self.stream_path, partial)
        partial.replace(self.parquet_path)
        # the stream was the crash-safe copy while running: the Parquet file holds it all
        self.stream_path.unlink(missing_ok=True)
        return self.parquet_path


# Rows per Parquet row group when a stream is converted (about 30 s of a run): the
# conversion holds one group at a time and a reader decodes one at a time, so this
# bounds what either holds of the trace, however long the run.
ROW_GROUP_ROWS = 16_384


def stream_to_parquet(stream: Path, parquet: Path) -> None:
    """Copy an IPC stream's complete batches into a Parquet file, a row group at a
    time: what this holds does not grow with the run's length."""
    with pa.OSFile(str(stream), "rb") as source:
        reader = ipc.open_stream(source)
        with pq.ParquetWriter(str(parquet), reader.schema) as writer:
            pending: list[pa.RecordBatch] = []
            rows = 0
            while True:
                try:
                    batch = reader.read_next_batch()
                except StopIteration:
                    break
                pending.append(batch)
                rows += batch.num_rows
                if rows >= ROW_GROUP_ROWS:
                    writer.write_table(pa.Table.from_batches(pending, schema=reader.schema))
                    pending, rows = [], 0
            if pending:
                writer.write_table(pa.Table.from_batches(pending, schema=reader.schema))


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
