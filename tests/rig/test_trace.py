"""The trace survives a run cut short: what was flushed stays readable."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from rig.records.trace import TraceRecorder, recover


def test_closed_trace_is_parquet_with_every_row(tmp_path: Path) -> None:
    recorder = TraceRecorder(tmp_path, flush_rows=7)
    for k in range(100):
        recorder.append(
            {"rig_time_s": k * 0.001, "plant_time_s": k * 0.001, "beam": k, "slipping": k % 2 == 0}
        )
    assert recorder.close() == tmp_path / "trace.parquet"
    trace = recover(tmp_path)
    assert trace.complete
    assert trace.table.num_rows == 100
    assert trace.table.column("beam").to_pylist() == list(range(100))
    assert trace.table.column("slipping").to_pylist()[:3] == [True, False, True]


def test_columns_cannot_change_mid_run(tmp_path: Path) -> None:
    recorder = TraceRecorder(tmp_path)
    recorder.append({"rig_time_s": 0.0, "plant_time_s": 0.0})
    with pytest.raises(ValueError, match="columns"):
        recorder.append({"rig_time_s": 0.0})
    recorder.close()


def test_killed_writer_leaves_a_readable_cut_short_trace(tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from rig.records.trace import TraceRecorder
        rec = TraceRecorder(Path({str(tmp_path)!r}), flush_rows=10)
        for k in range(35):
            rec.append({{"rig_time_s": k * 0.001, "plant_time_s": k * 0.001, "x": float(k)}})
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], check=False, timeout=60)
    assert result.returncode == -9
    trace = recover(tmp_path)
    assert not trace.complete
    # three batches of 10 were flushed before the kill; the last 5 rows were in memory
    assert trace.table.column("x").to_pylist() == [float(k) for k in range(30)]


def test_every_value_of_every_row_comes_back_in_its_column(tmp_path: Path) -> None:
    # rows are buffered as tuples and turned into columns at flush: each value must land
    # in its own column and row, whatever the flush size (one not dividing the row count)
    rows = [
        {
            "rig_time_s": 0.66 + k * 0.002,
            "plant_time_s": k * 0.002 + 1e-13 * (k % 3),
            "x_m": (-1.0) ** k * k / 7.0,
            "count": k * 3,
            "flag": k % 5 == 1,
        }
        for k in range(53)
    ]
    recorder = TraceRecorder(tmp_path, flush_rows=10)
    for row in rows:
        recorder.append(row)
    recorder.close()
    table = recover(tmp_path).table
    assert table.column_names == list(rows[0])
    assert table.to_pylist() == rows
    other = TraceRecorder(tmp_path / "b")
    other.append({"a": 1.0, "b": 2.0})
    with pytest.raises(ValueError, match="columns"):  # the same names in another order
        other.append({"b": 2.0, "a": 1.0})
    other.close()
