"""Singulation over the spacing envelope: does the controller hold its cycle time?

    python bench/singulation.py [--cycles 0.6,0.8,1.0,1.2,1.5] [--spacings 7] [--seeds 1]
                                [--birds 6] [--jobs 2] [--out out/bench/singulation]

For every cycle time t_c and every front-to-front spacing d of a grid from below (15)'s
d_min to above the observable envelope's d_max (controller/singulation.py,
:func:`observable_envelope`), a stream of ``--birds`` broilers of random length
(0.20-0.30 m, seeded) at spacing d is run through the whole rig in virtual time
(``hilrig run --time virtual``: the production controller, the emulated gateway and
drives, the FMU plant; deterministic, so one run per seed is the figure). Per cell it
prints the cycle-time error of the cycles after the first (p95 and max of |t - t_c|, from
the plant's truth of each presentation), the birds presented, the trigger error p95, and
whether d lies inside (15) and inside the observable envelope; and it draws both
envelopes against t_c with each cell marked held (every cycle within 10 %) or not, as a
PNG beside the runs.

The first cycle is left out: its start is the run's, not a presentation's. Bounded: at
most ``--max-runs`` runs (default 200), each with a 300 s wall-clock cap.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import random
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controller.config import PACKAGED_PLANT_CONFIG, load_config
from controller.core import c1_decel_m_s2, sighting_delay_s
from controller.singulation import blind_speed_m_s, observable_envelope, spacing_envelope

HELD_FRACTION = 0.10  # a cycle is held when within 10 % of t_c (the bound)
RUN_WALL_CAP_S = 300.0


@dataclass(frozen=True)
class Envelopes:
    """(15) and the observable envelope for one t_c (m)."""

    d_min_15_m: float
    d_max_15_m: float
    d_min_obs_m: float
    d_max_obs_m: float
    d_max_obs_worst_m: float


def envelopes(cycle_s: float) -> Envelopes:
    """Both envelopes with the packaged plant.yaml's figures."""
    cfg = load_config(PACKAGED_PLANT_CONFIG)
    sing = cfg.singulation
    sighting = sing.e_d_m - cfg.sensors.lav.x_m
    delay = sighting_delay_s(cfg)  # the controller's own figures, as it uses them
    decel = c1_decel_m_s2(cfg)
    e15 = spacing_envelope(
        cycle_s=cycle_s,
        tau_s=sing.tau_s,
        mu=sing.mu,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
    )
    common = {
        "cycle_s": cycle_s,
        "sighting_m": sighting,
        "tau_s": sing.tau_s,
        "accel_m_s2": cfg.can.profile_accel_m_s2,
        "decel_m_s2": decel,
        "v_min_m_s": sing.v_min_m_s,
        "v_max_m_s": sing.v_max_m_s,
        "sighting_delay_s": delay,
    }
    cap = blind_speed_m_s(
        elapsed_s=0.0,
        cycle_s=cycle_s,
        sighting_m=sighting,
        tau_s=sing.tau_s,
        decel_m_s2=decel,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
        sighting_delay_s=delay,
    )
    at_cap = observable_envelope(**common, start_speed_m_s=sing.v_max_m_s if cap is None else cap)
    worst = observable_envelope(**common, start_speed_m_s=sing.v_min_m_s)
    return Envelopes(
        d_min_15_m=e15.d_min_m,
        d_max_15_m=e15.d_max_m,
        d_min_obs_m=max(e15.d_min_m, at_cap.d_min_m),
        d_max_obs_m=min(e15.d_max_m, at_cap.d_max_m),
        d_max_obs_worst_m=min(e15.d_max_m, worst.d_max_m),
    )


def scenario(*, cycle_s: float, spacing_m: float, birds: int, seed: int) -> dict[str, object]:
    """A stream of ``birds`` broilers at front-to-front ``spacing_m``, lengths seeded."""
    rng = random.Random(seed)
    lengths = [round(rng.uniform(0.20, 0.30), 3) for _ in range(birds)]
    bird = {"shape": "broiler", "height_m": 0.20, "mass_kg": 2.0, "mu_s": 0.6, "mu_k": 0.5}
    objects = [{**bird, "length_m": lengths[0], "x0_m": 0.996}]
    for ahead, length in itertools.pairwise(lengths):
        objects.append({**bird, "length_m": length, "gap_m": round(spacing_m - ahead, 4)})
    return {
        "name": f"sweep_tc{cycle_s:g}_d{spacing_m:.3f}_s{seed}",
        "description": "bench/singulation.py cell",
        "seed": seed,
        "duration_s": round(2.5 + birds * cycle_s + spacing_m / 0.3, 2),
        "controller": {"singulation": {"cycle_s": cycle_s}},
        "plant": {
            "surface": "c1",
            "c1": {"tau_s": 0.25},
            "c2": {"tau_s": 0.25},
            "objects": objects,
        },
        "expect": [{"kind": "all_presented", "count": birds}],
    }


def run_cell(out: Path, spec: dict[str, object]) -> dict[str, object]:
    """Run one cell in virtual time; its facts (from metrics.json)."""
    folder = out / str(spec["name"])
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    subprocess.run(
        ["hilrig", "run", str(path), "--time", "virtual", "--out", str(folder / "run")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=RUN_WALL_CAP_S,
        check=False,
    )
    metrics = folder / "run" / "metrics.json"
    if not metrics.exists():
        return {"error": "no metrics.json"}
    facts: dict[str, object] = json.loads(metrics.read_text())["facts"]
    return facts


def p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", default="0.6,0.8,1.0,1.2,1.5")
    parser.add_argument("--spacings", type=int, default=7, help="grid points per t_c")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--birds", type=int, default=6)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--max-runs", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path("out/bench/singulation"))
    args = parser.parse_args()
    if not 2 <= args.birds <= 8:
        parser.error("--birds must be 2..8 (the FMU's object slots)")
    cycles = [float(c) for c in args.cycles.split(",")]
    cells = []
    for cycle_s in cycles:
        env = envelopes(cycle_s)
        low = 0.75 * env.d_min_15_m
        high = 1.5 * env.d_max_obs_m
        for i in range(args.spacings):
            spacing = low + (high - low) * i / max(1, args.spacings - 1)
            for seed in range(1, args.seeds + 1):
                cells.append((cycle_s, round(spacing, 3), seed, env))
    if len(cells) > args.max_runs:
        parser.error(f"{len(cells)} runs exceed --max-runs {args.max_runs}")
    specs = [scenario(cycle_s=c, spacing_m=d, birds=args.birds, seed=s) for c, d, s, _ in cells]
    print(f"{len(cells)} runs in virtual time, {args.jobs} at a time -> {args.out}", flush=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(lambda spec: run_cell(args.out, spec), specs))
    header = (
        f"{'t_c s':>6} {'d m':>6} {'(15)':>5} {'obs':>4} {'pres':>5} "
        f"{'cyc p95 ms':>10} {'cyc max ms':>10} {'held':>5} {'trig p95 mm':>11}"
    )
    print(header)
    rows = []
    for (cycle_s, spacing, _seed, env), facts in zip(cells, results, strict=True):
        if "error" in facts:
            print(f"{cycle_s:6.2f} {spacing:6.3f}  {facts['error']}")
            continue
        cycles_s = list(facts["cycle_times_s"])[1:]  # type: ignore[call-overload]
        errors = [abs(c - cycle_s) for c in cycles_s]
        trig = [abs(e) for e in facts["trigger_error_m"]]  # type: ignore[attr-defined]
        presented = len(facts["presentations_at_s"])  # type: ignore[arg-type]
        held = bool(errors) and max(errors) <= HELD_FRACTION * cycle_s
        in15 = env.d_min_15_m <= spacing <= env.d_max_15_m
        inobs = env.d_min_obs_m <= spacing <= env.d_max_obs_m
        rows.append((cycle_s, spacing, held, inobs))
        print(
            f"{cycle_s:6.2f} {spacing:6.3f} {'in' if in15 else 'out':>5} "
            f"{'in' if inobs else 'out':>4} {presented:5d} "
            f"{1000 * p95(errors) if errors else math.nan:10.0f} "
            f"{1000 * max(errors) if errors else math.nan:10.0f} {'yes' if held else 'no':>5} "
            f"{1000 * p95(trig) if trig else math.nan:11.2f}"
        )
    print("\nenvelopes (m): t_c, (15) d_min..d_max, observable d_min..d_max (start at the cap),")
    print("               observable d_max from a start at v_min")
    for cycle_s in cycles:
        env = envelopes(cycle_s)
        print(
            f"  {cycle_s:4.2f}  {env.d_min_15_m:.3f}..{env.d_max_15_m:.3f}  "
            f"{env.d_min_obs_m:.3f}..{env.d_max_obs_m:.3f}  {env.d_max_obs_worst_m:.3f}"
        )
    inside = [r for r in rows if r[3]]
    if inside:
        share = sum(r[2] for r in inside) / len(inside)
        print(f"\ninside the observable envelope: {share:.0%} of {len(inside)} cells held")
    plot(args.out / "envelope.png", cycles, rows)
    print(f"plot: {args.out / 'envelope.png'}")
    return 0


def plot(path: Path, cycles: list[float], rows: list[tuple[float, float, bool, bool]]) -> None:
    """Both envelopes against t_c, each cell marked held or not."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = [0.5 + 0.01 * i for i in range(111)]
    env = [envelopes(t) for t in grid]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(grid, [e.d_min_15_m for e in env], "k-", label="(15) d_min")
    ax.plot(grid, [e.d_max_15_m for e in env], "k--", label="(15) d_max")
    ax.plot(grid, [e.d_min_obs_m for e in env], "b-", label="observable d_min")
    ax.plot(grid, [e.d_max_obs_m for e in env], "b--", label="observable d_max (start at cap)")
    ax.plot(grid, [e.d_max_obs_worst_m for e in env], "b:", label="observable d_max (start v_min)")
    for flag, marker, label in ((True, "go", "held"), (False, "rx", "not held")):
        pts = [(c, d) for c, d, held, _ in rows if held is flag]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker, label=label)
    ax.set_xlabel("cycle time t_c (s)")
    ax.set_ylabel("front-to-front spacing d (m)")
    ax.set_title("Spacing envelopes and the cells the controller held")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    del cycles


if __name__ == "__main__":
    sys.exit(main())
