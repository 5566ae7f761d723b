"""The per-minute figures of a stream run drawn over the run (``plot_stream.png``), so
that drift over an hour shows: birds presented a minute, the cycle-time and trigger
errors (p50, p95, max of each minute), and true slips, their detections and the false
alarms a minute."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rig.evaluate.stream import StreamFacts


def plot_stream(plt: Any, stream: StreamFacts, path: Path) -> Path:
    windows = [w.to_json() for w in stream.windows]
    minute = np.asarray([w["start_s"] / 60.0 for w in windows])

    def series(key: str, scale: float = 1.0) -> np.ndarray:
        return np.asarray([np.nan if w[key] is None else w[key] * scale for w in windows])

    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    ax = axes[0]
    ax.step(minute, series("presented_per_min"), where="post", label="presented", color="black")
    ax.step(minute, [w["placed"] for w in windows], where="post", label="entered", alpha=0.6)
    ax.set_ylabel("birds a minute")
    ax.set_title(
        f"per minute: {stream.count('presented')} presented, "
        f"{stream.count('on_c1_at_end')} on C1 at the end, {len(stream.lost)} lost"
    )
    ax.legend(loc="lower right", fontsize=7)
    ax = axes[1]
    for key, label in (("p50", "p50"), ("p95", "p95"), ("max", "max")):
        ax.plot(minute, series(f"cycle_error_{key}_s", 1e3), marker=".", label=label)
    ax.set_ylabel("|cycle - t_c| (ms)")
    ax.legend(loc="upper right", fontsize=7)
    ax = axes[2]
    for key, label in (("p50", "p50"), ("p95", "p95"), ("max", "max")):
        ax.plot(minute, series(f"trigger_error_{key}_m", 1e3), marker=".", label=label)
    ax.set_ylabel("|front - E_D| at trigger (mm)")
    ax.legend(loc="upper right", fontsize=7)
    ax = axes[3]
    ax.step(minute, series("slips"), where="post", label="true slips")
    ax.step(minute, series("slips_detected"), where="post", label="detected")
    ax.step(minute, series("false_alarms"), where="post", label="false alarms", color="red")
    ax.set_ylabel("a minute")
    ax.set_xlabel("plant time (min); each point: the minute that starts there")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
