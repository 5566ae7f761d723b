"""The campaign's verdicts cannot pass by accident: runs that did the wrong thing (one
missing, one that failed to run, one that did not measure what was asked, one with a
misspelt measurement, one outside the limit) each fail the campaign. The metrics
documents are written here by hand, with values chosen against the limits, not taken
from the code under test."""

from __future__ import annotations

from typing import Any

import pytest

from rig.campaign.aggregate import RunOutcome, judge_campaign
from rig.campaign.spec import EveryRun, PassRate

RIG = frozenset({"rig_real_time", "run_complete"})
JUDGED = RIG | {"trigger_error", "slip_detected", "no_false_slip_alarm"}

P95 = EveryRun(kind="every_run", measurement="trigger_error.abs_error_p95", max=0.005)
SLIP = PassRate(kind="pass_rate", expectation="slip_detected", min_fraction=0.99)
NO_FALSE = EveryRun(kind="every_run", measurement="no_false_slip_alarm.false_alarms", max=0)
ALL = (P95, SLIP, NO_FALSE)


def metrics(
    *, p95_m: float | None = 0.002, slip: bool = True, false_alarms: float = 0.0
) -> dict[str, Any]:
    """A metrics.json of a run that passed (by default) as evaluate.py writes it."""

    def judged(kind: str, *measurements: dict[str, Any]) -> dict[str, Any]:
        return {
            "kind": kind,
            "passed": all(m["passed"] for m in measurements),
            "measurements": list(measurements),
        }

    def meas(name: str, value: float | None, *, passed: bool, unit: str = "1") -> dict[str, Any]:
        return {"name": name, "unit": unit, "value": value, "limits": {}, "passed": passed}

    expectations = [
        judged("rig_real_time", meas("plant_lag_p99", 0.0, passed=True, unit="s")),
        judged("run_complete", meas("complete", 1.0, passed=True)),
        judged(
            "trigger_error",
            meas("triggers", 5.0, passed=True),
            meas("abs_error_p95", p95_m, passed=p95_m is not None and p95_m <= 0.005, unit="m"),
        ),
        judged("slip_detected", meas("missed", 0.0 if slip else 1.0, passed=slip)),
        judged("no_false_slip_alarm", meas("false_alarms", false_alarms, passed=false_alarms == 0)),
    ]
    return {
        "schema_version": 2,
        "passed": all(e["passed"] for e in expectations),
        "complete": True,
        "expectations": expectations,
    }


def runs(n: int = 4, **overrides: RunOutcome) -> list[RunOutcome]:
    out = [RunOutcome(run_id=f"r{i}", judged=JUDGED, metrics=metrics()) for i in range(n)]
    for key, outcome in overrides.items():
        out[int(key[1:])] = outcome
    return out


def verdicts(outcomes: list[RunOutcome]) -> dict[str, bool]:
    return {j.kind: j.passed for j in judge_campaign(ALL, outcomes)}


def test_runs_that_did_what_was_asked_pass() -> None:
    judgements = judge_campaign(ALL, runs())
    assert [j.kind for j in judgements] == [
        "campaign_complete",
        "every_run trigger_error.abs_error_p95",
        "pass_rate slip_detected",
        "every_run no_false_slip_alarm.false_alarms",
    ]
    assert all(j.passed for j in judgements)
    worst = judgements[1].measurements[2]
    assert (worst.name, worst.value, worst.unit) == ("worst", 0.002, "m")


def test_a_missing_run_fails_the_campaign() -> None:
    missing = RunOutcome(run_id="r2", judged=JUDGED, metrics=None, error="not run")
    result = verdicts(runs(r2=missing))
    assert result == {
        "campaign_complete": False,
        "every_run trigger_error.abs_error_p95": False,
        "pass_rate slip_detected": False,  # 3 of 4 < 99 %
        "every_run no_false_slip_alarm.false_alarms": False,
    }


def test_a_run_that_failed_to_run_counts_as_not_passed_even_with_a_lenient_rate() -> None:
    failed = RunOutcome(run_id="r0", judged=JUDGED, metrics=None, error="KilledWorker")
    lenient = PassRate(kind="pass_rate", expectation="slip_detected", min_fraction=0.7)
    judgements = judge_campaign((lenient,), runs(4, r0=failed))
    rate = judgements[1].measurements[2]
    assert rate.value == pytest.approx(0.75)  # 3 of the 4 planned runs, the failed one in
    assert judgements[1].passed  # 0.75 >= 0.7 ...
    assert not judgements[0].passed  # ... but a run was not judged: the campaign fails
    assert "r0" in judgements[0].note


@pytest.mark.parametrize(
    "wrong",
    [
        pytest.param(metrics(p95_m=None), id="not-measured"),
        pytest.param(metrics(p95_m=0.0051), id="outside"),
        pytest.param(
            {
                **metrics(),
                "expectations": [
                    e for e in metrics()["expectations"] if e["kind"] != "trigger_error"
                ],
            },
            id="no-such-expectation-in-metrics",
        ),
        pytest.param({**metrics(), "expectations": []}, id="empty"),
        pytest.param({"schema_version": 2}, id="no-expectations-key"),
    ],
)
def test_one_run_without_a_good_value_fails_every_run(wrong: dict[str, Any]) -> None:
    result = verdicts(runs(r1=RunOutcome(run_id="r1", judged=JUDGED, metrics=wrong)))
    assert result["every_run trigger_error.abs_error_p95"] is False


def test_a_misspelt_measurement_passes_no_run() -> None:
    typo = EveryRun(kind="every_run", measurement="trigger_error.abs_error_p59", max=0.005)
    judgement = judge_campaign((typo,), runs())[1]
    assert not judgement.passed
    assert judgement.measurements[2].value is None
    assert "not measured" in judgement.note


def test_a_false_alarm_in_one_run_fails_no_false_alarm_in_any() -> None:
    one = RunOutcome(run_id="r3", judged=JUDGED, metrics=metrics(false_alarms=1.0))
    assert verdicts(runs(r3=one))["every_run no_false_slip_alarm.false_alarms"] is False


def test_slip_rate_below_its_fraction_fails() -> None:
    # 99 of 100 detected passes 99 %; 98 of 100 does not
    many = runs(100)
    many[0] = RunOutcome(run_id="r0", judged=JUDGED, metrics=metrics(slip=False))
    assert verdicts(many)["pass_rate slip_detected"] is True
    many[1] = RunOutcome(run_id="r1", judged=JUDGED, metrics=metrics(slip=False))
    assert verdicts(many)["pass_rate slip_detected"] is False


def test_a_run_whose_plan_asked_for_it_but_whose_metrics_lack_it_is_not_passed() -> None:
    lacking = {
        **metrics(),
        "expectations": [e for e in metrics()["expectations"] if e["kind"] != "slip_detected"],
    }
    result = verdicts(runs(r0=RunOutcome(run_id="r0", judged=JUDGED, metrics=lacking)))
    assert result["pass_rate slip_detected"] is False


def test_runs_that_do_not_ask_for_an_expectation_are_not_counted_for_it() -> None:
    # a fault campaign's runs without a slip expectation neither pass nor fail the slip rate
    other = RunOutcome(run_id="r9", judged=RIG, metrics={"passed": True, "complete": True})
    judgement = judge_campaign((SLIP,), [*runs(2), other])[1]
    assert judgement.measurements[0].value == 2.0
    assert judgement.passed


def test_no_runs_and_no_asking_runs_fail() -> None:
    assert not any(j.passed for j in judge_campaign(ALL, []))
    judgement = judge_campaign((SLIP,), [RunOutcome(run_id="r", judged=RIG, metrics={})])[1]
    assert not judgement.passed  # asked of no run: nothing shows it


def test_without_expectations_every_run_must_pass_and_be_complete() -> None:
    assert all(j.passed for j in judge_campaign((), runs(3)))
    cut = {**metrics(), "complete": False}
    judgements = judge_campaign((), runs(3, r1=RunOutcome(run_id="r1", judged=JUDGED, metrics=cut)))
    assert [j.kind for j in judgements] == ["campaign_complete", "pass_rate run"]
    assert not judgements[1].passed


def test_a_minimum_limit_is_judged_from_below() -> None:
    at_least = EveryRun(kind="every_run", measurement="trigger_error.triggers", min=6)
    judgement = judge_campaign((at_least,), runs(2))[1]
    assert not judgement.passed  # 5 triggers < 6
    assert judgement.measurements[2].value == 5.0
