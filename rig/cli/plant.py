"""`hilrig plant simulate`: run one of the paper's set-ups open loop through the FMU,
print a summary and write a plot and the trace (CSV)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import RigError
from rig.evaluate.metrics import runs
from rig.plant.setups import SETUPS, example2
from rig.plant.simulate import simulate, write_csv
from rig.run.progress import Progress


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("plant", help="the plant model on its own")
    sub = parser.add_subparsers(dest="plant_command", required=True, metavar="ACTION")
    sim = sub.add_parser(
        "simulate",
        help="simulate a paper set-up open loop (default: Example 1)",
        description="Simulate one of the paper's set-ups through the plant FMU.",
    )
    sim.add_argument("--setup", choices=sorted(SETUPS), default="example1")
    sim.add_argument(
        "--x0",
        type=float,
        default=None,
        help="Example 2: initial platform displacement in m (default 0.145)",
    )
    sim.add_argument(
        "--out",
        type=Path,
        default=Path("out") / "plant",
        help="folder for the plot and the trace (default out/plant)",
    )
    sim.add_argument("--no-progress", action="store_true", help="no progress display")
    sim.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    if args.setup == "example2":
        setup = example2(args.x0 if args.x0 is not None else 0.145)
    elif args.x0 is not None:
        raise RigError("--x0 applies to --setup example2 only")
    else:
        setup = SETUPS[args.setup]()
    print(f"{setup.description}")
    # the same display as `hilrig run`: in place on a terminal, a line every 2 s otherwise
    show = Progress(duration_s=setup.stop_time_s, enabled=not args.no_progress)
    data = simulate(
        setup,
        progress=lambda now_s, _stop_s: show.show(plant_time_s=now_s, phase="simulating"),
    )
    show.end()
    args.out.mkdir(parents=True, exist_ok=True)
    names = data.dtype.names or ()
    csv_path = write_csv(args.out / f"{setup.name}.csv", data)
    t = data["time_s"]
    print(f"  simulated {t[-1]:.3f} s of plant time at {t[1] - t[0]:.4f} s output steps")
    k_objects = sorted(
        {n.split("_")[0] for n in names if n.startswith("obj") and n.endswith("_slipping")}
    )
    surface = "platform_speed_m_s" if "platform_speed_m_s" in names else "c1_speed_m_s"
    for obj in k_objects:
        intervals = runs(t, data[f"{obj}_slipping"])
        text = ", ".join(f"{iv.start_s:.3f}-{iv.end_s:.3f} s" for iv in intervals) or "none"
        print(f"  {obj}: slip intervals: {text}")
        if surface in names and f"{obj}_speed_m_s" in names:
            rel = np.abs(data[f"{obj}_speed_m_s"] - data[surface])
            print(f"  {obj}: peak speed relative to the surface {rel.max():.3f} m/s")
        print(
            f"  {obj}: front {data[f'{obj}_front_m'][0]:.3f} m -> "
            f"{data[f'{obj}_front_m'][-1]:.3f} m"
        )
    if "platform_position_m" in names:
        print(
            f"  platform: peak |acceleration| {np.abs(data['platform_accel_m_s2']).max():.2f}"
            f" m/s2 ({np.abs(data['platform_accel_m_s2']).max() / 9.81:.2f} g)"
        )
    if "singulator_transfers" in names:
        print(f"  singulator: {int(data['singulator_transfers'][-1])} objects moved onto C2")
    png = args.out / f"{setup.name}.png"
    plot(data, png, title=setup.description)
    print(f"  trace: {csv_path}")
    print(f"  plot:  {png}")
    return 0


def plot(data: np.ndarray, path: Path, *, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = data.dtype.names or ()
    t = data["time_s"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    surface = "platform_speed_m_s" if "platform_speed_m_s" in names else "c1_speed_m_s"
    if surface in names:
        ax.plot(t, data[surface], label=surface)
    for n in names:
        if n.endswith("_speed_m_s") and n.startswith("obj"):
            ax.plot(t, data[n], label=n)
    ax.set_ylabel("speed (m/s)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    ax = axes[1]
    for n in ("lah1_leading_mA", "lah1_trailing_mA", "lah2_leading_mA", "lah2_trailing_mA"):
        if n in names:
            ax.plot(t, data[n], label=n)
    ax.set_ylabel("LAH output (mA)")
    ax.legend(loc="best", fontsize=8)
    ax = axes[2]
    for n in ("lav_leading_V", "lav_trailing_V"):
        if n in names:
            ax.plot(t, data[n], label=n)
    for n in names:
        if n.endswith("_slipping"):
            ax.fill_between(t, 0, data[n].astype(float) * 10.0, alpha=0.15, step="post", label=n)
    ax.set_ylabel("LAV output (V)")
    ax.set_xlabel("plant time (s)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
