"""`hilrig run`, `hilrig fat` and `hilrig report`: closed-loop scenarios and their reports."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from common.errors import RigError
from rig.cli.execute import execute, format_table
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


def register(subparsers: Any) -> None:
    run = subparsers.add_parser("run", help="run one scenario closed loop")
    run.add_argument("scenario", type=Path, help="scenario YAML (docs/scenarios.md)")
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for the run's files (default out/runs/<scenario name>)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_time(run)
    run.set_defaults(func=run_one)
    fat = subparsers.add_parser("fat", help="run every scenario of a suite (folder)")
    fat.add_argument("suite", type=Path)
    fat.add_argument("--out", type=Path, required=True)
    fat.add_argument("--no-progress", action="store_true")
    _add_time(fat)
    fat.set_defaults(func=run_suite)
    report = subparsers.add_parser("report", help="rebuild report.html from recorded files")
    report.add_argument("folder", type=Path, help="a run folder or a suite folder")
    report.set_defaults(func=rebuild_report)


def run_one(args: argparse.Namespace) -> int:
    plans = [p.with_time(args.time) for p in load_plans(args.scenario)]
    failed = 0
    for plan in plans:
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
        outcome = execute(plan, out=out, progress=not args.no_progress)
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
    plans = [p.with_time(args.time) for p in compile_suite(args.suite)]
    args.out.mkdir(parents=True, exist_ok=True)
    summaries: list[RunSummary] = []
    for i, plan in enumerate(plans, start=1):
        print(f"[{i}/{len(plans)}] {plan.name}", file=sys.stderr)
        outcome = execute(plan, out=args.out / plan.name, progress=not args.no_progress)
        print(format_table(outcome))
        summaries.append(outcome.summary())
    write_junit(args.out / "junit.xml", summaries, suite=args.suite.name)
    report = write_suite_report(args.out, summaries)
    passed = sum(1 for s in summaries if s.passed)
    print(f"{passed} of {len(summaries)} scenarios passed; report: {report}")
    return 0 if passed == len(summaries) else 1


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
