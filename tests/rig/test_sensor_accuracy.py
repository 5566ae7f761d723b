"""Table IV's sensor_accuracy: the reading errors (rig.evaluate.analysis.reading_errors)
and their judge, on readings made here from a known motion: an edge read the way LAH1
reads it passes, one shifted by 20 mm or compared with another object's truth fails."""

from __future__ import annotations

import math

import pytest

from rig.evaluate.analysis import reading_errors
from rig.evaluate.facts import RunFacts
from rig.evaluate.judges import judge
from rig.plan.scenario import SensorAccuracy
from tests.rig.test_judges import facts

PITCH_M = 0.005
POLL_S = 0.04
TAU_S = 0.25
SPEED_M_S = 0.4
LATENCY_S = 0.013

# the limits of scenarios/paper/table4_accuracy.yaml
TABLE_IV = SensorAccuracy(
    kind="sensor_accuracy",
    readings=50,
    position_offset_max_m=0.0125,
    position_mean_max_m=0.0025,
    position_std_max_m=0.0015,
    velocity_mean_max_m_s=0.125,
    acceleration_mean_max_m_s2=6.25,
)


def front_m(t: float, x0_m: float) -> float:
    """A front on a belt stepped from rest to 0.4 m/s at t = 0 through a lag tau."""
    if t <= 0.0:
        return x0_m
    return x0_m + SPEED_M_S * (t - TAU_S * (1.0 - math.exp(-t / TAU_S)))


def speed_m_s(t: float) -> float:
    return 0.0 if t <= 0.0 else SPEED_M_S * (1.0 - math.exp(-t / TAU_S))


def acceleration_m_s2(t: float) -> float:
    return 0.0 if t <= 0.0 else SPEED_M_S / TAU_S * math.exp(-t / TAU_S)


def polls() -> list[float]:
    return [-0.2 + k * POLL_S + 0.0137 for k in range(60)]


def lah_reading(t: float, x0_m: float) -> float:
    """The downstream-most blocked beam (beam i at (i - 1) pitch) a latency ago."""
    return math.floor(front_m(t - LATENCY_S, x0_m) / PITCH_M) * PITCH_M


def run_facts_of(edges: list[float | None], *, truth_x0_m: float) -> RunFacts:
    times = polls()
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
