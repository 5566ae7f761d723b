"""What a campaign keeps of its runs: a marker in each finished run folder, and the
table of all of them, ``campaign.parquet``.

A run is **finished** when its folder holds ``campaign_run.json`` for this run (its id
and the digest of its plan) and a readable ``metrics.json``. The marker is written last,
after metrics.json and report.html, by one atomic rename, so a run killed at any
instant is either finished with every file or not finished (and ``--resume`` runs it
again, from scratch: the runner clears what a run left).
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from rig.campaign.aggregate import RunOutcome
from rig.campaign.expand import CampaignRun, CompiledCampaign
from rig.evaluate.evaluate import METRICS_FILE

MARKER_FILE = "campaign_run.json"
PARQUET_FILE = "campaign.parquet"
MANIFEST_FILE = "campaign.json"
FINISHED = "finished"
FAILED = "failed"  # the task raised, or its worker died too often
MISSING = "missing"  # never ran, or was interrupted


@dataclass(frozen=True, kw_only=True)
class RunTask:
    """What a worker is sent for one run: its plan as plan.json holds it (the worker
    compiles it again, as ``hilrig report`` does), its folder and what the campaign set."""

    run_id: str
    folder: str
    digest: str
    params: Mapping[str, Any]
    plan: Mapping[str, Any]


def task_of(run: CampaignRun, *, out: Path) -> RunTask:
    return RunTask(
        run_id=run.run_id,
        folder=str((out / run.run_id).resolve()),
        digest=run.digest,
        params=dict(run.params),
        plan=run.plan.to_json(),
    )


@dataclass(frozen=True, kw_only=True)
class Marker:
    """``campaign_run.json``: a finished run of a campaign."""

    run_id: str
    digest: str
    params: dict[str, Any]
    passed: bool
    error: str | None
    wall_s: float
    worker: str
    host: str = field(default_factory=socket.gethostname)
    pid: int = field(default_factory=os.getpid)

    def write(self, folder: Path) -> Path:
        path = Path(folder) / MARKER_FILE
        partial = path.with_suffix(".json.partial")
        partial.write_text(json.dumps(asdict(self), indent=2), encoding="utf-8")
        os.replace(partial, path)
        return path

    @classmethod
    def read(cls, folder: Path) -> Marker | None:
        """The folder's marker (None when it has none or it cannot be read)."""
        try:
            doc = json.loads((Path(folder) / MARKER_FILE).read_text(encoding="utf-8"))
            return cls(**doc)
        except (OSError, ValueError, TypeError):
            return None


def read_metrics(folder: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads((Path(folder) / METRICS_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """One planned run as the campaign found it in its folder."""

    run: CampaignRun
    status: str
    marker: Marker | None
    metrics: dict[str, Any] | None
    error: str | None = None

    def outcome(self) -> RunOutcome:
        return RunOutcome(
            run_id=self.run.run_id,
            judged=self.run.judged,
            metrics=self.metrics if self.status == FINISHED else None,
            error=self.error,
        )


def finished(run: CampaignRun, *, out: Path) -> RunResult | None:
    """The run's result when its folder holds it finished (this run's marker, and a
    readable metrics.json); None otherwise."""
    folder = out / run.run_id
    marker = Marker.read(folder)
    if marker is None or marker.run_id != run.run_id or marker.digest != run.digest:
        return None
    metrics = read_metrics(folder)
    if metrics is None:
        return None
    return RunResult(run=run, status=FINISHED, marker=marker, metrics=metrics, error=marker.error)


def collect(campaign: CompiledCampaign, *, out: Path, errors: Mapping[str, str]) -> list[RunResult]:
    """Every planned run's result from its folder; ``errors``: why a run's task failed
    (run id -> message), for those that did."""
    results = []
    for run in campaign.runs:
        found = finished(run, out=out)
        if found is not None:
            results.append(found)
        elif run.run_id in errors:
            results.append(
                RunResult(
                    run=run,
                    status=FAILED,
                    marker=None,
                    metrics=read_metrics(out / run.run_id),
                    error=errors[run.run_id],
                )
            )
        else:
            results.append(
                RunResult(run=run, status=MISSING, marker=None, metrics=None, error="not run")
            )
    return results


def write_manifest(campaign: CompiledCampaign, *, out: Path) -> Path:
    """``campaign.json``: which runs this folder is for (``--resume`` checks it)."""
    doc = {
        "campaign": campaign.name,
        "file": str(campaign.path),
        "columns": list(campaign.columns),
        "options": dict(campaign.options),
        "runs": [
            {"run_id": r.run_id, "digest": r.digest, "params": dict(r.params)}
            for r in campaign.runs
        ],
    }
    path = out / MANIFEST_FILE
    partial = path.with_suffix(".json.partial")
    partial.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    os.replace(partial, path)
    return path


def read_manifest(out: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads((out / MANIFEST_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


# ---------------------------------------------------------------- campaign.parquet


def measurement_columns(metrics: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """(column, unit, value) of every measurement in a metrics.json, and (column, "",
    passed) of every expectation: ``trigger_error.abs_error_p95``,
    ``trigger_error.passed``; a kind judged twice gets ``#2`` on its second."""
    out: list[tuple[str, str, Any]] = []
    seen: dict[str, int] = {}
    for expectation in metrics.get("expectations") or []:
        kind = str(expectation.get("kind"))
        seen[kind] = seen.get(kind, 0) + 1
        prefix = kind if seen[kind] == 1 else f"{kind}#{seen[kind]}"
        out.append((f"{prefix}.passed", "", expectation.get("passed") is True))
        for m in expectation.get("measurements") or []:
            out.append((f"{prefix}.{m.get('name')}", str(m.get("unit", "")), m.get("value")))
    return out


BASE_COLUMNS = ("run_id", "status", "passed", "complete", "error", "wall_s", "worker")


def rows(results: Sequence[RunResult]) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """A row per planned run (parameters, verdicts, every measured value, wall time,
    worker) and the unit of each measurement column."""
    table: list[dict[str, Any]] = []
    units: dict[str, str] = {}
    for r in results:
        metrics = r.metrics if r.status == FINISHED else None
        row: dict[str, Any] = {
            "run_id": r.run.run_id,
            "status": r.status,
            "passed": None if metrics is None else metrics.get("passed") is True,
            "complete": None if metrics is None else metrics.get("complete") is True,
            "error": r.error if r.status != FINISHED else (r.marker.error if r.marker else None),
            "wall_s": r.marker.wall_s if r.marker else None,
            "worker": r.marker.worker if r.marker else None,
        }
        row.update({f"param.{k}": v for k, v in r.run.params.items()})
        for column, unit, value in measurement_columns(metrics or {}):
            row[column] = value
            if not column.endswith(".passed"):
                units[column] = unit
        table.append(row)
    return table, units


def _column(name: str, values: list[Any], *, unit: str | None) -> tuple[pa.Field, pa.Array]:
    present = [v for v in values if v is not None]
    if unit is not None:
        kind: pa.DataType = pa.float64()
        values = [None if v is None else float(v) for v in values]
    elif present and all(isinstance(v, bool) for v in present):
        kind = pa.bool_()
    elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        kind = pa.int64()
    elif present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        kind = pa.float64()
        values = [None if v is None else float(v) for v in values]
    elif all(isinstance(v, str) for v in present):
        kind = pa.string()
    else:  # mappings, lists, mixed: their JSON text
        kind = pa.string()
        values = [None if v is None else json.dumps(v, sort_keys=True) for v in values]
    metadata = None if unit is None else {b"unit": unit.encode()}
    return pa.field(name, kind, metadata=metadata), pa.array(values, type=kind)


def write_parquet(campaign: CompiledCampaign, results: Sequence[RunResult], *, out: Path) -> Path:
    """``campaign.parquet``: a row per planned run. Columns: run_id, status (finished,
    failed, missing), passed, complete, error, wall_s, worker, ``param.<column>`` for
    each of the campaign's parameters, and for every expectation of the runs
    ``<kind>.passed`` and ``<kind>.<measurement>`` (float, its unit in the field's
    metadata, SI as in metrics.json)."""
    table, units = rows(results)
    names = list(BASE_COLUMNS) + [f"param.{c}" for c in campaign.columns]
    for row in table:
        names += [k for k in row if k not in names]
    fields, arrays = [], []
    for name in names:
        f, a = _column(name, [row.get(name) for row in table], unit=units.get(name))
        fields.append(f)
        arrays.append(a)
    metadata = {
        b"campaign": campaign.name.encode(),
        b"campaign_file": str(campaign.path).encode(),
        b"parameters": json.dumps(list(campaign.columns)).encode(),
    }
    path = out / PARQUET_FILE
    partial = out / (PARQUET_FILE + ".partial")
    pq.write_table(
        pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata)), partial
    )
    os.replace(partial, path)
    return path
