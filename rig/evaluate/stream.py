"""Judging a stream run in bounded memory, per bird and per minute.

A stream run (a scenario with ``plant.stream``) may last an hour: its trace holds two
million rows and its bus record three million frames, more than the evaluation of a
short run may load at once (:func:`rig.evaluate.loaded.load_run` reads everything). This
module reads the same files in chunks and keeps only what the facts need:

- the truth trace a chunk of :data:`CHUNK_ROWS` rows at a time (pyarrow, the columns it
  needs), each chunk with the last row of the one before, so edges across a chunk's
  border are seen once;
- ``can.jsonl`` and ``modbus.jsonl`` line by line: of the bus only the drum's
  controlword frames are kept (the triggers; the conveyors' too when faults are
  scheduled, for the safe state), of the gateway's record only the poll instants and
  response times;
- ``outputs.jsonl``, ``events.jsonl`` and ``birds.jsonl`` as they are (a few records a
  second at most).

From them come the same :class:`~rig.evaluate.facts.RunFacts` the judges of every run
measure (presentations, triggers and their errors, slips and alarms, timing), and the
stream's own :class:`StreamFacts`: every bird of the stream with its fate (presented,
still on C1 at the end, or lost with the reason) and the figures of each minute
(:data:`WINDOW_S`). The report gets the last :data:`TAIL_S` of the trace to draw.
"""

from __future__ import annotations

import ctypes
import itertools
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pyarrow import ipc

from common.errors import RigError
from rig.evaluate import metrics as m
from rig.evaluate.facts import (
    MIN_SLIP_EVENT_S,
    RunFacts,
    SlipEvent,
    Timing,
    fault_reaction,
    output_bit,
    trigger_instants,
)
from rig.evaluate.loaded import RunData, RunNotStartedError, run_data
from rig.evaluate.measurements import COUNT, PER_H, PER_MIN, Judgement, Measurement, count
from rig.plan.plan import RunPlan
from rig.plan.scenario import StreamExpect
from rig.records.birds import BirdPlaced, read_birds
from rig.records.canopen import RPDO1, RPDO2, SDO_RX
from rig.records.schema import (
    CAN_FILE,
    EVENTS_FILE,
    MODBUS_FILE,
    OUTPUTS_FILE,
    STOP_REQUESTED,
    CanRecord,
    FaultEvent,
    ModbusRecord,
    OutputChange,
    Records,
    RunEvent,
    RunInfo,
    read_json_lines,
)
from rig.records.trace import ROW_GROUP_ROWS

CHUNK_ROWS = ROW_GROUP_ROWS  # the trace's row group: about 30 s at the 2 ms tick plus event rows
WINDOW_S = 60.0  # the per-window figures: one a minute of plant time
TAIL_S = 30.0  # the trace the report draws: the run's last half minute
SLIVER_S = 0.5  # a last window shorter than this joins the one before
# A false alarm up to this long after a walker stopped walking is counted as the
# walker's: the controller sees a bird moving against the belt, as in a slip, and its
# velocity estimate and the alarm's hold follow it by up to a second
WALKER_ALARM_S = 1.0

PRESENTED = "presented"
ON_C1 = "on_c1_at_end"
LOST = "lost"


@dataclass(frozen=True, kw_only=True)
class BirdFate:
    """What became of one bird of the stream (plant times, s)."""

    bird: int
    slot: int
    placed_s: float
    late_s: float  # held at the infeed this long after it was due
    walker: bool
    fate: str  # PRESENTED, ON_C1 or LOST
    presented_s: float | None = None
    trigger_error_m: float | None = None  # at the trigger that presented it
    reason: str = ""  # why it is lost

    def to_json(self) -> dict[str, Any]:
        return {
            "bird": self.bird,
            "slot": self.slot,
            "placed_s": self.placed_s,
            "late_s": self.late_s,
            "walker": self.walker,
            "fate": self.fate,
            "presented_s": self.presented_s,
            "trigger_error_m": self.trigger_error_m,
            "reason": self.reason,
        }


@dataclass(frozen=True, kw_only=True)
class Window:
    """The figures of one window of plant time [start_s, end_s)."""

    start_s: float
    end_s: float
    placed: int
    presented: int
    cycle_errors_s: tuple[float, ...]  # of the cycles that end in it (signed)
    trigger_errors_m: tuple[float | None, ...]  # of the triggers in it (signed)
    slips: int  # true slips that began in it
    detected: int  # of those, alarmed
    false_alarms: int

    @property
    def full(self) -> bool:
        return self.end_s - self.start_s >= WINDOW_S - 1e-9

    def per_min(self, n: int) -> float:
        return n * 60.0 / (self.end_s - self.start_s)

    @property
    def cycle_error_p95_s(self) -> float | None:
        return m.percentile([abs(e) for e in self.cycle_errors_s], 95)

    @property
    def cycle_error_max_s(self) -> float | None:
        return max((abs(e) for e in self.cycle_errors_s), default=None)

    @property
    def trigger_error_p95_m(self) -> float | None:
        return m.percentile([abs(e) for e in self.trigger_errors_m if e is not None], 95)

    @property
    def trigger_error_max_m(self) -> float | None:
        return max((abs(e) for e in self.trigger_errors_m if e is not None), default=None)

    def to_json(self) -> dict[str, Any]:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "placed": self.placed,
            "presented": self.presented,
            "presented_per_min": self.per_min(self.presented),
            "cycle_error_p50_s": m.percentile([abs(e) for e in self.cycle_errors_s], 50),
            "cycle_error_p95_s": self.cycle_error_p95_s,
            "cycle_error_max_s": self.cycle_error_max_s,
            "trigger_error_p50_m": m.percentile(
                [abs(e) for e in self.trigger_errors_m if e is not None], 50
            ),
            "trigger_error_p95_m": self.trigger_error_p95_m,
            "trigger_error_max_m": self.trigger_error_max_m,
            "triggers_with_nothing_on_c1": sum(e is None for e in self.trigger_errors_m),
            "slips": self.slips,
            "slips_detected": self.detected,
            "false_alarms": self.false_alarms,
        }


@dataclass(frozen=True, kw_only=True)
class StreamFacts:
    """Every bird of the stream and the figures of every window."""

    birds: tuple[BirdFate, ...]
    windows: tuple[Window, ...]
    duration_s: float
    false_alarms: int
    false_alarms_on_walkers: int = 0  # while a walker walked, or just after (WALKER_ALARM_S)

    def count(self, fate: str) -> int:
        return sum(b.fate == fate for b in self.birds)

    @property
    def lost(self) -> tuple[BirdFate, ...]:
        return tuple(b for b in self.birds if b.fate == LOST)

    def per_h(self, n: int) -> float | None:
        return None if self.duration_s <= 0 else n * 3600.0 / self.duration_s

    @property
    def false_alarms_per_h(self) -> float | None:
        """False alarms an hour that no walker explains."""
        return self.per_h(self.false_alarms - self.false_alarms_on_walkers)

    def to_json(self) -> dict[str, Any]:
        late = [b.late_s for b in self.birds]
        return {
            "birds": len(self.birds),
            "presented": self.count(PRESENTED),
            "on_c1_at_end": self.count(ON_C1),
            "lost": [b.to_json() for b in self.lost],
            "walkers": sum(b.walker for b in self.birds),
            "held_at_infeed": sum(x > 0.0 for x in late),
            "late_max_s": max(late, default=None),
            "false_alarms": self.false_alarms,
            "false_alarms_on_walkers": self.false_alarms_on_walkers,
            "false_alarms_per_h": self.false_alarms_per_h,
            "false_alarms_on_walkers_per_h": self.per_h(self.false_alarms_on_walkers),
            "windows": [w.to_json() for w in self.windows],
            "per_bird": [b.to_json() for b in self.birds],
        }


# ---------------------------------------------------------------- reading in chunks


def _slot_columns(n_slots: int) -> list[str]:
    fields = ("front_m", "on_c2", "in_use", "placed", "slipping", "held")
    return [f"obj{k}_{f}" for k in range(1, n_slots + 1) for f in fields]


def trace_chunks(out: Path, columns: list[str]) -> Iterator[dict[str, np.ndarray]]:
    """The trace's ``columns`` in chunks of about :data:`CHUNK_ROWS` rows: from
    trace.parquet, or from the stream a cut-short run left (trace.arrows)."""
    parquet = out / "trace.parquet"
    if parquet.is_file():
        # a row group at a time (the rig writes them CHUNK_ROWS long), each let go before
        # the next is read: iter_batches read ahead and held more the longer the file
        pf = pq.ParquetFile(parquet, pre_buffer=False)
        for group in range(pf.num_row_groups):
            whole = _table_dict(pf.read_row_group(group, columns=columns), columns)
            _give_back_memory()
            rows = len(whole[columns[0]]) if columns else 0
            for start in range(0, rows, CHUNK_ROWS):
                yield {c: v[start : start + CHUNK_ROWS] for c, v in whole.items()}
        return
    pending: list[pa.RecordBatch] = []
    rows = 0
    with pa.OSFile(str(out / "trace.arrows"), "rb") as source:
        try:
            reader = ipc.open_stream(source)
        except pa.ArrowInvalid:
            return
        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):
                break  # a batch cut short by a crash
            pending.append(batch.select(columns))
            rows += batch.num_rows
            if rows >= CHUNK_ROWS:
                yield _table_dict(pa.Table.from_batches(pending), columns)
                pending, rows = [], 0
    if pending:
        yield _table_dict(pa.Table.from_batches(pending), columns)


def _give_back_memory() -> None:
    """The seam where a long read gives memory back between row groups: Arrow's pool
    releases what it caches, and glibc's malloc, whose mmap threshold rises once large
    blocks have been freed, so that the chunks' arrays (128 KiB a column) then come from
    a heap that only grows, is asked to trim it (malloc_trim; nothing where the C
    library has none). It keeps the evaluation's peak from growing with the run: the
    peaks bench/soak.py prints for 1, 5 and 20 plant minutes are with it."""
    pa.default_memory_pool().release_unused()
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


def _malloc_trim() -> Any:
    try:
        return ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None


_MALLOC_TRIM = _malloc_trim()


def _table_dict(table: pa.Table, columns: list[str]) -> dict[str, np.ndarray]:
    """The columns as numpy arrays of their own (not views into Arrow's buffers)."""
    return {c: np.array(table.column(c).to_numpy()) for c in columns}


def _trace_columns(out: Path) -> list[str]:
    parquet = out / "trace.parquet"
    if parquet.is_file():
        return list(pq.ParquetFile(parquet).schema_arrow.names)
    with pa.OSFile(str(out / "trace.arrows"), "rb") as source:
        try:
            return list(ipc.open_stream(source).schema.names)
        except pa.ArrowInvalid:
            return []


def _tail_columns(out: Path, n_slots: int) -> list[str]:
    """What the report's motion plot draws of the trace (rig.report.pages)."""
    wanted = ["plant_time_s", "c1_speed_m_s"] + [
        f"obj{k}_{f}" for k in range(1, n_slots + 1) for f in ("speed_m_s", "slipping", "front_m")
    ]
    present = set(_trace_columns(out))
    return [c for c in wanted if c in present]


def trace_tail(out: Path, *, n_slots: int, seconds: float = TAIL_S) -> dict[str, np.ndarray]:
    """The last ``seconds`` of the trace the report draws: from trace.parquet, its last
    row groups only; from a cut-short run's stream, chunk by chunk."""
    columns = _tail_columns(out, n_slots)
    kept: deque[dict[str, np.ndarray]] = deque()
    parquet = out / "trace.parquet"
    if parquet.is_file():
        pf = pq.ParquetFile(parquet, pre_buffer=False)
        for group in reversed(range(pf.num_row_groups)):
            kept.appendleft(_table_dict(pf.read_row_group(group, columns=columns), columns))
            _give_back_memory()
            t = kept[-1]["plant_time_s"]
            if len(t) and kept[0]["plant_time_s"][0] <= t[-1] - seconds:
                break
    else:
        for chunk in trace_chunks(out, columns):
            kept.append(chunk)
            latest_s = chunk["plant_time_s"][-1]
            while len(kept) > 1 and kept[1]["plant_time_s"][0] <= latest_s - seconds:
                kept.popleft()
    if not kept:
        return {c: np.zeros(0) for c in columns}
    joined = {c: np.concatenate([k[c] for k in kept]) for c in columns}
    t = joined["plant_time_s"]
    if not len(t):
        return joined
    keep = t >= t[-1] - seconds
    return {c: v[keep] for c, v in joined.items()}


# ---------------------------------------------------------------- the light records


def _light_records(out: Path, plan: RunPlan) -> Records:
    """The records the stream's facts need, all small: outputs, events, faults, and the
    bus frames that carry the drum's controlword (and, with faults, the conveyors')."""
    events: list[RunEvent] = []
    faults: list[FaultEvent] = []
    for doc in read_json_lines(out / EVENTS_FILE):
        if doc.get("event") == FaultEvent.EVENT:
            faults.append(FaultEvent.from_json(doc))
        else:
            events.append(RunEvent.from_json(doc))
    can_cfg = plan.controller.can
    drum = can_cfg.singulator_node_id
    wanted = {RPDO1 + drum, RPDO2 + drum, SDO_RX + drum}
    if plan.faults:
        for node in (can_cfg.c1_node_id, can_cfg.c2_node_id):
            wanted |= {RPDO1 + node, RPDO2 + node}
    can = tuple(
        CanRecord.from_json(d) for d in read_json_lines(out / CAN_FILE) if d["id"] in wanted
    )
    outputs = tuple(OutputChange.from_json(d) for d in read_json_lines(out / OUTPUTS_FILE))
    return Records(modbus=(), outputs=outputs, can=can, events=tuple(events), faults=tuple(faults))


def _timing(out: Path, data: RunData) -> Timing:
    """Poll periods and gateway response times, read line by line."""
    clients = data.records.controller_clients
    stop_s = next((e.clock_s for e in data.records.events if e.event == STOP_REQUESTED), math.inf)
    start = data.config.station.input_start_register
    polls: list[float] = []
    responses: list[float] = []
    for doc in read_json_lines(out / MODBUS_FILE):
        r = ModbusRecord.from_json(doc)
        if r.clock_s >= stop_s:
            break
        if r.is_request and r.answered_clock_s is not None:
            responses.append(r.answered_clock_s - r.clock_s)
        if r.client in clients and r.reads_registers_at(start):
            polls.append(data.t(r.clock_s))
    health = data.info.health
    lag_p99, lag_max, overruns = (
        health.get("plant_lag_p99_s"),
        health.get("plant_lag_max_s"),
        health.get("ticker_overruns"),
    )
    return Timing(
        poll_periods_s=tuple(m.cycle_times(polls)),
        poll_period_target_s=data.config.gateway.poll_period_s,
        gateway_response_s=tuple(responses),
        plant_lag_p99_s=None if lag_p99 is None else float(lag_p99),
        plant_lag_max_s=None if lag_max is None else float(lag_max),
        ticker_overruns=None if overruns is None else int(overruns),
        drive_tick_overruns=data.info.drive_tick_overruns,
        time_mode=data.info.time,
    )


# ---------------------------------------------------------------- the pass over the trace


@dataclass
class _SlotState:
    occupant: int = 0
    on_c2: bool = False
    in_use: bool = False
    slip_start_s: float | None = None
    slip_last_s: float = 0.0


@dataclass
class _Pass:
    """What one pass over the trace found."""

    presentations: list[float]
    trigger_errors: list[float | None]
    trigger_birds: list[tuple[int, int] | None]  # (slot, occupant) of the front-most
    slips: list[tuple[int, m.Interval]]
    transfers: list[tuple[float, int, int]]  # (time, slot, occupant) onto C2
    departures: list[tuple[float, int, int]]  # (time, slot, occupant) out of the plant
    reuses: list[
        tuple[float, int, int, bool, bool]
    ]  # (time, slot, new occupant, was on C2, was free)
    final: dict[int, _SlotState]
    end_s: float


def _pass(out: Path, plan: RunPlan, triggers: list[float]) -> _Pass:
    n = plan.n_objects
    columns = ["plant_time_s", "singulator_transfers", *_slot_columns(n)]
    target_m = plan.geometry.trigger_target_m
    state = {k: _SlotState() for k in range(1, n + 1)}
    found = _Pass([], [], [], [], [], [], [], state, 0.0)
    pending = deque(sorted(triggers))
    carry: dict[str, np.ndarray] | None = None
    for chunk in trace_chunks(out, columns):
        if not len(chunk["plant_time_s"]):
            continue
        first = carry is None
        c = chunk if carry is None else {k: np.concatenate([carry[k], chunk[k]]) for k in columns}
        t = c["plant_time_s"]
        if first:
            for k in range(1, n + 1):
                s = state[k]
                s.occupant = int(c[f"obj{k}_placed"][0])
                s.on_c2 = bool(c[f"obj{k}_on_c2"][0])
                s.in_use = bool(c[f"obj{k}_in_use"][0])
        tr = c["singulator_transfers"]
        found.presentations += [float(t[i]) for i in np.flatnonzero(np.diff(tr) > 0) + 1]
        _slot_events(c, state, found, n=n, first=first)
        while pending and (pending[0] <= t[-1]):
            at_s = pending.popleft()
            found.trigger_errors.append(
                _trigger_error(c, at_s, n=n, target_m=target_m, found=found)
            )
        carry = {k: v[-1:] for k, v in c.items()}
        found.end_s = float(t[-1])
    while pending and carry is not None:
        at_s = pending.popleft()
        found.trigger_errors.append(
            _trigger_error(carry, at_s, n=n, target_m=target_m, found=found)
        )
    while pending:
        pending.popleft()
        found.trigger_errors.append(None)
        found.trigger_birds.append(None)
    for k, s in state.items():
        if s.slip_start_s is not None:
            _close_slip(found, k, s)
    return found


def _close_slip(found: _Pass, k: int, s: _SlotState) -> None:
    assert s.slip_start_s is not None
    iv = m.Interval(start_s=s.slip_start_s, end_s=s.slip_last_s)
    if iv.duration_s >= MIN_SLIP_EVENT_S:
        found.slips.append((k, iv))
    s.slip_start_s = None


def _slot_events(
    c: dict[str, np.ndarray], state: dict[int, _SlotState], found: _Pass, *, n: int, first: bool
) -> None:
    t = c["plant_time_s"]
    begin = 0 if first else 1  # row 0 of a later chunk is the last of the one before
    for k in range(1, n + 1):
        s = state[k]
        placed = c[f"obj{k}_placed"].astype(np.int64)
        on_c2 = c[f"obj{k}_on_c2"].astype(bool)
        in_use = c[f"obj{k}_in_use"].astype(bool)
        flags = (
            c[f"obj{k}_slipping"].astype(bool) & ~c[f"obj{k}_held"].astype(bool) & ~on_c2 & in_use
        )
        changes = (
            np.flatnonzero(
                (np.diff(placed) != 0)
                | (np.diff(on_c2.astype(np.int8)) != 0)
                | (np.diff(in_use.astype(np.int8)) != 0)
                | (np.diff(flags.astype(np.int8)) != 0)
            )
            + 1
        )
        if first and flags[0]:
            s.slip_start_s = float(t[0])
        rows = [i for i in changes if i >= begin]
        for i in rows:
            at_s = float(t[i])
            if placed[i] != s.occupant:
                found.reuses.append((at_s, k, int(placed[i]), s.on_c2, not s.in_use))
                s.occupant = int(placed[i])
            if on_c2[i] and not s.on_c2:
                found.transfers.append((at_s, k, s.occupant))
            if s.in_use and not in_use[i]:
                found.departures.append((at_s, k, s.occupant))
            s.on_c2, s.in_use = bool(on_c2[i]), bool(in_use[i])
            if flags[i] and s.slip_start_s is None:
                s.slip_start_s = at_s
            elif not flags[i] and s.slip_start_s is not None:
                s.slip_last_s = float(t[i - 1])
                _close_slip(found, k, s)
        if s.slip_start_s is not None:
            s.slip_last_s = float(t[-1])


def _trigger_error(
    c: dict[str, np.ndarray], at_s: float, *, n: int, target_m: float, found: _Pass
) -> float | None:
    """As rig.evaluate.facts.trigger_errors: the front of the downstream-most object
    still on C1 (and in its slot) at the trigger, minus E_D."""
    t = c["plant_time_s"]
    idx = min(int(np.searchsorted(t, at_s)), len(t) - 1)
    best: tuple[float, int, int] | None = None
    for k in range(1, n + 1):
        if bool(c[f"obj{k}_on_c2"][idx]) or not bool(c[f"obj{k}_in_use"][idx]):
            continue
        front = m.interpolate(t, c[f"obj{k}_front_m"], at_s)
        if best is None or front > best[0]:
            best = (front, k, int(c[f"obj{k}_placed"][idx]))
    found.trigger_birds.append(None if best is None else (best[1], best[2]))
    return None if best is None else best[0] - target_m


# ---------------------------------------------------------------- facts


def stream_run(out: Path) -> tuple[RunData, RunFacts]:
    """The run in ``out`` judged in bounded memory: a RunData holding the light records
    and the trace's tail (for the report), and its facts with the stream's. Raises
    RunNotStartedError as :func:`rig.evaluate.loaded.load_run` does."""
    out = Path(out)
    info = RunInfo.read(out)
    if info.origin_clock_s is None:
        raise RunNotStartedError(
            f"{out}: the run never started (see run.json: {info.reason or info.state})"
        )
    if not (out / "trace.parquet").is_file() and not (out / "trace.arrows").is_file():
        raise RunNotStartedError(f"{out}: no truth was recorded ({info.cut_short_reason()})")
    plan = RunPlan.read(out)
    complete = info.complete and (out / "trace.parquet").is_file()
    data = run_data(
        out=out,
        plan=plan,
        info=info,
        records=_light_records(out, plan),
        trace=trace_tail(out, n_slots=plan.n_objects),
        complete=complete,
    )
    triggers = trigger_instants(data)
    found = _pass(out, plan, triggers)
    alarm = output_bit(data, data.config.station.slip_alarm_bit)
    hold_s, latch_s = plan.alarm_hold_s, data.config.slip.alarm_hold_s
    intervals = [iv for _, iv in found.slips]
    detections = m.slip_detections(intervals, alarm, hold_s=hold_s, latch_s=latch_s)
    slip_events = tuple(
        SlipEvent(object=k, onset_s=d.onset_s, end_s=d.end_s, alarm_at_s=d.alarm_at_s)
        for (k, _), d in zip(found.slips, detections, strict=True)
    )
    false = tuple(
        m.false_alarms(intervals, alarm, hold_s=hold_s, latch_s=latch_s, end_s=found.end_s)
    )
    birds = list(read_birds(out))
    stream = stream_facts(
        birds,
        found=found,
        triggers=triggers,
        slip_events=slip_events,
        false_alarms=false,
        cycle_target_s=plan.cycle_target_s,
    )
    facts = RunFacts(
        scenario=plan.name,
        complete=complete,
        cut_short_reason="" if complete else info.cut_short_reason(),
        duration_s=found.end_s,
        slip_events=slip_events,
        false_alarms_at_s=false,
        triggers_at_s=tuple(triggers),
        trigger_target_m=plan.geometry.trigger_target_m,
        trigger_errors_m=tuple(found.trigger_errors),
        presentations_at_s=tuple(found.presentations),
        cycle_target_s=plan.cycle_target_s,
        faults=fault_reaction(data),
        timing=_timing(out, data),
        stream=stream,
    )
    return data, facts


def _reused_before(
    found: _Pass, *, known: set[tuple[int, int]], presented: set[tuple[int, int]]
) -> dict[tuple[int, int], str]:
    """The birds (slot, occupant) whose slot took the next object too early, and why."""
    out: dict[tuple[int, int], str] = {}
    for at_s, slot, occupant, was_on_c2, was_free in found.reuses:
        previous = (slot, occupant - 1)
        if previous in known and previous not in presented:
            out[previous] = (
                f"its slot {slot} took the next object at {at_s:.3f} s before it was presented"
            )
        elif previous in known and not was_free:
            out[previous] = (
                f"its slot {slot} was reused at {at_s:.3f} s while it was still in the plant "
                f"({'on C2' if was_on_c2 else 'on C1'})"
            )
    return out


def stream_facts(
    birds: list[BirdPlaced],
    *,
    found: _Pass,
    triggers: list[float],
    slip_events: tuple[SlipEvent, ...],
    false_alarms: tuple[float, ...],
    cycle_target_s: float,
) -> StreamFacts:
    """Each placed bird's fate and each window's figures."""
    by_slot = {(b.slot, b.occupant): b for b in birds}
    presented = {(slot, occ): at for at, slot, occ in found.transfers}
    trigger_of: dict[tuple[int, int], float | None] = {}
    for key, error in zip(found.trigger_birds, found.trigger_errors, strict=True):
        if key is not None:
            trigger_of[key] = error  # the last trigger while it was front-most
    reused_before = _reused_before(found, known=set(by_slot), presented=set(presented))
    departed = {(slot, occ) for _, slot, occ in found.departures}
    fates: list[BirdFate] = []
    for b in birds:
        key = (b.slot, b.occupant)

        def fate(
            kind: str, reason: str = "", b: BirdPlaced = b, key: tuple[int, int] = key
        ) -> BirdFate:
            at = presented.get(key) if kind == PRESENTED else None
            return BirdFate(
                bird=b.bird,
                slot=b.slot,
                placed_s=b.plant_time_s,
                late_s=b.late_s,
                walker=b.walker,
                fate=kind,
                presented_s=at,
                trigger_error_m=trigger_of.get(key) if kind == PRESENTED else None,
                reason=reason,
            )

        final = found.final.get(b.slot)
        if key in reused_before:
            fates.append(fate(LOST, reused_before[key]))
        elif key in presented:
            fates.append(fate(PRESENTED))
        elif key in departed:
            fates.append(fate(LOST, "left the modelled length without a transfer"))
        elif final is not None and final.occupant == b.occupant and final.in_use:
            fates.append(fate(ON_C1))
        else:
            fates.append(fate(LOST, "placed but never in its slot in the truth trace"))
    walking = [
        (b.plant_time_s, b.plant_time_s + b.walk_s + WALKER_ALARM_S) for b in birds if b.walker
    ]
    on_walkers = sum(any(lo <= a <= hi for lo, hi in walking) for a in false_alarms)
    return StreamFacts(
        false_alarms_on_walkers=on_walkers,
        birds=tuple(fates),
        windows=tuple(
            _windows(
                birds,
                presentations=found.presentations,
                triggers=triggers,
                trigger_errors=found.trigger_errors,
                slip_events=slip_events,
                false_alarms=false_alarms,
                cycle_target_s=cycle_target_s,
                end_s=found.end_s,
            )
        ),
        duration_s=found.end_s,
        false_alarms=len(false_alarms),
    )


def _windows(
    birds: list[BirdPlaced],
    *,
    presentations: list[float],
    triggers: list[float],
    trigger_errors: list[float | None],
    slip_events: tuple[SlipEvent, ...],
    false_alarms: tuple[float, ...],
    cycle_target_s: float,
    end_s: float,
) -> Iterator[Window]:
    # the trace ends a tick or so past the run's duration: that sliver joins the last window
    n = max(1, math.ceil((end_s - SLIVER_S) / WINDOW_S))
    ordered = sorted(presentations)
    cycles = [(b, b - a - cycle_target_s) for a, b in itertools.pairwise(ordered)]
    for w in range(n):
        lo, hi = w * WINDOW_S, end_s if w == n - 1 else (w + 1) * WINDOW_S
        if hi <= lo:
            break

        def inside(at_s: float, lo: float = lo, hi: float = hi) -> bool:
            return lo <= at_s < hi or (at_s == hi == end_s)

        slips = [e for e in slip_events if inside(e.onset_s)]
        yield Window(
            start_s=lo,
            end_s=hi,
            placed=sum(inside(b.plant_time_s) for b in birds),
            presented=sum(inside(p) for p in ordered),
            cycle_errors_s=tuple(e for at, e in cycles if inside(at)),
            trigger_errors_m=tuple(
                e for at, e in zip(triggers, trigger_errors, strict=True) if inside(at)
            ),
            slips=len(slips),
            detected=sum(e.alarm_at_s is not None for e in slips),
            false_alarms=sum(inside(a) for a in false_alarms),
        )


def is_stream_run(out: Path) -> bool:
    """The run in ``out`` fed a stream (its plan says so; False without a readable plan:
    the ordinary evaluation reports that)."""
    try:
        return RunPlan.read(Path(out)).stream is not None
    except (OSError, ValueError, RigError):
        return False


# ---------------------------------------------------------------- the judge


def stream_judge(e: StreamExpect, facts: RunFacts) -> Judgement:
    """Per bird and per minute (docs/scenarios.md, "Streams"). The per-minute limits
    hold for every full minute; a run shorter than a minute is judged on its one
    window, scaled to a minute."""
    sf = facts.stream
    if not isinstance(sf, StreamFacts):
        return Judgement(
            kind=e.kind,
            measurements=(count("birds", 0, low=1),),
            why=e.why,
            note="not a stream run: no birds to account for",
        )
    lost = sf.lost
    measurements = (
        count("birds", len(sf.birds), low=1),
        count("presented", sf.count(PRESENTED), low=e.presented_min),
        count("on_c1_at_end", sf.count(ON_C1)),
        Measurement(
            name="lost",
            unit=COUNT,
            value=float(len(lost)),
            high=e.lost_max,
            values=tuple(float(b.bird) for b in lost),
        ),
        *_per_minute(e, sf),
        *_alarms(e, sf, facts),
    )
    notes = [f"bird {b.bird} lost: {b.reason}" for b in lost[:5]]
    if len(lost) > 5:
        notes.append(f"... and {len(lost) - 5} more")
    return Judgement(kind=e.kind, measurements=measurements, why=e.why, note="; ".join(notes))


def _per_minute(e: StreamExpect, sf: StreamFacts) -> tuple[Measurement, ...]:
    """The per-minute limits, over the full minutes (or the one shorter window)."""
    windows = [w for w in sf.windows if w.full] or list(sf.windows)
    per_min = tuple(w.per_min(w.presented) for w in windows)
    cycle_p95 = tuple(w.cycle_error_p95_s for w in windows)
    trigger_p95 = tuple(w.trigger_error_p95_m for w in windows)
    return (
        Measurement(
            name="presented_per_min_least",
            unit=PER_MIN,
            value=min(per_min, default=None),
            low=e.presented_per_min_min,
            values=per_min,
        ),
        Measurement(
            name="cycle_error_p95_worst_minute",
            unit="s",
            value=_worst(cycle_p95),
            high=e.cycle_error_p95_max_s,
            values=cycle_p95,
        ),
        Measurement(
            name="trigger_error_p95_worst_minute",
            unit="m",
            value=_worst(trigger_p95),
            high=e.trigger_error_p95_max_m,
            values=trigger_p95,
        ),
    )


def _alarms(e: StreamExpect, sf: StreamFacts, facts: RunFacts) -> tuple[Measurement, ...]:
    """True slips and their alarms, false alarms (those on walkers reported apart)."""
    missed = [ev for ev in facts.slip_events if ev.alarm_at_s is None]
    return (
        Measurement(
            name="slips",
            unit=COUNT,
            value=float(len(facts.slip_events)),
            # a bound on missed slips over a run in which nothing slipped shows nothing:
            # a controller that never alarms would pass it
            low=1.0 if e.missed_slips_max is not None else None,
            values=tuple(float(w.slips) for w in sf.windows),
        ),
        Measurement(
            name="slips_missed",
            unit=COUNT,
            value=float(len(missed)),
            high=e.missed_slips_max,
            values=tuple(float(w.slips - w.detected) for w in sf.windows),
        ),
        Measurement(
            name="false_alarms_per_h",
            unit=PER_H,
            value=sf.false_alarms_per_h,
            high=e.false_alarms_per_h_max,
            values=tuple(float(w.false_alarms) for w in sf.windows),
        ),
        # reported, not judged: the controller cannot tell a walking bird from a slipping one
        Measurement(
            name="false_alarms_on_walkers_per_h",
            unit=PER_H,
            value=sf.per_h(sf.false_alarms_on_walkers),
            values=(float(sf.false_alarms_on_walkers),),
        ),
    )


def _worst(values: tuple[float | None, ...]) -> float | None:
    """The largest of per-window figures; None when a window has none (never passes)."""
    if not values or any(v is None for v in values):
        return None
    return max(v for v in values if v is not None)
