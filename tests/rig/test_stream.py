"""Streams (docs/scenarios.md "Streams", docs/plant.md "Slots"): the arrival process is
validated and reproducible, the slot feeder places birds only in free slots, and the
chunked evaluation accounts for every bird, so that its judges fail on records where a
bird was lost or presented off-cycle."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rig.evaluate import stream as stream_eval
from rig.evaluate.evaluate import evaluate
from rig.plan.plan import RunPlan, load_plan
from rig.plan.stream import StreamSpec
from rig.plan.yaml_source import YamlValidationError
from rig.plant.slots import Bird, SlotFeeder
from rig.records.birds import BirdPlaced, BirdWriter
from rig.records.schema import CanRecord, JsonLinesWriter, RunEvent, RunInfo
from tests.rig import handmade

STREAM = {
    "spacing_m": {"dist": "uniform", "low": 0.6, "high": 0.85},
    "length_m": {"dist": "uniform", "low": 0.2, "high": 0.3},
    "walkers": 0.2,
}


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------- the arrival process


@pytest.mark.parametrize(
    ("stream", "line", "message"),
    [
        (
            "    spacing_m: {dist: uniform, low: 0.2, high: 0.8}\n",
            4,
            "plant.stream: Value error, spacing_m's lowest value 0.2 m does not exceed the "
            "longest bird (0.25 m)",
        ),
        (
            "    spacing_m: {dist: fixed, value: 0.7}\n    rate_per_min: 60\n",
            4,
            "give exactly one of spacing_m",
        ),
        ("    spacing_m: {dist: envelope, margin: 0.6}\n", 5, "plant.stream.spacing_m.envelope"),
        (
            "    spacing_m: {dist: fixed, value: 0.7}\n    walkerz: 0.1\n",
            6,
            "did you mean 'walkers'",
        ),
        (
            "    interval_s: {dist: normal, mean: 1.0, std: 0.1, low: 1.2, high: 2.0}\n",
            5,
            "mean = 1.0 lies outside [low, high]",
        ),
    ],
)
def test_a_bad_stream_is_refused_with_its_line_and_field(
    tmp_path: Path, stream: str, line: int, message: str
) -> None:
    path = _write(tmp_path, f"name: s\nduration_s: 5\nplant:\n  stream:\n{stream}")
    with pytest.raises(YamlValidationError) as info:
        load_plan(path)
    text = str(info.value)
    assert f"{path}:{line}:" in text
    assert message in text


def test_a_stream_is_reproducible_for_a_seed() -> None:
    def draw(seed: int, count: int | None = None) -> list[Bird]:
        plan = handmade.plan(seed=seed, plant={"stream": {**STREAM, "count": count}})
        assert plan.stream is not None
        return list(itertools.islice(plan.stream.birds(), 50))

    first, again, other = draw(7), draw(7), draw(8)
    assert first == again
    assert first != other
    # the count ends the stream, it does not change its birds
    assert draw(7, count=20) == first[:20]
    spacings = [b.spacing_m for b in first]
    assert all(s is not None and 0.6 <= s <= 0.85 for s in spacings)
    assert all(0.2 <= b.length_m <= 0.3 for b in first)
    walkers = [b for b in first if b.walker]
    assert 3 <= len(walkers) <= 20  # a fifth of 50, drawn
    assert all(b.mu_k <= b.mu_s for b in first)


def test_the_envelope_spacing_is_the_controllers_observable_envelope() -> None:
    plan = handmade.plan(plant={"stream": {"spacing_m": {"dist": "envelope", "margin": 0.0}}})
    assert plan.stream is not None
    assert plan.stream.spacing is not None
    # docs/controller.md's table at t_c = 1.0 s: 0.574..0.895 m from the cap
    assert plan.stream.spacing.model_dump()["low"] == pytest.approx(0.574, abs=0.002)
    assert plan.stream.spacing.model_dump()["high"] == pytest.approx(0.895, abs=0.002)


def test_a_stream_plan_uses_every_slot_and_ends_c2_past_lah2() -> None:
    plan = handmade.plan(plant={"stream": STREAM})
    assert plan.n_objects == 8
    assert "obj8_in_use" in plan.truth_columns
    assert "obj8_placed" in plan.truth_columns
    lah2_end = plan.plant_parameters["lah2_x_m"] + 119 * plan.plant_parameters["lah2_pitch_m"]
    assert plan.plant_parameters["c2_end_m"] > lah2_end
    assert plan.stream is not None
    assert plan.stream.entry_m < plan.geometry.lah1_x_m


# ---------------------------------------------------------------- the slot feeder


def _row(t_s: float, c1_m: float, **slots: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"plant_time_s": t_s, "rig_time_s": t_s, "c1_position_m": c1_m}
    for k in range(1, 9):
        s = slots.get(f"s{k}", {})
        row[f"obj{k}_in_use"] = s.get("in_use", False)
        row[f"obj{k}_placed"] = s.get("placed", 0)
        row[f"obj{k}_on_c2"] = s.get("on_c2", False)
        row[f"obj{k}_front_m"] = s.get("front", 0.0)
        row[f"obj{k}_rear_m"] = s.get("front", 0.0) - 0.25
    return row


def _birds(spacing_m: float) -> list[Bird]:
    return [
        Bird(
            index=i,
            shape=2,
            length_m=0.25,
            height_m=0.2,
            mass_kg=2.0,
            mu_s=0.6,
            mu_k=0.5,
            spacing_m=spacing_m,
        )
        for i in range(1, 20)
    ]


def test_the_feeder_places_birds_at_their_spacing_in_free_slots_only() -> None:
    feeder = SlotFeeder(iter(_birds(0.7)), entry_m=0.95)
    inputs, placed = feeder.on_row(_row(0.0, 0.0))
    # the stream's head enters at once, in the first free slot, at the entry point
    assert [(p.bird.index, p.slot, p.x0_m) for p in placed] == [(1, 1, 0.95)]
    assert inputs["obj1_place"] == 1
    assert inputs["obj1_next_x0_m"] == 0.95
    s1 = {"in_use": True, "placed": 1, "front": 1.3}
    # the belt has carried it 0.69 m: the next, 0.7 m behind, is not in yet
    assert feeder.on_row(_row(1.0, 0.69, s1=s1)) == ({}, [])
    inputs, placed = feeder.on_row(_row(1.01, 0.702, s1=s1))
    assert [(p.bird.index, p.slot) for p in placed] == [(2, 2)]
    assert placed[0].x0_m == pytest.approx(0.952)
    # every slot in use, one on C2 but not off its end: the due bird waits at the infeed
    full = {
        f"s{k}": {"in_use": True, "placed": int(k <= 2), "front": 2.0, "on_c2": True}
        for k in range(1, 9)
    }
    assert feeder.on_row(_row(2.1, 1.41, **full)) == ({}, [])
    assert feeder.waiting_since_s == pytest.approx(2.1)
    # slot 5's bird left the end of C2: it takes the waiting bird, at the entry point
    full["s5"] = {"in_use": False, "placed": 0, "front": 2.7, "on_c2": True}
    inputs, placed = feeder.on_row(_row(2.5, 1.69, **full))
    assert [(p.bird.index, p.slot) for p in placed] == [(3, 5)]
    assert placed[0].x0_m == 0.95
    assert placed[0].late_s == pytest.approx(0.4)
    assert inputs["obj5_place"] == 1


def test_the_feeder_never_places_a_bird_twice_in_a_slot_before_the_plant_took_it() -> None:
    feeder = SlotFeeder(iter(_birds(0.3)), entry_m=0.95)
    _, placed = feeder.on_row(_row(0.0, 0.0))
    assert [p.slot for p in placed] == [1]
    # the next row comes before the FMU stepped: slot 1 still reads free and unplaced
    _, placed = feeder.on_row(_row(0.0, 0.31))
    assert [p.slot for p in placed] == [2]


# ---------------------------------------------------------------- hand-made stream runs

N_BIRDS = 12
SPEED_M_S = 0.5


def _stream_run(
    tmp_path: Path,
    *,
    presented_at: list[float],
    reuse_early: int | None = None,
    drop_transfer: int | None = None,
    stream_expect: dict[str, Any] | None = None,
) -> Path:
    """A stream run's folder made by hand: bird i (1-based) enters slot (i - 1) % 8 + 1,
    is triggered on E_D 0.2 s before it is presented at ``presented_at[i - 1]`` and leaves
    the end of C2 1.5 s later. ``reuse_early``: that bird's slot takes the bird 8 places
    later before it was presented; ``drop_transfer``: that bird leaves C2's end with no
    transfer. ``stream_expect``: more limits of the stream expectation."""
    plan = handmade.plan(
        duration_s=20.0,
        plant={"stream": {"spacing_m": {"dist": "fixed", "value": 0.7}}},
        expect=[
            {
                "kind": "stream",
                "presented_min": N_BIRDS - 1,
                "cycle_error_p95_max_s": 0.1,
                **(stream_expect or {}),
            },
            {"kind": "cycle_time", "target_s": 1.0, "max_error_s": 0.25},
        ],
    )
    folder = tmp_path / "run"
    folder.mkdir()
    plan.write(folder)
    RunInfo(
        scenario=plan.name,
        scenario_path="handmade.yaml",
        pid=1,
        started_wall_time="",
        state="complete",
        complete=True,
        origin_clock_s=handmade.ORIGIN_CLOCK_S,
        time="virtual",
        health={"plant_lag_p99_s": 0.0, "plant_lag_max_s": 0.0},
    ).write(folder)
    target = plan.geometry.trigger_target_m
    t = np.round(np.arange(0.0, 20.0, 0.002), 6)
    cols: dict[str, np.ndarray] = {
        "plant_time_s": t,
        "rig_time_s": t,
        "singulator_transfers": np.zeros(len(t), dtype=np.int32),
    }
    for k in range(1, 9):
        cols[f"obj{k}_front_m"] = np.zeros(len(t))
        cols[f"obj{k}_in_use"] = np.zeros(len(t), dtype=bool)
        cols[f"obj{k}_placed"] = np.zeros(len(t), dtype=np.int32)
        for flag in ("on_c2", "slipping", "held"):
            cols[f"obj{k}_{flag}"] = np.zeros(len(t), dtype=bool)
    writer = BirdWriter(folder)
    can = JsonLinesWriter(folder / "can.jsonl")
    occupants: dict[int, int] = {}
    for i, at_s in enumerate(presented_at, start=1):
        slot = (i - 1) % 8 + 1
        occupants[slot] = occupants.get(slot, 0) + 1
        trigger_s = at_s - 0.2
        placed_s = trigger_s - 1.0
        left_s = at_s + 1.5
        if reuse_early is not None and i == reuse_early + 8:
            placed_s = presented_at[reuse_early - 1] - 0.6  # before the earlier one's transfer
        lives = (t >= placed_s) & (t < left_s)
        cols[f"obj{slot}_placed"][t >= placed_s] = occupants[slot]
        cols[f"obj{slot}_in_use"][lives] = True
        on_c1 = lives & (t < at_s)
        cols[f"obj{slot}_front_m"][on_c1] = target + SPEED_M_S * (t[on_c1] - trigger_s)
        if i != drop_transfer:
            cols[f"obj{slot}_on_c2"][lives & (t >= at_s)] = True
            cols["singulator_transfers"][t >= at_s] += 1
        writer.write(
            BirdPlaced(
                clock_s=handmade.ORIGIN_CLOCK_S + placed_s,
                plant_time_s=placed_s,
                bird=i,
                slot=slot,
                occupant=occupants[slot],
                due_s=placed_s,
                x0_m=0.95,
                shape=2,
                length_m=0.25,
                height_m=0.2,
                mass_kg=2.0,
                mu_s=0.6,
                mu_k=0.5,
            )
        )
        for record in handmade.drum_trigger(trigger_s, 3, 1571 * i):
            can.write(record.to_json())
    writer.close()
    can.close()
    events = JsonLinesWriter(folder / "events.jsonl")
    events.write(handmade.CONTROLLER_IS_CONTROLLER.to_json())
    events.close()
    # row groups of 4,000 rows, as the rig writes them (of 16,384): chunks cross them
    pq.write_table(pa.table(cols), folder / "trace.parquet", row_group_size=4000)
    return folder


def _on_cycle() -> list[float]:
    return [2.0 + i for i in range(N_BIRDS)]


def _judgement(evaluation: Any, kind: str) -> Any:
    return next(j for j in evaluation.judgements if j.kind == kind)


def test_every_bird_of_a_good_stream_is_accounted_for_and_passes(tmp_path: Path) -> None:
    ev = evaluate(_stream_run(tmp_path, presented_at=_on_cycle()))
    sf = ev.facts.stream
    assert isinstance(sf, stream_eval.StreamFacts)
    assert [b.fate for b in sf.birds] == ["presented"] * N_BIRDS
    assert [b.presented_s for b in sf.birds] == pytest.approx(_on_cycle(), abs=0.003)
    assert all(b.trigger_error_m is not None and abs(b.trigger_error_m) < 1e-3 for b in sf.birds)
    assert ev.facts.trigger_errors_m == pytest.approx([0.0] * N_BIRDS, abs=1e-3)
    assert ev.passed, [j.to_json() for j in ev.judgements if not j.passed]


def test_a_bound_on_missed_slips_fails_a_run_in_which_nothing_slipped(tmp_path: Path) -> None:
    # nothing slips in this stream: "at most 0 missed" would pass a controller that never
    # alarms, so the bound asks for a slip to have happened
    ev = evaluate(
        _stream_run(tmp_path, presented_at=_on_cycle(), stream_expect={"missed_slips_max": 0})
    )
    judged = _judgement(ev, "stream")
    assert not judged.passed
    assert [m.name for m in judged.measurements if not m.passed] == ["slips"]
    assert next(m for m in judged.measurements if m.name == "slips_missed").value == 0


def test_a_bird_whose_slot_was_reused_before_it_was_presented_is_lost(tmp_path: Path) -> None:
    ev = evaluate(_stream_run(tmp_path, presented_at=_on_cycle(), reuse_early=3))
    lost = ev.facts.stream.lost
    assert [b.bird for b in lost] == [3]
    assert "before it was presented" in lost[0].reason
    judged = _judgement(ev, "stream")
    assert not judged.passed
    assert {m.name: m.value for m in judged.measurements}["lost"] == 1.0
    assert "bird 3 lost" in judged.note


def test_a_bird_that_left_c2_without_a_transfer_is_lost(tmp_path: Path) -> None:
    ev = evaluate(_stream_run(tmp_path, presented_at=_on_cycle(), drop_transfer=5))
    lost = ev.facts.stream.lost
    assert [(b.bird, b.reason) for b in lost] == [
        (5, "left the modelled length without a transfer")
    ]
    assert not _judgement(ev, "stream").passed


def test_birds_presented_off_cycle_fail_the_stream_and_cycle_judges(tmp_path: Path) -> None:
    # every other cycle 0.6 s, then 1.4 s: on average a bird a second, never on cycle
    off = [2.0 + i + (0.4 if i % 2 else 0.0) for i in range(N_BIRDS)]
    ev = evaluate(_stream_run(tmp_path, presented_at=off))
    assert ev.facts.stream.count("presented") == N_BIRDS  # none lost: only the cycle is off
    stream_j, cycle_j = _judgement(ev, "stream"), _judgement(ev, "cycle_time")
    assert not cycle_j.passed
    assert not stream_j.passed
    p95 = {m.name: m for m in stream_j.measurements}["cycle_error_p95_worst_minute"]
    assert p95.value == pytest.approx(0.4, abs=0.01)
    assert not p95.passed


def test_the_chunked_evaluation_finds_what_the_whole_trace_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _stream_run(tmp_path, presented_at=_on_cycle())
    whole = evaluate(folder).facts
    monkeypatch.setattr(stream_eval, "CHUNK_ROWS", 333)  # borders everywhere
    chunked = evaluate(folder).facts
    assert chunked.presentations_at_s == whole.presentations_at_s
    assert chunked.trigger_errors_m == whole.trigger_errors_m
    assert chunked.stream.to_json() == whole.stream.to_json()
    # a gzipped bus record (as a stream run leaves it) reads the same
    from rig.records.schema import gzip_file

    packed = gzip_file(folder / "can.jsonl")
    assert packed is not None
    assert packed.name == "can.jsonl.gz"
    assert not (folder / "can.jsonl").exists()
    assert evaluate(folder).facts.triggers_at_s == whole.triggers_at_s
    # and the ordinary evaluation of the same files agrees
    from rig.evaluate.evaluate import evaluate_data
    from rig.evaluate.loaded import load_run

    plain = evaluate_data(load_run(folder)).facts
    assert plain.presentations_at_s == whole.presentations_at_s
    assert plain.trigger_errors_m == pytest.approx(whole.trigger_errors_m)
    assert plain.triggers_at_s == whole.triggers_at_s


def test_metrics_of_a_stream_run_carry_the_per_minute_figures(tmp_path: Path) -> None:
    from rig.evaluate.evaluate import write_metrics
    from tests.schemas import validate_metrics

    folder = _stream_run(tmp_path, presented_at=_on_cycle())
    ev = evaluate(folder)
    doc = json.loads(write_metrics(folder, ev).read_text())
    validate_metrics(doc)
    windows = doc["facts"]["stream"]["windows"]
    assert len(windows) == 1
    assert windows[0]["presented"] == N_BIRDS
    units = {m["name"]: m["unit"] for e in doc["expectations"] for m in e["measurements"]}
    assert units["presented_per_min_least"] == "1/min"
    assert units["false_alarms_per_h"] == "1/h"


def test_a_stream_judgement_on_a_run_without_a_stream_fails() -> None:
    from rig.evaluate.facts import run_facts
    from rig.plan.scenario import StreamExpect

    data = handmade.run(handmade.plan())
    judged = stream_eval.stream_judge(StreamExpect(kind="stream", presented_min=1), run_facts(data))
    assert not judged.passed


_ = (RunPlan, RunEvent, CanRecord, StreamSpec)
