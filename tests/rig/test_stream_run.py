"""A stream through the rig, closed loop in virtual time: more birds than the plant has
slots ride through it, each slot reused only once its bird has left the end of C2 (out
of every array's sight, off the drum), and every bird is accounted for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from rig.cli.execute import execute
from rig.plan.plan import load_plan
from rig.records.birds import read_birds

STREAM_SCENARIO = {
    "name": "stream_through_the_slots",
    "seed": 4,
    "duration_s": 24.0,
    "time": "virtual",
    "plant": {
        "stream": {
            "count": 18,
            "spacing_m": {"dist": "uniform", "low": 0.62, "high": 0.85},
            "length_m": {"dist": "uniform", "low": 0.2, "high": 0.3},
            "walkers": 0.2,
            "walk_in_sight": False,
        }
    },
    "expect": [
        {"kind": "stream", "presented_min": 15, "lost_max": 0},
        {"kind": "cycle_time", "target_s": 1.0, "max_error_s": 0.25},
    ],
}


@pytest.fixture(scope="module")
def stream_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("stream")
    path = folder / "stream.yaml"
    path.write_text(yaml.safe_dump(STREAM_SCENARIO))
    plan = load_plan(path)
    outcome = execute(plan, out=folder / "run", progress=False)
    assert outcome.error is None, outcome.error
    return outcome.out


def test_slots_are_reused_only_off_the_end_of_c2(stream_run: Path) -> None:
    plan = load_plan(stream_run.parent / "stream.yaml")
    p = plan.plant_parameters
    c2_end_m = float(p["c2_end_m"])
    last_beam_m = max(
        float(p["lah1_x_m"]) + (int(p["lah1_beams"]) - 1) * float(p["lah1_pitch_m"]),
        float(p["lah2_x_m"]) + (int(p["lah2_beams"]) - 1) * float(p["lah2_pitch_m"]),
        float(p["lav_x_m"]),
    )
    first_array_m = min(float(p["lah1_x_m"]), float(p["lav_x_m"]))
    assert c2_end_m > last_beam_m  # C2 ends out of every array's sight
    trace = pq.read_table(stream_run / "trace.parquet").to_pydict()
    t = np.asarray(trace["plant_time_s"])
    birds = list(read_birds(stream_run))
    assert len(birds) == 18
    reused = [b for b in birds if b.occupant > 1]
    assert len(reused) >= 18 - 8  # more birds than slots: slots were reused
    for b in birds:
        k = b.slot
        # the row the placement was decided on: the slot free, its last bird off C2's end
        at = int(np.searchsorted(t, b.plant_time_s))
        assert trace[f"obj{k}_in_use"][at] is False or trace[f"obj{k}_placed"][at] == b.occupant
        before = max(0, at - 1)
        assert trace[f"obj{k}_in_use"][before] is False, f"bird {b.bird}: slot {k} in use"
        if b.occupant > 1:
            assert trace[f"obj{k}_on_c2"][before] is True
            assert trace[f"obj{k}_rear_m"][before] >= c2_end_m - 1e-9
            assert trace[f"obj{k}_held"][before] is False
        # the new bird enters upstream of every array
        assert b.x0_m < first_array_m
        after = np.flatnonzero(np.asarray(trace[f"obj{k}_placed"]) == b.occupant)
        assert len(after), f"bird {b.bird} never in slot {k}"
        assert trace[f"obj{k}_front_m"][after[0]] < first_array_m


def test_every_bird_of_the_stream_is_accounted_for(stream_run: Path) -> None:
    import json

    metrics = json.loads((stream_run / "metrics.json").read_text())
    stream = metrics["facts"]["stream"]
    fates = [b["fate"] for b in stream["per_bird"]]
    assert len(fates) == 18
    assert set(fates) <= {"presented", "on_c1_at_end", "lost"}
    assert stream["lost"] == []
    assert fates.count("presented") == len(metrics["facts"]["presentations_at_s"])
    assert fates.count("presented") + fates.count("on_c1_at_end") == 18
    # presented in the order they entered, each at its own trigger
    presented = [b for b in stream["per_bird"] if b["fate"] == "presented"]
    assert [b["bird"] for b in presented] == sorted(b["bird"] for b in presented)
    assert all(abs(b["trigger_error_m"]) < 0.01 for b in presented)
    assert metrics["passed"], [e for e in metrics["expectations"] if not e["passed"]]
