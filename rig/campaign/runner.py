"""A compiled campaign run on a Dask cluster: the runs not yet finished submitted, their
progress shown, and what they left collected, judged and written (campaign.parquet,
junit.xml, report.html), also after Ctrl-C."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import RigError
from rig.campaign.aggregate import judge_campaign
from rig.campaign.cluster import ClusterChoice, connect, submit, wait_for_workers
from rig.campaign.expand import CompiledCampaign
from rig.campaign.progress import CampaignProgress
from rig.campaign.report import write_campaign_junit, write_campaign_report
from rig.campaign.results import (
    FAILED,
    FINISHED,
    RunResult,
    RunTask,
    collect,
    finished,
    read_manifest,
    task_of,
    write_manifest,
    write_parquet,
)
from rig.evaluate.measurements import Judgement

POLL_S = 0.5
WORKERS_TIMEOUT_S = 120.0


@dataclass(frozen=True, kw_only=True)
class CampaignOutcome:
    results: list[RunResult]
    judgements: list[Judgement]
    interrupted: bool
    ran: int  # runs started this time
    skipped: int  # finished before (--resume)
    out: Path

    @property
    def passed(self) -> bool:
        return not self.interrupted and all(j.passed for j in self.judgements)


def check_folder(campaign: CompiledCampaign, *, out: Path, resume: bool) -> None:
    """A folder that holds a campaign is gone on with only by ``--resume``, and only when
    it holds this campaign (the same runs with the same plans). Raises RigError."""
    manifest = read_manifest(out)
    if manifest is None:
        return
    if not resume:
        raise RigError(
            f"{out} holds a campaign already ({manifest.get('campaign')}): --resume goes on "
            "with it, or choose another --out"
        )
    recorded = {r.get("run_id"): r.get("digest") for r in manifest.get("runs") or []}
    planned = {r.run_id: r.digest for r in campaign.runs}
    if recorded != planned:
        differ = sorted(k for k in {*recorded, *planned} if recorded.get(k) != planned.get(k))
        raise RigError(
            f"{out} holds another campaign than {campaign.path} plans now (runs that differ: "
            f"{', '.join(str(d) for d in differ[:5])}{' ...' if len(differ) > 5 else ''}); "
            "choose another --out"
        )


def run_campaign(
    campaign: CompiledCampaign,
    *,
    out: Path,
    choice: ClusterChoice,
    fn: Callable[[RunTask], Any],
    resume: bool = False,
    progress: bool = True,
) -> CampaignOutcome:
    """Run every run of ``campaign`` not finished in ``out`` on the chosen cluster
    (``fn`` is what a worker runs for one task), then judge and write the campaign's
    files. Ctrl-C (KeyboardInterrupt) cancels what is still running and the campaign
    is judged on what finished."""
    out.mkdir(parents=True, exist_ok=True)
    check_folder(campaign, out=out, resume=resume)
    write_manifest(campaign, out=out)
    todo = [r for r in campaign.runs if finished(r, out=out) is None]
    skipped = len(campaign.runs) - len(todo)
    errors: dict[str, str] = {}
    interrupted = False
    if todo:
        show = CampaignProgress(total=len(todo), enabled=progress)
        try:
            with connect(choice) as client:
                if choice.scheduler is None:
                    wait_for_workers(client, n=choice.workers, timeout_s=WORKERS_TIMEOUT_S)
                submitted = submit(
                    client, [task_of(r, out=out) for r in todo], fn=fn, name=campaign.name
                )
                show.started = time.monotonic()
                try:
                    while True:
                        states = submitted.states()
                        for run_id, state in states.items():
                            if state in ("error", "cancelled", "lost") and run_id not in errors:
                                errors[run_id] = submitted.error(run_id)
                        done = sum(1 for s in states.values() if s == "finished")
                        ended = done + len(errors)
                        show.show(
                            done=ended,
                            running=submitted.running,
                            failed=len(errors),
                            force=ended == len(todo),
                        )
                        if ended >= len(todo):
                            break
                        time.sleep(POLL_S)
                except KeyboardInterrupt:
                    interrupted = True
                    submitted.cancel()
        except KeyboardInterrupt:  # while the cluster started or closed
            interrupted = True
        finally:
            show.end()
    return _written(
        campaign, out=out, errors=errors, interrupted=interrupted, ran=len(todo), skipped=skipped
    )


def _written(
    campaign: CompiledCampaign,
    *,
    out: Path,
    errors: dict[str, str],
    interrupted: bool,
    ran: int,
    skipped: int,
) -> CampaignOutcome:
    """What the run folders hold, collected, judged and written."""
    results = collect(campaign, out=out, errors=errors)
    judgements = judge_campaign(campaign.campaign.expect, [r.outcome() for r in results])
    write_parquet(campaign, results, out=out)
    write_campaign_junit(campaign, results, out=out)
    write_campaign_report(campaign, results, judgements, out=out, interrupted=interrupted)
    return CampaignOutcome(
        results=results,
        judgements=judgements,
        interrupted=interrupted,
        ran=ran,
        skipped=skipped,
        out=out,
    )


def judge_folder(
    campaign: CompiledCampaign, *, out: Path, rejudge: Callable[[Path], None]
) -> CampaignOutcome:
    """The campaign in ``out`` judged again without running anything: ``rejudge`` is
    called on every finished run's folder first (``hilrig report`` re-evaluates it).
    Raises RigError when ``out`` holds another campaign."""
    check_folder(campaign, out=out, resume=True)
    done = [r for r in campaign.runs if finished(r, out=out) is not None]
    for run in done:
        rejudge(out / run.run_id)
    return _written(campaign, out=out, errors={}, interrupted=False, ran=0, skipped=len(done))


def summary(outcome: CampaignOutcome) -> str:
    """The console's summary of a campaign."""
    from rig.report import text

    results = outcome.results
    finished_n = sum(1 for r in results if r.status == FINISHED)
    failed_n = sum(1 for r in results if r.status == FAILED)
    passed_n = sum(
        1 for r in results if r.metrics and r.metrics.get("passed") is True and r.status == FINISHED
    )
    verdict = "INTERRUPTED" if outcome.interrupted else "PASS" if outcome.passed else "FAIL"
    lines = [
        f"campaign: {verdict}  {len(results)} runs: {finished_n} finished "
        f"({passed_n} passed), {failed_n} failed to run, {len(results) - finished_n - failed_n} "
        f"not run; {outcome.ran} run now, {outcome.skipped} finished before"
    ]
    width = max((len(text.requirement(j)) for j in outcome.judgements), default=10)
    lines += [text.line(j, width=width) for j in outcome.judgements]
    return "\n".join(lines)
