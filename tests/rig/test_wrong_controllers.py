"""Controllers that are nearly right (tests/rig/mutant_controller.py: the production
controller with one deliberate fault) fail the expectation that fault breaks, end to end:
a real closed-loop run of a shipped scenario in virtual time, judged as CI judges it.
The production controller passes the same scenarios (`pytest scenarios`), so each
failure here is the mutant's fault, not the scenario's.

Four of these passed before December 2026. A controller that lit the safe-state lamp
and left the line running (or stopped C1 only), and one that released its safe state
after 0.3 s while the fault still acted, passed `drive_trip.yaml` and
`heartbeat_loss.yaml`, whose only expectation is the safe state, and `drift`, `offset`
and `stuck_signal`: the safe state is now the line held stopped on the bus while the
lamp shows it and until its cause is gone. One that recovered with C1 only, C2 left
standing, passed every recovery: the line's restart is now both conveyors moving
(rig.evaluate.facts.standing_owed, conveyor_stop_instants)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from rig.evaluate.evaluate import evaluate
from rig.plan.plan import load_plan
from rig.plan.scenario import TimeMode
from rig.run.runner import run_plan_blocking
from tests.rig.mutant_controller import MUTANTS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

# mutant, scenario file, the expectation it must fail
CASES = [
    ("lamp_only", "faults/drive_trip.yaml", "safe_state"),
    ("stops_c1_only", "faults/heartbeat_loss.yaml", "safe_state"),
    ("never_restarts", "faults/wire_break_lah1.yaml", "recovery"),
    ("restarts_c1_only", "faults/wire_break_lah1.yaml", "recovery"),
    ("late_trigger", "paper/example3_singulation.yaml", "trigger_error"),
    ("double_trigger", "paper/example3_singulation.yaml", "trigger_error"),
    ("constant_c1", "paper/example3_singulation.yaml", "cycle_time"),
    ("constant_c2", "singulation/c2_pitch_tc1_0.yaml", "c2_pitch"),
    ("slow_slip_alarm", "paper/example1_slip_profile.yaml", "slip_detected"),
    ("early_release", "faults/heartbeat_loss.yaml", "safe_state"),
    ("early_release", "faults/drive_trip.yaml", "safe_state"),
    ("blinking_sensor_fault", "faults/offset.yaml", "sensor_fault"),
    ("blinking_slip_alarm", "paper/example1_slip_profile.yaml", "slip_detected"),
]


def test_every_mutant_has_a_case() -> None:
    assert sorted(MUTANTS) == sorted({mutant for mutant, _, _ in CASES})


@pytest.mark.parametrize(
    ("mutant", "scenario", "kind"), CASES, ids=[f"{c[0]}-{Path(c[1]).stem}" for c in CASES]
)
def test_a_nearly_right_controller_fails_what_it_breaks(
    mutant: str, scenario: str, kind: str, tmp_path: Path
) -> None:
    plan = load_plan(SCENARIOS / scenario).with_time(TimeMode.VIRTUAL)
    assert any(e.kind == kind for e in plan.scenario.expect), f"{scenario} does not expect {kind}"

    def command(config_path: Path) -> list[str]:
        module = "tests.rig.mutant_controller"
        return [sys.executable, "-m", module, mutant, "--config", str(config_path)]

    out = tmp_path / plan.name
    run_plan_blocking(plan, out=out, progress=False, command=command)
    evaluation = evaluate(out)
    by_kind = {j.kind: j for j in evaluation.judgements}
    # the run itself went through: the failure is the controller's, not a crash
    assert by_kind["run_complete"].passed, by_kind["run_complete"]
    assert not by_kind[kind].passed, f"{mutant} passed {kind} in {scenario}: {by_kind[kind]}"
    assert not evaluation.passed
