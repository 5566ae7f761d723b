"""`hilrig run`, `hilrig fat` and `hilrig report`: closed-loop scenarios and their reports."""

from __future__ import annotations

import argparse
import concurrent.futures
import fnmatch
import multiprocessing
import sys
from pathlib import Path
from typing import Any

from common.errors import RigError
from rig.cli import campaign
from rig.cli.execute import execute, format_table
from rig.cli.interfaces import add_interface_options, checked
from rig.evaluate.evaluate import evaluate, write_metrics
from rig.evaluate.loaded import RunNotStartedError
from rig.plan.plan import RunPlan, load_plans
from rig.plan.scenario import TimeMode
from rig.plan.yaml_source import YamlValidationError
from rig.report.pages import RunSummary, write_junit, write_run_report, write_suite_report


def _add_time(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--time",
        type=TimeMode,
        choices=list(TimeMode),
        default=None,
        help="who keeps time: real (the wall clock) or virtual (the rig, deterministic, "
        "faster than real time; docs/virtual-time.md); default: each scenario's `time`",
    )


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """What `run` and `fat` share: time, seed, dry run, progress."""
    _add_time(parser)
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        metavar="N",
        help="the random seed of every run (faults' noise and loss draws) instead of each "
        "scenario's `seed`",
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="compile every run and list it (name, time, seed, duration); run nothing",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress display (it is in place on a terminal, a line every 2 s otherwise)",
    )


FAT_DESCRIPTION = """\
Run a suite: every scenario file (*.yaml, not _*.yaml) under SUITE, searched
recursively. Every file is compiled before the first run, so that the errors of all
of them show at once (exit 2). Each run's files go to OUT/<scenario name>/; the suite
adds OUT/junit.xml and a summary OUT/report.html. In virtual time, --jobs N runs N
at a time (a run's results do not depend on what runs beside it).

exit codes: 0 every run passed, 1 a run failed, 2 usage or a file that does not
validate (nothing ran), 3 the rig itself broke, 130 interrupted."""


def register(subparsers: Any) -> None:
    run = subparsers.add_parser(
        "run",
        help="run one scenario closed loop",
        description="Run one scenario file closed loop (each of its variants in turn).",
        epilog="exit codes: 0 passed, 1 failed, 2 usage or validation, 3 the rig broke, "
        "130 interrupted",
    )
    run.add_argument("scenario", type=Path, help="scenario YAML (docs/scenarios.md)")
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for the run's files (default out/runs/<scenario name>)",
    )
    run.add_argument(
        "-k",
        dest="pattern",
        metavar="PATTERN",
        default=None,
        help="only the variants whose name contains PATTERN (or matches it as a glob)",
    )
    _add_run_options(run)
    add_interface_options(run)
    run.set_defaults(func=run_one)
    fat = subparsers.add_parser(
        "fat",
        help="run every scenario of a suite (folder)",
        description=FAT_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fat.add_argument("suite", type=Path, metavar="SUITE", help="folder of scenario files")
    fat.add_argument(
        "--out", type=Path, required=True, metavar="OUT", help="folder for the suite's files"
    )
    fat.add_argument(
        "-k",
        dest="pattern",
        metavar="PATTERN",
        default=None,
        help="only the scenarios whose name contains PATTERN, or matches it as a glob "
        "(e.g. -k modbus, -k 'drive_*'); the others are compiled, not run",
    )
    fat.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="runs at a time, each in a process of its own (virtual time only: a "
        "real-time run needs the machine's cores to itself); default 1",
    )
    _add_run_options(fat)
    add_interface_options(fat)
    fat.set_defaults(func=run_suite)
    report = subparsers.add_parser("report", help="rebuild report.html from recorded files")
    report.add_argument(
        "folder", type=Path, help="a run folder, a suite folder or a campaign's folder"
    )
    report.set_defaults(func=rebuild_report)


def select(plans: list[RunPlan], pattern: str | None, *, source: Path) -> list[RunPlan]:
    """The plans whose name contains ``pattern`` or matches it as a shell glob (all
    when None). Raises RigError when none does, naming those there are."""
    if pattern is None:
        return plans
    chosen = [p for p in plans if pattern in p.name or fnmatch.fnmatchcase(p.name, pattern)]
    if not chosen:
        names = ", ".join(p.name for p in plans)
        raise RigError(f"{source}: no scenario matches -k {pattern!r} (there are: {names})")
    return chosen


def prepared(plans: list[RunPlan], args: argparse.Namespace) -> list[RunPlan]:
    """The command line's choices applied: -k, then --time and --seed."""
    source: Path = args.suite if hasattr(args, "suite") else args.scenario
    return [
        p.with_time(args.time).with_seed(args.seed)
        for p in select(plans, args.pattern, source=source)
    ]


def list_plans(plans: list[RunPlan]) -> int:
    """--dry-run: one line per run that would go."""
    for plan in plans:
        print(
            f"{plan.name}: {plan.time.value} time, seed {plan.scenario.seed}, "
            f"{plan.scenario.duration_s:g} s ({plan.scenario_path})"
        )
    print(f"{len(plans)} run(s) compiled; nothing run (--dry-run)")
    return 0


def run_one(args: argparse.Namespace) -> int:
    plans = prepared(load_plans(args.scenario), args)
    interfaces = checked(plans, args)
    if args.dry_run:
        return list_plans(plans)
    failed = 0
    for plan, where in zip(plans, interfaces, strict=True):
        # one run: --out is its folder; variants: one sub-folder each
        if args.out is None:
            out = Path("out") / "runs" / plan.name
        else:
            out = args.out if len(plans) == 1 else args.out / plan.name
        duration_s = plan.scenario.duration_s
        print(
            f"running {plan.name} ({duration_s:g} s, {plan.time.value} time) -> {out}",
            file=sys.stderr,
        )
        outcome = execute(plan, out=out, progress=not args.no_progress, interfaces=where)
        print(format_table(outcome))
        if (out / "report.html").is_file():
            print(f"report: {out / 'report.html'}")
        failed += not outcome.passed
    return 0 if failed == 0 else 1


def scenario_files(suite: Path) -> list[Path]:
    if not suite.is_dir():
        raise RigError(f"{suite}: not a folder of scenarios")
    files = sorted(p for p in suite.rglob("*.yaml") if not p.name.startswith("_"))
    if not files:
        raise RigError(f"{suite}: no scenario files (*.yaml)")
    return files


def run_suite(args: argparse.Namespace) -> int:
    plans = prepared(compile_suite(args.suite), args)
    interfaces = checked(plans, args)
    if args.dry_run:
        return list_plans(plans)
    jobs = int(getattr(args, "jobs", 1))
    if not 1 <= jobs <= MAX_JOBS:
        raise RigError(f"--jobs must be within 1..{MAX_JOBS}, got {jobs}")
    if jobs > 1:
        real = [p.name for p in plans if p.time is not TimeMode.VIRTUAL]
        if real:
            raise RigError(
                f"--jobs {jobs} runs only virtual-time plans (--time virtual): a real-time "
                f"run beside another measures its neighbour; real time here: {', '.join(real)}"
            )
    args.out.mkdir(parents=True, exist_ok=True)
    if jobs > 1:
        summaries = _run_parallel(plans, out=args.out, jobs=jobs)
    else:
        summaries = []
        for i, (plan, where) in enumerate(zip(plans, interfaces, strict=True), start=1):
            print(f"[{i}/{len(plans)}] {plan.name}", file=sys.stderr)
            outcome = execute(
                plan, out=args.out / plan.name, progress=not args.no_progress, interfaces=where
            )
            print(format_table(outcome))
            summaries.append(outcome.summary())
    write_junit(args.out / "junit.xml", summaries, suite=args.suite.name)
    report = write_suite_report(args.out, summaries)
    passed = sum(1 for s in summaries if s.passed)
    print(f"{passed} of {len(summaries)} scenarios passed; report: {report}")
    return 0 if passed == len(summaries) else 1


MAX_JOBS = 32


def _run_in_worker(plan: RunPlan, out: Path) -> tuple[str, RunSummary]:
    """One run in a pool's process: its table (printed by the parent) and summary."""
    outcome = execute(plan, out=out, progress=False)
    return format_table(outcome), outcome.summary()


def _run_parallel(plans: list[RunPlan], *, out: Path, jobs: int) -> list[RunSummary]:
    """``jobs`` runs at a time, each in a fresh process ("spawn": the rig's loop and
    threads are not forked); each table is printed as its run ends, the summaries come
    back in the suite's order. Ctrl-C reaches the workers too (one process group): each
    judges what its run recorded, and no run that has not started starts."""
    spawn = multiprocessing.get_context("spawn")
    done: dict[str, RunSummary] = {}
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=spawn) as pool:
        futures = {pool.submit(_run_in_worker, plan, out / plan.name): plan for plan in plans}
        try:
            for finished, future in enumerate(concurrent.futures.as_completed(futures), start=1):
                plan = futures[future]
                table, summary = future.result()
                print(f"[{finished}/{len(plans)}] {plan.name}", file=sys.stderr)
                print(table, flush=True)
                done[plan.name] = summary
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [done[plan.name] for plan in plans]


def compile_suite(suite: Path) -> list[RunPlan]:
    """Every plan of a suite, compiled before anything runs: the errors of every file at
    once. Raises YamlValidationError."""
    plans: list[RunPlan] = []
    problems: list[str] = []
    for path in scenario_files(suite):
        try:
            plans += load_plans(path)
        except YamlValidationError as exc:
            problems.append(str(exc))
    if problems:
        raise YamlValidationError("\n".join(problems))
    names = [p.name for p in plans]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise YamlValidationError(f"{suite}: scenario names repeat: {repeated}")
    return plans


def rebuild_report(args: argparse.Namespace) -> int:
    folder: Path = args.folder
    if campaign.is_campaign_folder(folder):
        return campaign.rebuild_campaign(folder)
    if (folder / "run.json").is_file():
        evaluation = evaluate(folder)
        write_metrics(folder, evaluation)
        print(write_run_report(folder, evaluation))
        return 0 if evaluation.passed else 1
    runs = sorted(p.parent for p in folder.glob("*/run.json"))
    if not runs:
        raise RigError(f"{folder}: neither a run folder (run.json) nor a suite of runs")
    summaries = []
    for run_dir in runs:
        try:
            evaluation = evaluate(run_dir)
        except RunNotStartedError as exc:
            summaries.append(
                RunSummary(
                    name=RunPlan.read(run_dir).name,
                    folder=run_dir,
                    passed=False,
                    judgements=[],
                    duration_s=0.0,
                    error=str(exc),
                )
            )
            continue
        write_metrics(run_dir, evaluation)
        write_run_report(run_dir, evaluation)
        summaries.append(
            RunSummary(
                name=evaluation.scenario,
                folder=run_dir,
                passed=evaluation.passed,
                judgements=evaluation.judgements,
                duration_s=evaluation.facts.duration_s,
                complete=evaluation.facts.complete,
            )
        )
    write_junit(folder / "junit.xml", summaries, suite=folder.name)
    print(write_suite_report(folder, summaries))
    return 0 if all(s.passed for s in summaries) else 1
