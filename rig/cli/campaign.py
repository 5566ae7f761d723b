"""`hilrig campaign FILE --out DIR`: a campaign of runs on a Dask cluster
(docs/campaigns.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from common.errors import RigError
from rig.campaign.cluster import ClusterChoice, default_workers, worker_name
from rig.campaign.expand import CompiledCampaign, compile_campaign
from rig.campaign.results import MARKER_FILE, Marker, RunTask, read_manifest
from rig.campaign.runner import judge_folder, run_campaign, summary
from rig.cli.execute import execute
from rig.evaluate.evaluate import evaluate, write_metrics
from rig.plan.plan import PLAN_FILE, RunPlan
from rig.plan.scenario import TimeMode
from rig.plant.simulate import ensure_fmu
from rig.report.pages import write_run_report

DESCRIPTION = """\
Run a campaign: the runs a campaign file plans (its base scenarios x fault cases x
sweep x random samples), on a local Dask cluster of this machine (every listener on
127.0.0.1; one worker per core in real time, two per core in virtual time) or on an
existing one (--scheduler). Every run is an ordinary run folder, OUT/<run id>/; the
campaign adds OUT/campaign.parquet (a row per run), OUT/junit.xml (a case per run) and
OUT/report.html. Every run is compiled before the first starts.

exit codes: 0 the campaign's expectations passed, 1 one failed (or a run is missing),
2 usage or a file that does not validate (nothing ran), 3 the rig itself broke,
130 interrupted (what finished is kept and judged; --resume goes on)."""

LOOPBACK_NAMES = ("127.0.0.1", "localhost")
DEFAULT_DASHBOARD = "127.0.0.1:8787"


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "campaign",
        help="run a campaign (sweeps, random samples, fault cases) on a Dask cluster",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("file", type=Path, metavar="FILE", help="campaign YAML (docs/campaigns.md)")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="OUT",
        help="folder for the campaign's files (default out/campaigns/<campaign name>)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="an existing Dask scheduler to send the runs to (its workers need the project "
        "installed and OUT at the same path); default: a local cluster",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local cluster: N worker processes, one run each at a time (default: one per "
        "core in real time, two per core when every run is in virtual time)",
    )
    parser.add_argument(
        "--dashboard",
        nargs="?",
        const=DEFAULT_DASHBOARD,
        default=None,
        metavar="127.0.0.1:PORT",
        help=f"local cluster: serve Dask's dashboard (on {DEFAULT_DASHBOARD} unless given; "
        "loopback only); default: off",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on with the campaign in OUT: runs already finished there are skipped",
    )
    parser.add_argument(
        "--time",
        type=TimeMode,
        choices=list(TimeMode),
        default=None,
        help="who keeps time in every run (default: the campaign's `time`, else each scenario's)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        metavar="N",
        help="the seed of the random axes instead of the file's random.seed",
    )
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="N random samples instead of the file's random.samples",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="compile and list the runs; run nothing"
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress display (in place on a terminal, a line every 2 s otherwise)",
    )
    parser.set_defaults(func=run_campaign_command)


def _dashboard(value: str | None) -> str | None:
    if value is None:
        return None
    host, _, port = value.rpartition(":")
    if host not in LOOPBACK_NAMES or not port.isdigit():
        raise RigError(
            f"--dashboard {value}: give 127.0.0.1:PORT (the dashboard stays on loopback)"
        )
    return f"127.0.0.1:{port}"


def choose_cluster(args: argparse.Namespace, campaign: CompiledCampaign) -> ClusterChoice:
    if args.scheduler is not None:
        if args.workers is not None or args.dashboard is not None:
            raise RigError("--workers and --dashboard are for the local cluster, not --scheduler")
        return ClusterChoice(scheduler=args.scheduler)
    if args.workers is not None and args.workers < 1:
        raise RigError(f"--workers {args.workers}: at least 1")
    workers = args.workers or default_workers([r.plan.time for r in campaign.runs])
    return ClusterChoice(workers=workers, dashboard=_dashboard(args.dashboard))


def list_runs(campaign: CompiledCampaign) -> int:
    for run in campaign.runs:
        params = ", ".join(f"{k}={_short(v)}" for k, v in run.params.items())
        plan = run.plan
        print(f"{run.run_id}: {plan.time.value} time, seed {plan.scenario.seed}, {params}")
    print(f"{len(campaign.runs)} run(s) compiled; nothing run (--dry-run)")
    return 0


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return json.dumps(value) if isinstance(value, dict | list) else str(value)


def run_campaign_command(args: argparse.Namespace) -> int:
    campaign = compile_campaign(args.file, time=args.time, seed=args.seed, samples=args.samples)
    if args.dry_run:
        return list_runs(campaign)
    choice = choose_cluster(args, campaign)
    out: Path = args.out or Path("out") / "campaigns" / campaign.name
    ensure_fmu()  # built once here, not by every worker at once
    print(
        f"campaign {campaign.name}: {len(campaign.runs)} runs on {choice.describe()} -> {out}",
        file=sys.stderr,
    )
    outcome = run_campaign(
        campaign,
        out=out,
        choice=choice,
        fn=run_task,
        resume=args.resume,
        progress=not args.no_progress,
    )
    print(summary(outcome))
    print(f"report: {out / 'report.html'}; table: {out / 'campaign.parquet'}")
    if outcome.interrupted:
        print("interrupted: the finished runs are kept; --resume runs the rest", file=sys.stderr)
        return 130
    return 0 if outcome.passed else 1


def run_task(task: RunTask) -> dict[str, Any]:
    """One run of a campaign, on a worker: the ordinary run path (run, evaluate, report,
    as ``hilrig run``), then the run's marker, written last (rig.campaign.results)."""
    folder = Path(task.folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / MARKER_FILE).unlink(missing_ok=True)
    # the plan is compiled here again from plan.json, as `hilrig report` compiles it
    (folder / PLAN_FILE).write_text(json.dumps(dict(task.plan), indent=2), encoding="utf-8")
    plan = RunPlan.read(folder)
    started = time.monotonic()
    outcome = execute(plan, out=folder, progress=False)
    marker = Marker(
        run_id=task.run_id,
        digest=task.digest,
        params=dict(task.params),
        passed=outcome.passed,
        error=outcome.error,
        wall_s=time.monotonic() - started,
        worker=worker_name(),
    )
    marker.write(folder)
    return dataclasses.asdict(marker)


def is_campaign_folder(folder: Path) -> bool:
    return read_manifest(folder) is not None


def rebuild_campaign(folder: Path) -> int:
    """`hilrig report OUT` on a campaign's folder: every finished run re-judged from its
    recorded files, then the campaign's files rebuilt (its file compiled again with the
    options campaign.json kept; a campaign that plans other runs now is refused)."""
    manifest = read_manifest(folder)
    assert manifest is not None
    options = manifest.get("options") or {}
    time_option = options.get("time")
    campaign = compile_campaign(
        Path(manifest["file"]),
        time=None if time_option is None else TimeMode(time_option),
        seed=options.get("seed"),
        samples=options.get("samples"),
    )
    outcome = judge_folder(campaign, out=folder, rejudge=_rejudge)
    print(summary(outcome))
    print(folder / "report.html")
    return 0 if outcome.passed else 1


def _rejudge(run_folder: Path) -> None:
    evaluation = evaluate(run_folder)
    write_metrics(run_folder, evaluation)
    write_run_report(run_folder, evaluation)
