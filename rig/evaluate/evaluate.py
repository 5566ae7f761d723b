"""Evaluate a recorded run: its facts from the interface records and the plant truth,
then one judgement per expectation (and the rig's own requirements). Reads only the
run's files, so `hilrig report DIR` can redo it; never reads the controller's own log.

``metrics.json`` (:func:`write_metrics`) holds the judgements as numbers with units and
limits, the facts they were measured from, the run's provenance and plant-time origin,
and ``schema_version``; its reference is docs/scenarios.md ("metrics.json") and its
published JSON Schema ``docs/metrics.schema.json`` (:data:`SCHEMA_FILE`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.evaluate.facts import RunFacts, run_facts
from rig.evaluate.judges import judge, rig_judgements, set_up_failed
from rig.evaluate.loaded import RunData, load_run
from rig.evaluate.measurements import Judgement
from rig.evaluate.stream import is_stream_run, stream_run

METRICS_FILE = "metrics.json"
# 1: judgements as typed measurements (name, unit, value, limits, passed), facts apart.
# 2: the run's provenance (rig.records.provenance) and plant-time origin.
SCHEMA_VERSION = 2


@dataclass(kw_only=True)
class Evaluation:
    """A run judged. ``data``: the recorded files it was computed from (the report
    reuses them)."""

    scenario: str
    facts: RunFacts
    judgements: list[Judgement]
    data: RunData = field(repr=False, compare=False)

    @property
    def passed(self) -> bool:
        return all(j.passed for j in self.judgements)

    def with_error(self, error: str) -> Evaluation:
        """The same evaluation of a run that could not be set up or was cut short by the
        rig itself: it fails, whatever else it measured."""
        return Evaluation(
            scenario=self.scenario,
            facts=self.facts,
            judgements=[set_up_failed(error), *self.judgements],
            data=self.data,
        )

    def to_json(self) -> dict[str, Any]:
        info = self.data.info
        origin = (
            None
            if info.origin_clock_s is None
            else {"clock_s": info.origin_clock_s, "epoch_s": info.origin_epoch_s}
        )
        return {
            "schema_version": SCHEMA_VERSION,
            "scenario": self.scenario,
            "passed": self.passed,
            "complete": self.facts.complete,
            "time": info.time,
            # the run's own (run.json), also when `hilrig report` judges it again later
            "provenance": info.provenance or None,
            "plant_time_origin": origin,
            "expectations": [j.to_json() for j in self.judgements],
            "facts": self.facts.to_json(),
        }


def evaluate_data(data: RunData) -> Evaluation:
    facts = run_facts(data)
    judgements = rig_judgements(facts) + [judge(e, facts) for e in data.plan.scenario.expect]
    return Evaluation(scenario=data.plan.name, facts=facts, judgements=judgements, data=data)


def evaluate(out: Path) -> Evaluation:
    """Judge the run in ``out``. Raises RunNotStartedError (a FileNotFoundError) for a
    run that never reached plant time 0. A stream run is read in chunks, in bounded
    memory (rig.evaluate.stream)."""
    if is_stream_run(out):
        data, facts = stream_run(out)
        judgements = rig_judgements(facts) + [judge(e, facts) for e in data.plan.scenario.expect]
        return Evaluation(scenario=data.plan.name, facts=facts, judgements=judgements, data=data)
    return evaluate_data(load_run(out))


def write_metrics(out: Path, evaluation: Evaluation) -> Path:
    path = Path(out) / METRICS_FILE
    partial = path.with_suffix(".json.partial")
    partial.write_text(json.dumps(evaluation.to_json(), indent=2), encoding="utf-8")
    partial.replace(path)
    return path
