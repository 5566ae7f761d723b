"""The c2_pitch judge: the birds' pitch on C2 read from the truth, so that a controller
which lets a cycle lost on C1 reach the line downstream fails, and a pitch that cannot
be told never passes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from rig.cli.execute import execute
from rig.evaluate.facts import RunFacts
from rig.evaluate.judges import c2_pitch
from rig.plan.plan import load_plan
from rig.plan.scenario import C2Pitch

REPO = Path(__file__).resolve().parents[2]
C2_PITCH = REPO / "scenarios" / "singulation" / "c2_pitch_tc1_0.yaml"
EXPECT = C2Pitch(kind="c2_pitch", pitch_m=0.46, max_error_m=0.023)


def _facts(pitches: tuple[tuple[float, float | None], ...]) -> RunFacts:
    # only the field the judge reads matters; the rest are a run's empty facts
    fields = {f.name: None for f in dataclasses.fields(RunFacts) if f.init}
    return RunFacts(**{**fields, "c2_pitches": pitches})  # type: ignore[arg-type]


def test_pitches_at_the_pitch_pass_and_one_off_fails() -> None:
    held = ((2.0, 0.455), (3.0, 0.47), (4.0, 0.46))
    assert c2_pitch(EXPECT, _facts(held)).passed
    # 0.628 m: C2 at constant speed behind a cycle of 1.37 s (the bird beyond the envelope)
    assert not c2_pitch(EXPECT, _facts((*held, (5.4, 0.628)))).passed
    # too close is as wrong as too far
    assert not c2_pitch(EXPECT, _facts((*held, (5.4, 0.40)))).passed


def test_no_pitch_or_one_not_told_never_passes() -> None:
    assert not c2_pitch(EXPECT, _facts(())).passed
    assert not c2_pitch(EXPECT, _facts(((2.0, 0.46), (3.0, None)))).passed


def test_the_c2_pitch_scenario_fails_without_the_policy(tmp_path: Path) -> None:
    # the shipped scenario passes with singulation.c2_pitch (scenarios/); with C2 at its
    # constant speed the same run must fail its c2_pitch expectation, and only that one
    data = yaml.safe_load(C2_PITCH.read_text(encoding="utf-8"))
    data["controller"]["singulation"]["c2_pitch"] = False
    data["time"] = "virtual"
    path = tmp_path / "no_c2_pitch.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    outcome = execute(load_plan(path), out=tmp_path / "run", progress=False)
    assert outcome.error is None
    verdicts = {j.kind: j.passed for j in outcome.judgements}
    assert verdicts.pop("c2_pitch") is False
    assert all(verdicts.values()), verdicts
