"""Campaign throughput: the shipped sweep (campaigns/example3_spacing.yaml, 8 runs) as
`hilrig fat` of the same runs one after another, and as `hilrig campaign` on a local
Dask cluster of 1 and of 2 workers; runs per minute of wall time for each, the whole
command timed (start-up, compilation, the cluster's start and every report included).

    python bench/campaign.py [--time virtual|real] [--out out/bench/campaign]

Virtual time by default: its runs do not depend on the host's speed, so several side by
side measure the same thing as one; in real time two runs on a 2-core machine share its
cores and the rig's real-time health suffers (one run per core is the campaign's own
default). Bounded: each configuration runs the sweep's 8 runs once.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.campaign.expand import compile_campaign
from rig.plan.scenario import TimeMode

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "campaigns" / "example3_spacing.yaml"


def hilrig(*args: str) -> tuple[int, float]:
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "rig.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=3600,
        check=False,
    )
    return done.returncode, time.monotonic() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=TimeMode, choices=list(TimeMode), default=TimeMode.VIRTUAL)
    parser.add_argument("--out", type=Path, default=Path("out/bench/campaign"))
    args = parser.parse_args()
    campaign = compile_campaign(SWEEP, time=args.time)
    runs = campaign.runs
    shutil.rmtree(args.out, ignore_errors=True)
    # the same runs as a suite: each run's scenario (the sweep applied) as a file
    suite = args.out / "suite"
    suite.mkdir(parents=True)
    for run in runs:
        scenario = run.plan.scenario.model_dump(mode="json")
        (suite / f"{run.run_id}.yaml").write_text(yaml.safe_dump(scenario), encoding="utf-8")
    sweep = SWEEP
    print(f"{len(runs)} runs of {SWEEP.name}, {args.time.value} time")
    print(f"{'how':32s} {'wall s':>8s} {'runs/min':>9s}  exit")
    rows = [("hilrig fat (one after another)", ("fat", str(suite), "--out", str(args.out / "fat")))]
    for workers in (1, 2):
        rows.append(
            (
                f"hilrig campaign, {workers} worker(s)",
                (
                    "campaign",
                    str(sweep),
                    "--out",
                    str(args.out / f"campaign_{workers}"),
                    "--workers",
                    str(workers),
                    "--time",
                    args.time.value,
                ),
            )
        )
    for label, command in rows:
        extra = ("--time", args.time.value) if command[0] == "fat" else ()
        code, wall_s = hilrig(*command, *extra, "--no-progress")
        print(f"{label:32s} {wall_s:8.1f} {len(runs) / wall_s * 60:9.2f}  {code}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
