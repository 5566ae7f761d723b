"""The shipped fault suite covers every fault kind, each with the reaction a safe
controller owes asserted (docs/scenarios.md, "The fault suite")."""

from __future__ import annotations

from pathlib import Path

from rig.faults.kinds import REGISTRY
from rig.plan.plan import RunPlan, load_plans

REPO = Path(__file__).resolve().parents[2]
SUITE = sorted((REPO / "scenarios" / "faults").glob("*.yaml"))
# what a fault scenario may assert as the controller's answer to its fault
ANSWERS = {
    "safe_state",
    "sensor_fault",
    "recovery",
    "no_false_slip_alarm",
    "trigger_error",
    "all_presented",
    "slip_detected",
}

# the answers limited by a time or a distance: each says why its limit is what it is
MARGINS = {"safe_state", "sensor_fault", "recovery", "trigger_error", "slip_detected"}


def _plans() -> list[RunPlan]:
    return [plan for path in SUITE for plan in load_plans(path)]


def test_every_fault_kind_has_a_scenario_in_the_fault_suite() -> None:
    used = {fault.kind for plan in _plans() for fault in plan.faults}
    assert set(REGISTRY) - used == set()


def test_every_fault_scenario_asserts_the_controllers_answer() -> None:
    for plan in _plans():
        assert plan.faults or plan.walks, f"{plan.name} does nothing to the line"
        kinds = {e.kind for e in plan.scenario.expect}
        assert kinds & ANSWERS, f"{plan.name} asserts nothing of the controller's answer"
        for e in plan.scenario.expect:
            if e.kind in MARGINS:
                assert e.why, f"{plan.name}: {e.kind} states no reason for its limit"
