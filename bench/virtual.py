"""Virtual-time speed: every shipped scenario in virtual time, its plant seconds, wall
seconds and real-time factor, and the whole suite's wall time.

    python bench/virtual.py [--suite scenarios] [--out out/bench/virtual] [--only NAME ...]

Goals (issue 10): Example 3's 11 s in at most 1.1 s of wall time (>= 10x; 20x the goal);
the whole shipped suite in virtual time in under 30 s. The wall time of a run here is
its run phase (``run.json`` ``wall_s``: plant time 0 to the end), beside the CPU seconds
the rig's process and the controller's spent in it (``cpu_s``: on a shared machine wall
time moves with the load, CPU time much less) and the time master's grants and virtual
instants; the suite total is the whole of every run (set-up, the controller's start,
evaluation and report included). Bounded: one run per scenario.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.cli.execute import execute
from rig.cli.run import compile_suite
from rig.plan.scenario import TimeMode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=Path, default=Path("scenarios"))
    parser.add_argument("--out", type=Path, default=Path("out/bench/virtual"))
    parser.add_argument("--only", nargs="*", default=None, help="scenario names to run")
    parser.add_argument(
        "--max-s",
        type=float,
        default=600.0,
        help="leave out scenarios longer than this many plant seconds (default 600: the "
        "hour's soak, as `pytest scenarios` does)",
    )
    args = parser.parse_args()
    plans = [p.with_time(TimeMode.VIRTUAL) for p in compile_suite(args.suite)]
    if args.only:
        plans = [p for p in plans if p.name in set(args.only)]
    plans = [p for p in plans if p.scenario.duration_s <= args.max_s]
    print(
        f"{'scenario':28s} {'plant s':>7s} {'wall s':>6s} {'factor':>7s} {'rig cpu':>7s} "
        f"{'ctl cpu':>7s} {'grants':>6s} {'instants':>8s} {'whole s':>7s}  verdict"
    )
    nan = float("nan")
    started = time.monotonic()
    failed = []
    for plan in plans:
        outcome = execute(plan, out=args.out / plan.name, progress=False)
        info = json.loads((outcome.out / "run.json").read_text())
        factor = info.get("real_time_factor")
        verdict = "PASS" if outcome.passed else f"FAIL {outcome.error or ''}".strip()
        if not outcome.passed:
            failed.append(plan.name)
        cpu = info.get("cpu_s") or {}
        vt = info.get("virtual_time") or {}
        print(
            f"{plan.name:28s} {plan.scenario.duration_s:7.1f} "
            f"{(info.get('wall_s') or nan):6.2f} {(factor or nan):6.1f}x "
            f"{cpu.get('rig', nan):7.2f} {cpu.get('controller', nan):7.2f} "
            f"{vt.get('grants', 0):6d} {vt.get('instants', 0):8d} {outcome.wall_s:7.2f}  {verdict}",
            flush=True,
        )
    total_s = time.monotonic() - started
    print(
        f"suite: {len(plans)} scenarios in {total_s:.1f} s of wall time "
        f"({len(failed)} failed{': ' + ', '.join(failed) if failed else ''})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
