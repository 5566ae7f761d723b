"""Virtual time against real time: each paper scenario run ``--real-runs`` times in real
time and at ``--phases`` poll phases in virtual time; every measured figure (slip
latency, trigger error, DC-C error, identified m_p and c, cycle times, ...) printed as
the virtual runs' min, median and max beside the real runs' min, median and max.

    python bench/agreement.py [--real-runs 10] [--phases 10] [--out out/bench/agreement]
                              [--only NAME ...]

Why several phases: a real-time run meets the plant at a phase of the controller's 40 ms
polls that chance picks; a virtual run meets it at one phase, the same every time
(docs/virtual-time.md, "One phase per run"). One virtual run is one sample of what
the phase does, so the virtual side is swept over ``virtual_time.origin_delay_ticks``
(evenly over the 20 ticks of a poll period) and the two spreads are compared:
``within`` counts the virtual phases whose figure lies within the real runs' spread;
``overlap`` says whether the two spreads meet at all.

Bounded: ``--real-runs`` (at most 20) real runs and ``--phases`` (at most 20) virtual
runs per scenario. Real runs are made one at a time (each needs a core for the rig and
one for the controller), with nothing else of this bench beside them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.cli.execute import execute
from rig.plan.plan import RunPlan, load_plans
from rig.plan.scenario import TimeMode

PAPER = Path("scenarios/paper")
MAX_RUNS = 20
TICKS_PER_POLL = 20  # 40 ms poll period / 2 ms plant tick (docs/virtual-time.md)
SKIP = ("rig_real_time/", "real_time/", "run_complete/")  # host timing: not comparable


def figures(out: Path) -> dict[str, float]:
    """Every numeric measurement of a run, ``kind/name``."""
    metrics = json.loads((out / "metrics.json").read_text())
    found: dict[str, float] = {}
    for expectation in metrics["expectations"]:
        for m in expectation["measurements"]:
            key = f"{expectation['kind']}/{m['name']}"
            if key.startswith(SKIP) or m["value"] is None:
                continue
            found[key] = float(m["value"])
    return found


def at_phase(plan: RunPlan, ticks: int) -> RunPlan:
    """The plan in virtual time with plant time 0 ``ticks`` 2 ms ticks later."""
    scenario = plan.scenario.model_copy(
        update={
            "time": TimeMode.VIRTUAL,
            "virtual_time": plan.scenario.virtual_time.model_copy(
                update={"origin_delay_ticks": ticks}
            ),
        }
    )
    return dataclasses.replace(plan, scenario=scenario)


def phase_ticks(phases: int) -> list[int]:
    """``phases`` tick offsets spread evenly over one poll period."""
    return sorted({round(i * TICKS_PER_POLL / phases) for i in range(phases)})


def _runs(label: str, plans: list[RunPlan], out: Path) -> list[dict[str, float]]:
    found = []
    for i, plan in enumerate(plans):
        outcome = execute(plan, out=out / f"{label}{i}", progress=False)
        verdict = "PASS" if outcome.passed else f"FAIL {outcome.error or ''}".strip()
        print(f"  {label} run {i + 1}/{len(plans)}: {verdict}", flush=True)
        found.append(figures(outcome.out))
    return found


def compare(
    plan: RunPlan, *, real_runs: int, phases: int, out: Path
) -> list[tuple[str, list[float], list[float]]]:
    real = _runs("real", [plan.with_time(TimeMode.REAL)] * real_runs, out)
    virtual = _runs("virtual", [at_phase(plan, k) for k in phase_ticks(phases)], out)
    keys = sorted({key for run in virtual for key in run})
    return [
        (key, [r[key] for r in virtual if key in r], [r[key] for r in real if key in r])
        for key in keys
    ]


def _spread(samples: list[float]) -> str:
    return (
        f"{min(samples):9.4g} {statistics.median(samples):9.4g} {max(samples):9.4g}"
        if samples
        else f"{'-':>9s} {'-':>9s} {'-':>9s}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real-runs", type=int, default=10)
    parser.add_argument("--phases", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("out/bench/agreement"))
    parser.add_argument("--only", nargs="*", default=None)
    args = parser.parse_args()
    real_runs = max(1, min(args.real_runs, MAX_RUNS))
    phases = max(1, min(args.phases, MAX_RUNS))
    plans = [p for path in sorted(PAPER.glob("*.yaml")) for p in load_plans(path)]
    if args.only:
        plans = [p for p in plans if p.name in set(args.only)]
    apart = 0
    for plan in plans:
        print(f"{plan.name}:", flush=True)
        rows = compare(plan, real_runs=real_runs, phases=phases, out=args.out / plan.name)
        print(
            f"  {'figure':46s} {'virtual: min':>12s} {'median':>9s} {'max':>9s}"
            f"   {'real: min':>9s} {'median':>9s} {'max':>9s}  within  overlap"
        )
        for key, virtual, real in rows:
            if not real:
                print(f"  {key:46s} {_spread(virtual):>31s}   (not in the real runs)")
                continue
            lo, hi = min(real), max(real)
            within = sum(lo <= v <= hi for v in virtual)
            overlap = min(virtual) <= hi and max(virtual) >= lo
            apart += not overlap
            print(
                f"  {key:46s} {_spread(virtual):>31s}   {_spread(real)}"
                f"  {within:2d}/{len(virtual):<3d} {'yes' if overlap else 'NO'}"
            )
    print(f"{apart} figure(s) whose virtual spread does not meet the real runs' spread")
    return 0


if __name__ == "__main__":
    sys.exit(main())
