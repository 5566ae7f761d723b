"""A controller that never reacts (tests/rig/inert_controller.py: it polls, runs the
line and shuts down cleanly when asked, but does nothing about any fault) fails every
fault expectation of every shipped fault scenario: a PASS there means the controller
reacted. Each run is a real closed-loop run of that scenario's plan, a few seconds."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest

from rig.evaluate.evaluate import evaluate
from rig.plan.plan import load_plan
from rig.run.runner import run_plan

REPO = Path(__file__).resolve().parents[2]
# real-time closed-loop runs: beside another test on a 2-core machine the inert
# controller's start-up (its SDO configuration) timed out and it exited before it came
# up (3 of 12 under -n 2 at load 9); ci/check runs these one at a time
pytestmark = pytest.mark.realtime

REACTIONS = {"safe_state", "sensor_fault", "recovery"}
FAULT_SCENARIOS = sorted(
    path
    for path in (REPO / "scenarios" / "faults").glob("*.yaml")
    if any(e.kind in REACTIONS for e in load_plan(path).scenario.expect)
)


def inert(config_path: Path) -> list[str]:
    return [sys.executable, "-m", "tests.rig.inert_controller", "--config", str(config_path)]


def test_the_fault_suite_asks_for_reactions() -> None:
    assert len(FAULT_SCENARIOS) >= 4, FAULT_SCENARIOS


@pytest.mark.parametrize("path", FAULT_SCENARIOS, ids=lambda p: p.stem)
def test_a_controller_that_never_reacts_fails_every_fault_expectation(
    path: Path, tmp_path: Path
) -> None:
    plan = load_plan(path)
    out = tmp_path / plan.name
    asyncio.run(run_plan(plan, out=out, progress=False, command=inert))
    evaluation = evaluate(out)
    reactions = [j for j in evaluation.judgements if j.kind in REACTIONS]
    assert reactions
    for j in reactions:
        assert not j.passed, f"{plan.name}: {j.kind} passed a controller that never reacts: {j}"
    assert not evaluation.passed
