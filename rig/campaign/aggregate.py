"""The campaign's verdicts: expectations over all of its runs, judged from each run's
metrics.json as typed measurements (:mod:`rig.evaluate.measurements`).

A campaign can only pass on runs that did what was asked of them. The rules that make it
so, each held by a test that feeds runs which did the wrong thing:

- every planned run counts: one that is missing (never ran, or was interrupted), failed
  to run or has no readable metrics.json is not judged, and fails
  ``campaign_complete`` as well as every expectation it was asked for;
- a run that does not hold the measurement asked for (not measured, ``null``, or a
  misspelt name) is not within its limits;
- a pass rate is over the runs whose plan asks for that expectation, with the missing
  ones in the denominator as not passed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rig.campaign.spec import Aggregate, EveryRun, PassRate
from rig.evaluate.measurements import COUNT, Judgement, Measurement, count

CAMPAIGN_COMPLETE = "campaign_complete"


@dataclass(frozen=True, kw_only=True)
class RunOutcome:
    """What a campaign knows of one planned run: ``judged`` the expectation kinds its
    plan asks for (the rig's own included); ``metrics`` its metrics.json (None: none
    was read, the run is missing or failed to run); ``error`` why, when known."""

    run_id: str
    judged: frozenset[str]
    metrics: Mapping[str, Any] | None
    error: str | None = None


def judge_campaign(
    expectations: Sequence[Aggregate], outcomes: Sequence[RunOutcome]
) -> list[Judgement]:
    """The campaign's judgements: ``campaign_complete`` first, then one per
    expectation (none given: every run must pass)."""
    chosen: Sequence[Aggregate] = expectations or (
        PassRate(kind="pass_rate", expectation="run", min_fraction=1.0),
    )
    return [complete(outcomes)] + [judge(e, outcomes) for e in chosen]


def complete(outcomes: Sequence[RunOutcome]) -> Judgement:
    judged = sum(1 for o in outcomes if o.metrics is not None)
    missing = [o.run_id for o in outcomes if o.metrics is None]
    return Judgement(
        kind=CAMPAIGN_COMPLETE,
        measurements=(
            count("runs", len(outcomes), low=1),
            count("runs_judged", judged, low=len(outcomes)),
        ),
        note=_listed("not judged", missing),
    )


def judge(expectation: Aggregate, outcomes: Sequence[RunOutcome]) -> Judgement:
    if isinstance(expectation, EveryRun):
        return every_run(expectation, outcomes)
    return pass_rate(expectation, outcomes)


def _listed(what: str, ids: Sequence[str], *, show: int = 5) -> str:
    if not ids:
        return ""
    more = f" and {len(ids) - show} more" if len(ids) > show else ""
    return f"{what}: {', '.join(ids[:show])}{more}"


def measured_values(metrics: Mapping[str, Any], measurement: str) -> list[float | None]:
    """Every value of ``KIND.NAME`` in a metrics.json (one per expectation of that kind;
    None where it was not measured); empty when the run holds none."""
    kind, name = measurement.split(".", 1)
    values: list[float | None] = []
    for expectation in metrics.get("expectations") or []:
        if expectation.get("kind") != kind:
            continue
        for m in expectation.get("measurements") or []:
            if m.get("name") == name:
                value = m.get("value")
                ok = isinstance(value, int | float) and not isinstance(value, bool)
                values.append(float(value) if ok and math.isfinite(value) else None)
    return values


def _unit(outcomes: Sequence[RunOutcome], measurement: str) -> str:
    kind, name = measurement.split(".", 1)
    for o in outcomes:
        for expectation in (o.metrics or {}).get("expectations") or []:
            if expectation.get("kind") != kind:
                continue
            for m in expectation.get("measurements") or []:
                if m.get("name") == name and isinstance(m.get("unit"), str):
                    return str(m["unit"])
    return COUNT


def every_run(expectation: EveryRun, outcomes: Sequence[RunOutcome]) -> Judgement:
    """``measurement`` within [min, max] in every run that asks for its expectation.

    Measurements: ``runs`` (those asked, at least 1), ``runs_within`` (at least all of
    them) and ``worst`` (the value furthest past the limits over the runs that measured
    it, judged against them; None when no run measured it)."""
    asked = [o for o in outcomes if expectation.expectation in o.judged]
    within: list[str] = []
    outside: list[str] = []
    unmeasured: list[str] = []
    worst: float | None = None
    worst_margin = -math.inf
    for o in asked:
        values = measured_values(o.metrics, expectation.measurement) if o.metrics else []
        if not values or any(v is None for v in values):
            unmeasured.append(o.run_id)
            continue
        ok = True
        for v in values:
            assert v is not None
            margin = max(
                -math.inf if expectation.max is None else v - expectation.max,
                -math.inf if expectation.min is None else expectation.min - v,
            )
            if margin > worst_margin:
                worst_margin, worst = margin, v
            ok = ok and margin <= 0
        (within if ok else outside).append(o.run_id)
    unit = _unit(outcomes, expectation.measurement)
    notes = [_listed("outside", outside), _listed("not measured", unmeasured)]
    return Judgement(
        kind=f"every_run {expectation.measurement}",
        measurements=(
            count("runs", len(asked), low=1),
            count("runs_within", len(within), low=max(1, len(asked))),
            Measurement(
                name="worst", unit=unit, value=worst, low=expectation.min, high=expectation.max
            ),
        ),
        why=expectation.why,
        note="; ".join(n for n in notes if n),
    )


def passed_expectation(metrics: Mapping[str, Any], kind: str) -> bool:
    """Whether a run's metrics.json passed ``kind`` (``run``: the whole run, which must
    also be complete); False when it holds no judgement of that kind."""
    if kind == "run":
        return metrics.get("passed") is True and metrics.get("complete") is True
    found = [e for e in metrics.get("expectations") or [] if e.get("kind") == kind]
    return bool(found) and all(e.get("passed") is True for e in found)


def pass_rate(expectation: PassRate, outcomes: Sequence[RunOutcome]) -> Judgement:
    """The share of the runs asking for ``expectation`` that passed it, at least
    ``min_fraction``; a run with no metrics is not passed."""
    kind = expectation.expectation
    asked = [o for o in outcomes if kind == "run" or kind in o.judged]
    passed, failed = [], []
    for o in asked:
        if o.metrics is not None and passed_expectation(o.metrics, kind):
            passed.append(o)
        else:
            failed.append(o.run_id)
    rate = len(passed) / len(asked) if asked else None
    return Judgement(
        kind=f"pass_rate {kind}",
        measurements=(
            count("runs", len(asked), low=1),
            count("runs_passed", len(passed)),
            Measurement(name="pass_rate", unit=COUNT, value=rate, low=expectation.min_fraction),
        ),
        why=expectation.why,
        note=_listed("not passed", failed),
    )
