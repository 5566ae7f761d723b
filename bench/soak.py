"""Soak: memory and files of a stream run against its length, in virtual time.

    python bench/soak.py [--minutes 1 5 20] [--scenario scenarios/soak/stream_1h.yaml]
                         [--out out/bench/soak]

Runs the soak scenario's stream cut to each length of plant time (virtual time), each in
a fresh process, then judges it in another, and prints for each:

- the peak resident memory (VmHWM) of the rig process and of the controller during the
  run, and of the evaluation (``hilrig report``'s work: metrics.json and report.html),
  read from /proc while they run, and the largest process of each phase as the kernel
  counted it (getrusage RUSAGE_CHILDREN ru_maxrss of a process that waited for them);
- the bytes the run wrote, in all and per plant minute, by file.

Issue 15's goal: the peak memory of the runs within 10 % of each other, and under
400 MiB; an hour's files small. Bounded: one run per length, each its own process.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MIB = 1024 * 1024


def _vmhwm_bytes(pid: int) -> int | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return None


def _children(pid: int) -> list[int]:
    try:
        tasks = Path(f"/proc/{pid}/task").iterdir()
        out: list[int] = []
        for task in tasks:
            text = (task / "children").read_text().split()
            out += [int(x) for x in text]
        return out
    except OSError:
        return []


def _tree(pid: int) -> list[int]:
    pids, todo = [], [pid]
    while todo:
        p = todo.pop()
        pids.append(p)
        todo += _children(p)
    return pids


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


class TreeWatch:
    """Polls the VmHWM of a process and its descendants until it ends: the last reading
    of each (VmHWM only grows) is its peak up to then."""

    def __init__(self, pid: int, period_s: float = 0.2) -> None:
        self.pid = pid
        self.period_s = period_s
        self.peaks: dict[int, tuple[str, int]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for p in _tree(self.pid):
                hwm = _vmhwm_bytes(p)
                if hwm is not None:
                    name = self.peaks.get(p, ("", 0))[0] or _cmdline(p)
                    self.peaks[p] = (name, max(hwm, self.peaks.get(p, ("", 0))[1]))
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def peak(self, *, contains: tuple[str, ...]) -> int | None:
        """The largest peak of the processes whose command line holds one of these."""
        found = [hwm for name, hwm in self.peaks.values() if any(c in name for c in contains)]
        return max(found, default=None)


def _measured(argv: list[str]) -> tuple[int, TreeWatch, float, int]:
    """As :func:`_phase`, from a process of its own so that RUSAGE_CHILDREN counts
    this phase's processes only."""
    helper = [sys.executable, __file__, "--measure", "--", *argv]
    started = time.monotonic()
    proc = subprocess.Popen(
        helper, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE
    )
    watch = TreeWatch(proc.pid)
    stdout, _ = proc.communicate()
    watch.stop()
    wall_s = time.monotonic() - started
    doc = json.loads(stdout.decode().strip().splitlines()[-1])
    return int(doc["code"]), watch, wall_s, int(doc["maxrss_bytes"])


def _measure_child(argv: list[str]) -> int:
    code = subprocess.call(argv, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    maxrss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    print(json.dumps({"code": code, "maxrss_bytes": maxrss_kib * 1024}), flush=True)
    return 0


def _scenario_cut(source: Path, minutes: float, folder: Path) -> Path:
    """The soak scenario with its duration cut to ``minutes`` (same stream, same seed)."""
    data = yaml.safe_load(source.read_text())
    data["name"] = f"{data['name']}_{minutes:g}min"
    data["duration_s"] = minutes * 60.0
    # the per-bird judgement's least count scales with the length (a bird a second)
    for e in data.get("expect", []):
        if e.get("kind") == "stream":
            e["presented_min"] = max(1, int(minutes * 60 * 0.9))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"soak_{minutes:g}min.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _run_only(scenario: Path, out: Path) -> int:
    from rig.plan.plan import load_plan
    from rig.plan.scenario import TimeMode
    from rig.run.runner import run_plan_blocking

    plan = load_plan(scenario).with_time(TimeMode.VIRTUAL)
    result = run_plan_blocking(plan, out=out, progress=False)
    return 0 if result.complete else 1


def main() -> int:
    if "--measure" in sys.argv:
        return _measure_child(sys.argv[sys.argv.index("--") + 1 :])
    if "--run-only" in sys.argv:
        at = sys.argv.index("--run-only")
        return _run_only(Path(sys.argv[at + 1]), Path(sys.argv[at + 2]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 5.0, 20.0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios/soak/stream_1h.yaml")
    parser.add_argument("--out", type=Path, default=ROOT / "out/bench/soak")
    args = parser.parse_args()
    rows = []
    for minutes in args.minutes:
        scenario = _scenario_cut(args.scenario, minutes, args.out)
        out = (args.out / f"run_{minutes:g}min").resolve()
        print(f"--- {minutes:g} min of plant time -> {out}", flush=True)
        # the run alone (hilrig run would judge it in the same process), then the report
        run_code, run_watch, run_wall_s, run_rss = _measured(
            [sys.executable, __file__, "--run-only", str(scenario), str(out)]
        )
        eval_code, eval_watch, eval_wall_s, eval_rss = _measured(
            [sys.executable, "-m", "rig.cli.main", "report", str(out)]
        )
        sizes = {p.name: p.stat().st_size for p in out.iterdir() if p.is_file()}
        total = sum(sizes.values())
        metrics = json.loads((out / "metrics.json").read_text())
        stream = metrics["facts"].get("stream", {})
        row = {
            "minutes": minutes,
            "run_exit": run_code,
            "report_exit": eval_code,
            "passed": metrics["passed"],
            "run_wall_s": round(run_wall_s, 1),
            "eval_wall_s": round(eval_wall_s, 1),
            "rig_peak_mib": (run_watch.peak(contains=("--run-only",)) or 0) / MIB,
            "controller_peak_mib": (
                run_watch.peak(contains=("controller.main", "singulator-controller")) or 0
            )
            / MIB,
            "run_largest_mib": run_rss / MIB,
            "eval_peak_mib": (eval_watch.peak(contains=("rig.cli.main",)) or 0) / MIB,
            "eval_largest_mib": eval_rss / MIB,
            "bytes": total,
            "bytes_per_plant_min": total / minutes,
            "files_per_plant_min": {k: round(v / minutes) for k, v in sorted(sizes.items())},
            "presented": stream.get("presented"),
            "lost": len(stream.get("lost", [])),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    print()
    print(
        f"{'plant min':>9s} {'rig MiB':>8s} {'ctrl MiB':>8s} {'run max':>8s} {'eval MiB':>8s} "
        f"{'MB/plant min':>12s} {'presented':>9s} {'lost':>4s} {'run wall s':>10s} verdict"
    )
    for r in rows:
        print(
            f"{r['minutes']:9g} {r['rig_peak_mib']:8.1f} {r['controller_peak_mib']:8.1f} "
            f"{r['run_largest_mib']:8.1f} {r['eval_largest_mib']:8.1f} "
            f"{r['bytes_per_plant_min'] / 1e6:12.2f} {r['presented']!s:>9s} {r['lost']:4d} "
            f"{r['run_wall_s']:10.1f} {'PASS' if r['passed'] else 'FAIL'}"
        )
    peaks = [max(r["run_largest_mib"], r["eval_largest_mib"]) for r in rows]
    if peaks:
        spread = (max(peaks) - min(peaks)) / min(peaks) * 100 if min(peaks) else float("nan")
        print(
            f"largest process over all phases: {min(peaks):.1f}..{max(peaks):.1f} MiB "
            f"(spread {spread:.1f} % of the least; goal: within 10 %, under 400 MiB)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
