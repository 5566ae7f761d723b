"""Reports: a run's ``report.html`` with PNG plots, a suite's summary and ``junit.xml``.

Everything is rebuilt from a run's recorded files (``hilrig report DIR``).
"""

from __future__ import annotations

import html
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

from rig.evaluate import metrics as m
from rig.evaluate.evaluate import Evaluation
from rig.evaluate.facts import RunFacts, output_bit
from rig.evaluate.loaded import RunData
from rig.evaluate.measurements import Judgement
from rig.evaluate.stream import StreamFacts
from rig.records.schema import RunInfo
from rig.report import text
from rig.report.stream_plots import plot_stream


@dataclass(frozen=True, kw_only=True)
class RunSummary:
    """One run of a suite. ``error``: why it could not be set up, or why the rig cut it
    short; ``complete``: it ran to its end (a run cut short is an error in junit.xml,
    whatever its expectations say); ``duration_s``: wall seconds."""

    name: str
    folder: Path
    passed: bool
    judgements: list[Judgement]
    duration_s: float
    error: str | None = None
    complete: bool = True


def plot_run(data: RunData, facts: RunFacts, folder: Path) -> list[Path]:
    """PNG plots of one run; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = [_plot_motion(plt, data, facts, folder / "plot_motion.png")]
    for profile in facts.profiles.values():
        if profile.times_s:
            fig, ax = plt.subplots(figsize=(7, 3.5))
            for label, dc_errors_m in profile.errors_m.items():
                ax.plot(profile.times_s, np.asarray(dc_errors_m) * 1e3, marker=".", label=label)
            ax.set_xlabel("plant time (s)")
            ax.set_ylabel("x-error (mm)")
            ax.set_title("LAV profile x-error per design configuration (Fig. 4d)")
            ax.legend()
            paths.append(_save(plt, fig, folder / "plot_profile_error.png"))
    # a trigger with nothing on C1 has no error: a gap in the bars
    errors = [float("nan") if e is None else e for e in facts.trigger_errors_m]
    if errors:
        fig, ax = plt.subplots(figsize=(6, 3))
        if len(errors) <= 200:
            ax.bar(range(1, len(errors) + 1), np.asarray(errors) * 1e3)
        else:  # a stream's thousands: points, not bars (one artist, not one each)
            ax.plot(range(1, len(errors) + 1), np.asarray(errors) * 1e3, ".", markersize=2)
        ax.set_xlabel("trigger")
        ax.set_ylabel("front - E_D (mm)")
        ax.set_title("trigger error (truth at the trigger frame)")
        paths.append(_save(plt, fig, folder / "plot_trigger_error.png"))
    if isinstance(facts.stream, StreamFacts):
        paths.append(plot_stream(plt, facts.stream, folder / "plot_stream.png"))
    return paths


PLOT_MARGINS_IN = {"left": 0.85, "right": 0.2, "bottom": 0.6, "top": 0.4}
"""Fixed margins (inches) around the axes, room for tick labels and titles: laid out
by hand because matplotlib's tight layout draws every text once more to measure it, a
third of a run's report time."""


def _save(plt: Any, fig: Any, path: Path) -> Path:
    width_in, height_in = fig.get_size_inches()
    margins = PLOT_MARGINS_IN
    fig.subplots_adjust(
        left=margins["left"] / width_in,
        right=1.0 - margins["right"] / width_in,
        bottom=margins["bottom"] / height_in,
        top=1.0 - margins["top"] / height_in,
        hspace=0.3,
    )
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _plot_motion(plt: Any, data: RunData, facts: RunFacts, path: Path) -> Path:
    """Speeds, truth slip against the alarm, and fronts against E_D with the triggers."""
    tr = data.trace
    t = tr["plant_time_s"]
    n_obj = data.plan.n_objects
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, tr["c1_speed_m_s"], label="C1 belt (truth)", color="black")
    for k in range(1, n_obj + 1):
        ax.plot(t, tr[f"obj{k}_speed_m_s"], label=f"object {k}", linewidth=0.8)
    ax.set_ylabel("speed (m/s)")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.set_title(f"{facts.scenario}: speeds, slip and alarm")
    ax = axes[1]
    for k in range(1, n_obj + 1):
        ax.fill_between(
            t, k - 0.4, k - 0.4 + 0.8 * tr[f"obj{k}_slipping"].astype(float), step="post", alpha=0.4
        )
    alarm = output_bit(data, data.config.station.slip_alarm_bit)
    if alarm:
        times = [0.0] + [a for a, _ in alarm] + [float(t[-1])]
        values = [0.0] + [float(v) for _, v in alarm] + [float(alarm[-1][1])]
        ax.step(
            times,
            np.asarray(values) * (n_obj + 0.6),
            where="post",
            color="red",
            label="slip alarm do0 (output image)",
        )
        ax.legend(loc="upper right", fontsize=7)
    ax.set_ylabel("truth slip per object")
    ax = axes[2]
    for k in range(1, n_obj + 1):
        ax.plot(t, tr[f"obj{k}_front_m"], linewidth=0.8)
    ax.axhline(facts.trigger_target_m, color="grey", linestyle="--", label="E_D target")
    for at in facts.triggers_at_s:
        ax.axvline(at, color="green", linewidth=0.6)
    ax.set_ylabel("front position (m)")
    ax.set_xlabel("plant time (s); green: trigger frames on the bus")
    ax.legend(loc="upper left", fontsize=7)
    return _save(plt, fig, path)


def verdict_table(judgements: Sequence[Judgement]) -> str:
    """The verdicts as the report's table: requirement, limit, measured, verdict, margin."""
    rows = []
    for j in judgements:
        verdict = "PASS" if j.passed else "FAIL"
        rows.append(
            f"<tr class='{verdict.lower()}'><td>{html.escape(text.requirement(j))}</td>"
            f"<td>{html.escape(text.limits(j))}</td><td>{html.escape(text.measured(j))}</td>"
            f"<td class='verdict'>{verdict}</td><td>{html.escape(j.why)}</td></tr>"
        )
    return (
        "<table class='verdicts'><tr><th>requirement</th><th>limit</th><th>measured</th>"
        "<th>verdict</th><th>margin / note</th></tr>" + "".join(rows) + "</table>"
    )


def _number(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.6g}"


def _numbers(judgements: list[Judgement]) -> str:
    """Every measurement of every verdict as the number metrics.json holds (SI units),
    with its limits and its samples."""
    rows = []
    for j in judgements:
        for meas in j.measurements:
            verdict = "PASS" if meas.passed else "FAIL"
            limits = ", ".join(
                f"{label} {_number(v)}"
                for label, v in (("min", meas.low), ("above", meas.above), ("max", meas.high))
                if v is not None
            )
            samples = "" if meas.values is None else ", ".join(_number(v) for v in meas.values)
            rows.append(
                f"<tr class='{verdict.lower()}'><td>{html.escape(j.kind)}</td>"
                f"<td>{html.escape(meas.name)}</td><td class='value'>{_number(meas.value)}</td>"
                f"<td>{html.escape(meas.unit)}</td><td>{html.escape(limits)}</td>"
                f"<td class='outcome'>{verdict}</td><td>{html.escape(samples)}</td></tr>"
            )
    return (
        "<table class='numbers'><tr><th>expectation</th><th>measurement</th><th>value</th>"
        "<th>unit</th><th>limits</th><th>verdict</th><th>samples</th></tr>"
        + "".join(rows)
        + "</table>"
    )


def _origin(info: RunInfo) -> str:
    if info.origin_clock_s is None:
        return "not reached"
    epoch = "" if info.origin_epoch_s is None else f", epoch {info.origin_epoch_s:.6f} s"
    return f"rig clock {info.origin_clock_s:.6f} s{epoch}"


def _provenance(info: RunInfo) -> str:
    """Where the run's numbers come from (run.json's provenance) as a table."""
    prov = info.provenance
    if not prov:
        return "<p>This run's files carry no provenance.</p>"
    commit = prov.get("commit") or "not a git checkout"
    if prov.get("commit_dirty"):
        commit += " (with uncommitted changes)"
    packages = prov.get("packages") or {}
    rows = [
        ("project", f"{prov.get('project')} {prov.get('project_version') or '(not installed)'}"),
        ("commit", commit),
        ("scenario file", prov.get("scenario_file")),
        ("seed", prov.get("seed")),
        ("time mode", prov.get("time_mode")),
        ("FMU GUID", prov.get("fmu_guid")),
        ("FMU SHA-256", prov.get("fmu_sha256")),
        ("machine", f"{prov.get('hostname')} ({prov.get('machine')})"),
        ("Python", prov.get("python")),
        ("packages", ", ".join(f"{k} {v}" for k, v in packages.items())),
        ("started", prov.get("started_wall_time")),
        ("plant time 0", _origin(info)),
    ]
    cells = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows
    )
    return f"<table class='provenance'>{cells}</table>"


# marks each plot once the browser has decoded it: a headless browser test reads it back
IMG_LOADED = "onload=\"this.dataset.loaded='yes'\""

STYLE = """<style>
body{font-family:sans-serif;margin:2em;max-width:70em}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:.3em .6em}
tr.pass td.verdict,tr.pass td.outcome{background:#cfc}
tr.fail td.verdict,tr.fail td.outcome{background:#fcc}
td.value{text-align:right;font-family:monospace}
.banner{padding:.5em 1em;font-weight:bold}.banner.pass{background:#cfc}.banner.fail{background:#fcc}
</style>"""


def write_run_report(folder: Path, evaluation: Evaluation) -> Path:
    """``report.html`` of one run from its evaluation (and the recorded files it read)."""
    folder = Path(folder)
    facts = evaluation.facts
    plots = plot_run(evaluation.data, facts, folder)
    passed = evaluation.passed
    timing = facts.timing
    polls = timing.poll_periods_s
    reason = html.escape(facts.cut_short_reason)
    cut = "" if facts.complete else f"<p class='banner fail'>This run was cut short: {reason}</p>"
    body = f"""<!doctype html><html><head><meta charset="utf-8">
<title>{html.escape(facts.scenario)}</title>{STYLE}</head><body>
<h1>Scenario {html.escape(facts.scenario)}</h1>
<p class='banner {"pass" if passed else "fail"}'>{"PASSED" if passed else "FAILED"}</p>{cut}
{verdict_table(evaluation.judgements)}
<h2>Measurements</h2>
{_numbers(evaluation.judgements)}
<h2>Provenance</h2>
{_provenance(evaluation.data.info)}
<h2>Real-time health</h2>
<p>plant lag p99 {text.quantity(timing.plant_lag_p99_s, "s")}, max
{text.quantity(timing.plant_lag_max_s, "s")}; ticker overruns {timing.ticker_overruns};
poll period p50 {text.quantity(m.percentile(polls, 50), "s")}, p99
{text.quantity(m.percentile(polls, 99), "s")}; gateway response p99
{text.quantity(m.percentile(timing.gateway_response_s, 99), "s")}.</p>
<h2>Plots</h2>
{"".join(f"<p><img src='{p.name}' alt='{p.stem}' {IMG_LOADED}></p>" for p in plots)}
<h2>Files</h2><p>plan.json, metrics.json, trace.parquet, modbus.jsonl, can.asc, can.jsonl,
outputs.jsonl, events.jsonl, controller.yaml, controller.log</p>
</body></html>"""
    path = folder / "report.html"
    path.write_text(body, encoding="utf-8")
    return path


def write_suite_report(folder: Path, runs: list[RunSummary]) -> Path:
    rows = []
    for r in runs:
        verdict = "PASS" if r.passed else "FAIL"
        link = f"{r.folder.name}/report.html"
        failed = [text.requirement(j) for j in r.judgements if not j.passed]
        note = html.escape(r.error or ", ".join(failed))
        rows.append(
            f"<tr class='{verdict.lower()}'><td><a href='{link}'>{html.escape(r.name)}"
            f"</a></td><td>{r.duration_s:.1f} s</td><td class='verdict'>{verdict}</td>"
            f"<td>{note}</td></tr>"
        )
    sections = []
    for r in runs:
        plots = sorted((folder / r.folder.name).glob("plot_*.png"))
        imgs = "".join(
            f"<img src='{r.folder.name}/{p.name}' alt='{p.stem}' width='600' {IMG_LOADED}>"
            for p in plots
        )
        sections.append(f"<h2>{html.escape(r.name)}</h2>{verdict_table(r.judgements)}{imgs}")
    total = sum(1 for r in runs if r.passed)
    verdict = "pass" if total == len(runs) else "fail"
    banner = f"<p class='banner {verdict}'>{total} of {len(runs)} scenarios passed</p>"
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>FAT report</title>
{STYLE}</head><body><h1>Factory acceptance test</h1>
{banner}<table class='verdicts'><tr><th>scenario</th><th>duration</th><th>verdict</th>
<th>failed requirements</th></tr>{"".join(rows)}</table>{"".join(sections)}</body></html>"""
    path = folder / "report.html"
    path.write_text(body, encoding="utf-8")
    return path


def _run_info(folder: Path) -> RunInfo | None:
    """A run's run.json (None when it has none or it cannot be read)."""
    try:
        return RunInfo.read(folder)
    except (OSError, ValueError, TypeError):
        return None


# A case's own properties in junit.xml, from its run's provenance; the suite's are what
# its runs share.
CASE_PROPERTIES = ("scenario_file", "seed", "fmu_guid", "time_mode")
SUITE_PROPERTIES = ("project_version", "commit", "commit_dirty", "fmu_guid", "fmu_sha256")


def _properties(parent: ET.Element, values: dict[str, Any]) -> None:
    props = ET.SubElement(parent, "properties")
    for name, value in values.items():
        shown = "" if value is None else str(value).lower() if isinstance(value, bool) else value
        ET.SubElement(props, "property", name=name, value=str(shown))


def _shared(provenances: list[dict[str, Any]]) -> dict[str, Any]:
    """What every run's provenance says alike (a suite's properties): the project, the
    plant model and the package versions."""
    known = [p for p in provenances if p]
    if not known:
        return {}
    shared: dict[str, Any] = {}
    for name in SUITE_PROPERTIES:
        if all(p.get(name) == known[0].get(name) for p in known):
            shared[name] = known[0].get(name)
    packages = known[0].get("packages") or {}
    if all(p.get("packages") == packages for p in known):
        shared.update({f"package.{k}": v for k, v in packages.items()})
    return shared


def write_junit(path: Path, runs: list[RunSummary], *, suite: str) -> Path:
    """junit.xml of a suite: one case per run, with the run's provenance as properties.

    A run that could not be set up or was cut short is an ``<error>`` (the rig could not
    judge it whole); a run whose expectations failed is a ``<failure>``. The suite's
    ``timestamp`` is its first run's start (ISO 8601), ``time`` the runs' wall seconds,
    ``hostname`` the machine the runs ran on."""
    infos = [_run_info(r.folder) for r in runs]
    provenances = [i.provenance if i is not None else {} for i in infos]
    errored = [r.error is not None or not r.complete for r in runs]
    failed = [not r.passed and not e for r, e in zip(runs, errored, strict=True)]
    starts = sorted(i.started_wall_time for i in infos if i is not None)
    hosts = {str(p["hostname"]) for p in provenances if p.get("hostname")}
    root = ET.Element("testsuites")
    ts = ET.SubElement(
        root,
        "testsuite",
        name=suite,
        tests=str(len(runs)),
        failures=str(sum(failed)),
        errors=str(sum(errored)),
        skipped="0",
        time=f"{sum(r.duration_s for r in runs):.3f}",
        timestamp=starts[0] if starts else datetime.now().astimezone().isoformat("T", "seconds"),
        hostname=hosts.pop() if len(hosts) == 1 else socket.gethostname(),
    )
    _properties(ts, _shared(provenances))
    for r, info, prov, error in zip(runs, infos, provenances, errored, strict=True):
        case = ET.SubElement(
            ts, "testcase", classname=suite, name=r.name, time=f"{r.duration_s:.3f}"
        )
        if prov:
            _properties(case, {name: prov.get(name) for name in CASE_PROPERTIES})
        if error:
            message = r.error or (
                f"cut short: {info.cut_short_reason()}" if info is not None else "cut short"
            )
            ET.SubElement(case, "error", message=message, type="RunError").text = message
        elif not r.passed:
            message = text.failure_message(r.judgements)
            ET.SubElement(case, "failure", message=message).text = message
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
