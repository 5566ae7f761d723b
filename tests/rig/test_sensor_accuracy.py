"""Table IV's sensor_accuracy: the reading errors (rig.evaluate.analysis.reading_errors)
and their judge, on readings made here from a known motion: an edge read the way LAH1
reads it passes, one shifted by 20 mm or compared with another object's truth fails."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rig.evaluate.analysis import reading_errors
from rig.evaluate.facts import RunFacts
from rig.evaluate.judges import judge
from rig.plan.plan import load_plan
from rig.plan.scenario import SensorAccuracy
from tests.rig.test_judges import facts

PITCH_M = 0.005
POLL_S = 0.04
TAU_S = 0.25
SPEED_M_S = 0.4
LATENCY_S = 0.013

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "table4_accuracy.yaml"


def _table_iv() -> SensorAccuracy:
    """The limits of scenarios/paper/table4_accuracy.yaml, read from it."""
    found = [e for e in load_plan(SCENARIO).scenario.expect if isinstance(e, SensorAccuracy)]
    assert len(found) == 1
    return found[0]


TABLE_IV = _table_iv()


def front_m(t: float, x0_m: float) -> float:
    """A front on a belt stepped from rest to 0.4 m/s at t = 0 through a lag tau."""
    if t <= 0.0:
        return x0_m
    return x0_m + SPEED_M_S * (t - TAU_S * (1.0 - math.exp(-t / TAU_S)))


def speed_m_s(t: float) -> float:
    return 0.0 if t <= 0.0 else SPEED_M_S * (1.0 - math.exp(-t / TAU_S))


def acceleration_m_s2(t: float) -> float:
    return 0.0 if t <= 0.0 else SPEED_M_S / TAU_S * math.exp(-t / TAU_S)


def polls(phase_s: float = 0.0137) -> list[float]:
    return [-0.2 + k * POLL_S + phase_s for k in range(60)]


def lah_reading(t: float, x0_m: float, *, pitch_m: float = PITCH_M) -> float:
    """The downstream-most blocked beam (beam i at (i - 1) pitch) a latency ago."""
    return math.floor(front_m(t - LATENCY_S, x0_m) / pitch_m) * pitch_m


def run_facts_of(
    edges: list[float | None], *, truth_x0_m: float, phase_s: float = 0.0137
) -> RunFacts:
    times = polls(phase_s)
    errors = reading_errors(
        times_s=times,
        edges_m=edges,
        truth_m=[front_m(t, truth_x0_m) for t in times],
        truth_speed_m_s=[speed_m_s(t) for t in times],
        truth_acceleration_m_s2=[acceleration_m_s2(t) for t in times],
        readings=50,
    )
    return facts(accuracy={1: errors})


def value(f: RunFacts, name: str) -> float | None:
    j = judge(TABLE_IV, f)
    return next(m.value for m in j.measurements if m.name == name)


def test_an_edge_read_as_lah1_reads_passes() -> None:
    times = polls()
    f = run_facts_of([lah_reading(t, 0.2) for t in times], truth_x0_m=0.2)
    j = judge(TABLE_IV, f)
    assert j.passed, j.to_json()
    # 50 readings from the step on (t >= 0), the polls before it give (5) its history
    assert value(f, "readings") == 50
    assert f.accuracy[1].times_s[0] == pytest.approx(0.0137)
    # floor (2.5 mm on average) plus the latency at up to 0.4 m/s: between the two
    offset = value(f, "position_offset")
    assert offset is not None
    assert 0.0025 < offset < 0.0025 + SPEED_M_S * LATENCY_S + 0.001


# An ideal array (the edge floored to its beam a latency late, no noise, no filter) at
# 40 poll phases and 10 beam offsets: no array of this pitch reads better than it does
PHASES_S = [k * POLL_S / 40 for k in range(40)]
OFFSETS_M = [0.2 + k * PITCH_M / 10 for k in range(10)]
SCATTER = {
    "position_mean": "position_mean_max_m",
    "position_std": "position_std_max_m",
    "velocity_mean": "velocity_mean_max_m_s",
    "acceleration_mean": "acceleration_mean_max_m_s2",
}


def ideal_worst(*, pitch_m: float = PITCH_M) -> dict[str, float]:
    """Each scatter figure's largest value for the ideal array over every phase and
    beam offset."""
    worst = dict.fromkeys(SCATTER, 0.0)
    for phase_s in PHASES_S:
        for x0_m in OFFSETS_M:
            times = polls(phase_s)
            edges: list[float | None] = [lah_reading(t, x0_m, pitch_m=pitch_m) for t in times]
            f = run_facts_of(edges, truth_x0_m=x0_m, phase_s=phase_s)
            for name in SCATTER:
                v = value(f, name)
                assert v is not None
                worst[name] = max(worst[name], v)
    return worst


def test_the_limits_lie_half_again_above_an_ideal_arrays_worst_phase() -> None:
    # A limit at the quantization's own level fails by the poll phase (Table IV's std
    # and acceleration limits once did, in four of ten real-time runs); one far above
    # it would pass a chain that reads worse than its beams
    worst = ideal_worst()
    for name, limit_field in SCATTER.items():
        limit = getattr(TABLE_IV, limit_field)
        assert 1.45 * worst[name] <= limit <= 1.55 * worst[name], (name, worst[name], limit)


def test_an_edge_read_at_twice_the_pitch_fails_at_every_phase() -> None:
    # a chain that loses every other beam (10 mm resolution): its offset still passes,
    # its derivatives fail at every phase and beam offset
    for phase_s in PHASES_S[::5]:
        for x0_m in OFFSETS_M[::3]:
            times = polls(phase_s)
            edges: list[float | None] = [lah_reading(t, x0_m, pitch_m=2 * PITCH_M) for t in times]
            f = run_facts_of(edges, truth_x0_m=x0_m, phase_s=phase_s)
            failed = {m.name for m in judge(TABLE_IV, f).measurements if not m.passed}
            assert "position_offset" not in failed
            assert {"velocity_mean", "acceleration_mean"} <= failed, (phase_s, x0_m)


def test_readings_shifted_by_20_mm_fail_on_the_offset() -> None:
    times = polls()
    f = run_facts_of([lah_reading(t, 0.2) + 0.020 for t in times], truth_x0_m=0.2)
    j = judge(TABLE_IV, f)
    assert not j.passed
    assert [m.name for m in j.measurements if not m.passed] == ["position_offset"]


def test_readings_of_another_object_fail() -> None:
    # the edge of an object that stood still on another surface, against the truth of
    # the box on the stepped belt: position, velocity and acceleration all off
    times = polls()
    f = run_facts_of([0.2 for _ in times], truth_x0_m=0.2)
    failed = {m.name for m in judge(TABLE_IV, f).measurements if not m.passed}
    assert {"position_offset", "position_mean", "velocity_mean"} <= failed


def test_too_few_readings_fail() -> None:
    # the edge left the array after 30 polls: 20 readings short of Table IV's 50
    times = polls()
    edges: list[float | None] = [lah_reading(t, 0.2) for t in times[:35]]
    edges += [None] * (len(times) - 35)
    f = run_facts_of(edges, truth_x0_m=0.2)
    j = judge(TABLE_IV, f)
    assert not j.passed
    assert "readings" in {m.name for m in j.measurements if not m.passed}


def test_no_reading_at_all_fails() -> None:
    assert not judge(TABLE_IV, facts()).passed
