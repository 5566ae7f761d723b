"""Virtual time against real time: each paper scenario run ``--real-runs`` times in real
time and once in virtual time; every measured figure (slip latency, trigger error, DC-C
error, identified m_p and c, cycle times, ...) printed as the virtual value beside the
real runs' min, median and max, and whether it lies within their spread.

    python bench/agreement.py [--real-runs 10] [--out out/bench/agreement] [--only NAME ...]

Bounded: ``--real-runs`` (at most 20) real runs and one virtual run per scenario. Real
runs are made one at a time (each needs a core for the rig and one for the controller).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.cli.execute import execute
from rig.plan.plan import RunPlan, load_plans
from rig.plan.scenario import TimeMode

PAPER = Path("scenarios/paper")
MAX_REAL_RUNS = 20
SKIP = ("rig_real_time/", "real_time/", "run_complete/")  # host timing: not comparable


def figures(out: Path) -> dict[str, float]:
    """Every numeric measurement of a run, ``kind/name``; with several samples, also
    each sample as ``kind/name#i`` (latency per slip, error per trigger)."""
    metrics = json.loads((out / "metrics.json").read_text())
    found: dict[str, float] = {}
    for expectation in metrics["expectations"]:
        for m in expectation["measurements"]:
            key = f"{expectation['kind']}/{m['name']}"
            if key.startswith(SKIP) or m["value"] is None:
                continue
            found[key] = float(m["value"])
    return found


def compare(plan: RunPlan, *, runs: int, out: Path) -> list[tuple[str, float, list[float]]]:
    real = []
    for i in range(runs):
        outcome = execute(plan.with_time(TimeMode.REAL), out=out / f"real{i}", progress=False)
        print(f"  real run {i + 1}/{runs}: {'PASS' if outcome.passed else 'FAIL'}", flush=True)
        real.append(figures(outcome.out))
    virtual = execute(plan.with_time(TimeMode.VIRTUAL), out=out / "virtual", progress=False)
    print(f"  virtual run: {'PASS' if virtual.passed else 'FAIL'}", flush=True)
    v = figures(virtual.out)
    rows = []
    for key in sorted(v):
        samples = [r[key] for r in real if key in r]
        rows.append((key, v[key], samples))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real-runs", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("out/bench/agreement"))
    parser.add_argument("--only", nargs="*", default=None)
    args = parser.parse_args()
    runs = max(1, min(args.real_runs, MAX_REAL_RUNS))
    plans = [p for path in sorted(PAPER.glob("*.yaml")) for p in load_plans(path)]
    if args.only:
        plans = [p for p in plans if p.name in set(args.only)]
    outside = 0
    for plan in plans:
        print(f"{plan.name}:", flush=True)
        rows = compare(plan, runs=runs, out=args.out / plan.name)
        print(
            f"  {'figure':50s} {'virtual':>10s} {'real min':>10s} {'median':>10s} "
            f"{'max':>10s}  within"
        )
        for key, value, samples in rows:
            if not samples:
                print(f"  {key:50s} {value:10.4g} {'(not in the real runs)':>32s}")
                continue
            lo, hi = min(samples), max(samples)
            inside = lo <= value <= hi
            outside += not inside
            print(
                f"  {key:50s} {value:10.4g} {lo:10.4g} {statistics.median(samples):10.4g} "
                f"{hi:10.4g}  {'yes' if inside else 'NO'}"
            )
    print(f"{outside} figure(s) outside the real runs' spread")
    return 0


if __name__ == "__main__":
    sys.exit(main())
