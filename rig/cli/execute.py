"""One plan end to end: run it, evaluate it, write metrics.json and report.html."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from common.errors import RigError
from rig.evaluate.evaluate import Evaluation, evaluate, write_metrics
from rig.evaluate.loaded import RunNotStartedError
from rig.evaluate.measurements import Judgement
from rig.plan.plan import RunPlan
from rig.report import text
from rig.report.pages import RunSummary, write_run_report
from rig.run.interfaces import RIG_DEFAULT, Interfaces
from rig.run.runner import RunResult, run_plan_blocking


@dataclass(frozen=True, kw_only=True)
class Outcome:
    name: str
    out: Path
    evaluation: Evaluation | None
    run: RunResult | None
    error: str | None
    wall_s: float

    @property
    def passed(self) -> bool:
        return self.error is None and self.evaluation is not None and self.evaluation.passed

    @property
    def judgements(self) -> list[Judgement]:
        return self.evaluation.judgements if self.evaluation else []

    def summary(self) -> RunSummary:
        return RunSummary(
            name=self.name,
            folder=self.out,
            passed=self.passed,
            judgements=self.judgements,
            duration_s=self.wall_s,
            error=self.error,
            complete=self.evaluation is not None and self.evaluation.facts.complete,
        )


def execute(
    plan: RunPlan, *, out: Path, progress: bool = True, interfaces: Interfaces = RIG_DEFAULT
) -> Outcome:
    """Run, evaluate and report one plan. A RigError during the run ends in an Outcome
    with ``error`` set (its files still say what happened, and are judged as far as the
    run got)."""
    started = time.monotonic()
    result: RunResult | None = None
    error: str | None = None
    try:
        result = run_plan_blocking(plan, out=out, progress=progress, interfaces=interfaces)
    except RigError as exc:
        error = str(exc)
    except KeyboardInterrupt:
        # judged as far as it got, then the interrupt goes on (hilrig exits 130)
        _judge(out, error="interrupted")
        raise
    evaluation, error = _judge(out, error=error)
    return Outcome(
        name=plan.name,
        out=out,
        evaluation=evaluation,
        run=result,
        error=error,
        wall_s=time.monotonic() - started,
    )


def _judge(out: Path, *, error: str | None) -> tuple[Evaluation | None, str | None]:
    """Evaluate what the run recorded and write metrics.json and report.html; a run
    that never started has nothing to judge and its error says why."""
    evaluation: Evaluation | None = None
    try:
        evaluation = evaluate(out)
    except RunNotStartedError as exc:
        error = error or str(exc)
    if evaluation is not None:
        if error:
            evaluation = evaluation.with_error(error)
        write_metrics(out, evaluation)
        write_run_report(out, evaluation)
    return evaluation, error


def format_table(outcome: Outcome) -> str:
    return text.table(outcome.name, outcome.passed, outcome.judgements, error=outcome.error)
